//! Training trav's patch VAEs (`trav train-encoder`) with candle: seeded, resumable, on
//! any folder of textures, writing the weights file `trav-encoder` reads. Inference
//! lives in `trav-encoder`, which does not depend on this crate.
//!
//! Every batch is a pure function of (seed, step): patch `i` of step `t` is drawn by a
//! generator seeded from both, so a run resumed from a checkpoint continues exactly as
//! an uninterrupted one would, and the thread count never changes the data.
//!
//! A checkpoint is a valid weights file (the inference engine ignores the extra
//! tensors): the model, the optimiser's moments (`opt.m.*`, `opt.v.*`), and in the
//! `training` metadata the configuration, the step and the loss history.

mod data;
mod model;
mod optim;

use std::path::Path;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use data::{
    draw_patch, draw_views, DataError, Texture, TextureSet, ViewAugment, MAX_TEXTURE_SIDE,
};
pub use model::{VaeModel, BN_EPS};
pub use optim::AdamW;
pub use trav_encoder::synthetic::Augment;

use trav_encoder::{normalise_patch, VaeArch, VaeWeights, WeightsError, PATCH_LEN};
use trav_encoder::{write_weights, NamedTensor};

/// Everything that defines a training run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub arch: VaeArch,
    pub steps: u64,
    pub batch: usize,
    /// Peak learning rate, reached after `warmup` steps, then cosine decay to
    /// `lr · min_lr_fraction` at `steps`.
    pub lr: f64,
    pub min_lr_fraction: f64,
    pub warmup: u64,
    /// AdamW's decoupled weight decay, on weight matrices and kernels only.
    pub weight_decay: f64,
    /// Weight of the KL term.
    pub beta: f64,
    /// Weight of the height channel in the reconstruction loss (colour channels: 1).
    #[serde(default = "unit_weight")]
    pub height_weight: f64,
    pub seed: u64,
    pub augment: Augment,
    /// Patches of the fixed validation set, drawn with the same augmentation.
    pub validation_patches: usize,
    /// Weight of the invariance term (0: the plain VAE). Above 0 every step draws
    /// `batch / 2` pairs of views of one ground ([`ViewAugment`]) and adds this times
    /// the squared distance between their µ to the VAE's loss.
    #[serde(default)]
    pub invariance: f64,
    /// How the two views of a pair differ.
    #[serde(default)]
    pub views: ViewAugment,
}

fn unit_weight() -> f64 {
    1.0
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            arch: VaeArch::default(),
            // The shipped model's settings (weights/MODEL_CARD.md): longer runs and
            // an unweighted height channel discriminated worse on held-out ground.
            steps: 600,
            batch: 256,
            lr: 2e-3,
            min_lr_fraction: 0.05,
            warmup: 100,
            weight_decay: 1e-4,
            beta: 1.0,
            height_weight: 4.0,
            seed: 1,
            augment: Augment::default(),
            validation_patches: 2048,
            invariance: 0.0,
            views: ViewAugment::default(),
        }
    }
}

impl TrainConfig {
    pub fn validate(&self) -> Result<(), TrainError> {
        self.arch.validate().map_err(TrainError::Config)?;
        let bad = |m: &str| Err(TrainError::Config(m.to_owned()));
        if self.batch < 2 {
            return bad("batch must be at least 2 (batch norm needs a variance)");
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return bad("lr must be a positive number");
        }
        if !(0.0..=1.0).contains(&self.min_lr_fraction) {
            return bad("min_lr_fraction must be in [0, 1]");
        }
        if !(self.beta >= 0.0 && self.beta.is_finite()) {
            return bad("beta must be a non-negative number");
        }
        if !(self.height_weight >= 0.0 && self.height_weight.is_finite()) {
            return bad("height_weight must be a non-negative number");
        }
        if !(self.invariance >= 0.0 && self.invariance.is_finite()) {
            return bad("invariance must be a non-negative number");
        }
        if self.invariance > 0.0 && !self.batch.is_multiple_of(2) {
            return bad("with an invariance term the batch holds pairs: it must be even");
        }
        if !(0.0..1.0).contains(&self.views.scale) || !(0.0..1.0).contains(&self.views.height_noise)
        {
            return bad("views.scale and views.height_noise must be in [0, 1)");
        }
        let a = &self.augment;
        if !(0.0..=1.0).contains(&a.procedural_fraction) {
            return bad("procedural_fraction must be in [0, 1]");
        }
        if !(a.scale.0 > 0.0 && a.scale.0 <= a.scale.1 && a.scale.1.is_finite()) {
            return bad("scale must be a range 0 < lo ≤ hi");
        }
        if !(0.0..1.0).contains(&a.colour_jitter) {
            return bad("colour_jitter must be in [0, 1)");
        }
        Ok(())
    }

    /// Learning rate at `step` (1-based).
    pub fn lr_at(&self, step: u64) -> f64 {
        if step <= self.warmup {
            return self.lr * step as f64 / self.warmup.max(1) as f64;
        }
        let span = self.steps.saturating_sub(self.warmup).max(1) as f64;
        let t = ((step - self.warmup) as f64 / span).min(1.0);
        let floor = self.lr * self.min_lr_fraction;
        floor + (self.lr - floor) * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
    }
}

/// Loss terms at one step (means over the batch).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossPoint {
    pub step: u64,
    pub total: f64,
    pub recon: f64,
    pub kl: f64,
    /// Squared µ distance between two views of one ground (0 for the plain VAE).
    #[serde(default)]
    pub invariance: f64,
}

/// Losses over the run: every training step, and the validation set now and then.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct History {
    pub train: Vec<LossPoint>,
    pub validation: Vec<LossPoint>,
}

/// What a checkpoint's `training` metadata holds.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct TrainingMeta {
    config: TrainConfig,
    step: u64,
    history: History,
    textures: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("training configuration: {0}")]
    Config(String),
    #[error(transparent)]
    Data(#[from] DataError),
    #[error(transparent)]
    Weights(#[from] WeightsError),
    #[error("{what} cannot be resumed: {reason}")]
    Checkpoint { what: String, reason: String },
    #[error("tensor computation failed: {0}")]
    Candle(#[from] candle_core::Error),
    #[error("training diverged at step {step}: loss is {loss}")]
    Diverged { step: u64, loss: f64 },
}

/// A training run in progress.
pub struct Trainer {
    config: TrainConfig,
    textures: TextureSet,
    varmap: VarMap,
    model: VaeModel,
    opt: AdamW,
    history: History,
    device: Device,
}

/// 64-bit mix of several words (SplitMix64 finaliser), for per-patch seeds.
fn mix(words: &[u64]) -> u64 {
    let mut h = 0x9E37_79B9_7F4A_7C15u64;
    for &w in words {
        h ^= w
            .wrapping_add(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(h << 6)
            .wrapping_add(h >> 2);
        h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        h ^= h >> 31;
    }
    h
}

const VALIDATION_STEP: u64 = u64::MAX;

impl Trainer {
    /// A fresh run with seeded initial weights.
    pub fn new(config: TrainConfig, textures: TextureSet) -> Result<Self, TrainError> {
        config.validate()?;
        // The first CUDA GPU when built with the `cuda` feature and one is present.
        let device = Device::cuda_if_available(0)?;
        let varmap = VarMap::new();
        let model = VaeModel::new(
            config.arch,
            VarBuilder::from_varmap(&varmap, DType::F32, &device),
        )?;
        let mut rng = Pcg64Mcg::seed_from_u64(mix(&[config.seed, 0x1417]));
        for (name, var) in sorted_vars(&varmap) {
            let shape = var.shape().dims().to_vec();
            let n: usize = shape.iter().product();
            let values: Vec<f32> = if name.ends_with("running_var")
                || (name.contains(".bn") && name.ends_with("weight"))
            {
                vec![1.0; n]
            } else if name.ends_with("bias") || name.ends_with("running_mean") {
                vec![0.0; n]
            } else {
                // PyTorch's default bound, 1/√fan_in (fan_in of a transposed kernel
                // [in, out, k, k] is out·k·k).
                let fan_in: usize = shape[1..].iter().product();
                let bound = 1.0 / (fan_in as f32).sqrt();
                (0..n).map(|_| rng.random_range(-bound..bound)).collect()
            };
            var.set(&Tensor::from_vec(values, shape, &device)?)?;
        }
        let opt = AdamW::new(trainable(&varmap), config.weight_decay)?;
        Ok(Trainer {
            config,
            textures,
            varmap,
            model,
            opt,
            history: History::default(),
            device,
        })
    }

    /// Continues a run from a checkpoint written by [`Trainer::save_checkpoint`]. The
    /// configuration comes from the checkpoint, except `steps`, which may be raised.
    pub fn resume(
        path: &Path,
        textures: TextureSet,
        steps: Option<u64>,
    ) -> Result<Self, TrainError> {
        let what = path.display().to_string();
        let weights = VaeWeights::load(path)?;
        let bad = |reason: String| TrainError::Checkpoint {
            what: what.clone(),
            reason,
        };
        let meta: TrainingMeta =
            serde_json::from_str(weights.metadata().get("training").ok_or_else(|| {
                bad("it has no `training` metadata (a weights-only file?)".into())
            })?)
            .map_err(|e| bad(format!("bad `training` metadata: {e}")))?;
        let mut config = meta.config;
        if let Some(s) = steps {
            config.steps = s;
        }
        let mut trainer = Trainer::new(config, textures)?;
        let load = |name: &str, var: &Var| -> Result<(), TrainError> {
            let (shape, values) = weights
                .tensor(name)
                .ok_or_else(|| bad(format!("tensor `{name}` is missing")))?;
            if shape != var.shape().dims() {
                return Err(bad(format!(
                    "tensor `{name}` has shape {shape:?}, expected {:?}",
                    var.shape().dims()
                )));
            }
            var.set(&Tensor::from_vec(values.to_vec(), shape, &trainer.device)?)?;
            Ok(())
        };
        for (name, var) in sorted_vars(&trainer.varmap) {
            load(&name, &var)?;
        }
        for slot in &mut trainer.opt.slots {
            for (prefix, moment) in [("opt.m.", &mut slot.m), ("opt.v.", &mut slot.v)] {
                let name = format!("{prefix}{}", slot.name);
                let (shape, values) = weights
                    .tensor(&name)
                    .ok_or_else(|| bad(format!("optimiser state `{name}` is missing")))?;
                *moment = Tensor::from_vec(values.to_vec(), shape, &trainer.device)?;
            }
        }
        trainer.opt.step = meta.step;
        trainer.history = meta.history;
        Ok(trainer)
    }

    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    pub fn step(&self) -> u64 {
        self.opt.step
    }

    pub fn history(&self) -> &History {
        &self.history
    }

    pub fn textures(&self) -> &TextureSet {
        &self.textures
    }

    /// The normalised batch of step `step` (or of the validation set).
    fn batch(&self, step: u64, count: usize) -> Result<Tensor, TrainError> {
        let mut data = vec![0.0f32; count * PATCH_LEN];
        data.par_chunks_mut(PATCH_LEN)
            .enumerate()
            .for_each(|(i, out)| {
                let mut raw = [0.0f32; PATCH_LEN];
                draw_patch(
                    &self.textures,
                    &self.config.augment,
                    mix(&[self.config.seed, step, i as u64]),
                    &mut raw,
                );
                normalise_patch(&raw, out);
            });
        Ok(model::batch_tensor(data, &self.device)?)
    }

    /// The normalised pairs of views of step `step` (or of the validation set).
    fn pair_batch(&self, step: u64, pairs: usize) -> Result<(Tensor, Tensor), TrainError> {
        let mut a = vec![0.0f32; pairs * PATCH_LEN];
        let mut b = vec![0.0f32; pairs * PATCH_LEN];
        a.par_chunks_mut(PATCH_LEN)
            .zip(b.par_chunks_mut(PATCH_LEN))
            .enumerate()
            .for_each(|(i, (oa, ob))| {
                let (mut ra, mut rb) = ([0.0f32; PATCH_LEN], [0.0f32; PATCH_LEN]);
                draw_views(
                    &self.textures,
                    &self.config.augment,
                    &self.config.views,
                    mix(&[self.config.seed, step, i as u64, 0x7A1E]),
                    &mut ra,
                    &mut rb,
                );
                normalise_patch(&ra, oa);
                normalise_patch(&rb, ob);
            });
        Ok((
            model::batch_tensor(a, &self.device)?,
            model::batch_tensor(b, &self.device)?,
        ))
    }

    /// Losses of `count` patches of step `step` (pairs of views with an invariance
    /// term), `noise` the reparameterisation's.
    fn losses(
        &self,
        step: u64,
        count: usize,
        noise: &Tensor,
        train: bool,
    ) -> Result<(Tensor, LossPoint), TrainError> {
        let c = &self.config;
        let (total, recon, kl, inv) = if c.invariance > 0.0 {
            let (xa, xb) = self.pair_batch(step, count / 2)?;
            let l = self.model.pair_loss(
                &xa,
                &xb,
                noise,
                c.beta,
                c.height_weight,
                c.invariance,
                train,
            )?;
            (l.total, l.recon, l.kl, Some(l.invariance))
        } else {
            let x = self.batch(step, count)?;
            let l = self.model.loss(&x, noise, c.beta, c.height_weight, train)?;
            (l.total, l.recon, l.kl, None)
        };
        let point = LossPoint {
            step: self.opt.step,
            total: total.to_scalar::<f32>()? as f64,
            recon: recon.to_scalar::<f32>()? as f64,
            kl: kl.to_scalar::<f32>()? as f64,
            invariance: match inv {
                Some(t) => t.to_scalar::<f32>()? as f64,
                None => 0.0,
            },
        };
        Ok((total, point))
    }

    fn noise(&self, step: u64, count: usize) -> Result<Tensor, TrainError> {
        let latent = self.config.arch.latent;
        let mut rng = Pcg64Mcg::seed_from_u64(mix(&[self.config.seed, step, 0x004E_015E]));
        let values: Vec<f32> = (0..count * latent)
            .map(|_| {
                // Box–Muller: one standard normal from two uniforms.
                let u1: f32 = rng.random_range(f32::EPSILON..1.0);
                let u2: f32 = rng.random();
                (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
            })
            .collect();
        Ok(Tensor::from_vec(values, (count, latent), &self.device)?)
    }

    /// Runs one optimisation step; returns its losses.
    pub fn train_step(&mut self) -> Result<LossPoint, TrainError> {
        let step = self.opt.step + 1;
        let noise = self.noise(step, self.config.batch)?;
        let (loss, mut point) = self.losses(step, self.config.batch, &noise, true)?;
        if !point.total.is_finite() {
            return Err(TrainError::Diverged {
                step,
                loss: point.total,
            });
        }
        let grads = loss.backward()?;
        self.opt.step(&grads, self.config.lr_at(step))?;
        point.step = step;
        self.history.train.push(point);
        Ok(point)
    }

    /// Losses on the fixed validation set (batch norm in inference mode, z = µ).
    pub fn validate(&mut self) -> Result<LossPoint, TrainError> {
        let n = self.config.validation_patches.max(2) & !1;
        let noise = Tensor::zeros((n, self.config.arch.latent), DType::F32, &self.device)?;
        let (_, point) = self.losses(VALIDATION_STEP, n, &noise, false)?;
        self.history.validation.push(point);
        Ok(point)
    }

    fn model_tensors(&self) -> Result<Vec<NamedTensor>, TrainError> {
        sorted_vars(&self.varmap)
            .into_iter()
            .map(|(name, var)| tensor_entry(name, var.as_tensor()))
            .collect()
    }

    fn metadata(&self) -> Result<Vec<(String, String)>, TrainError> {
        let meta = TrainingMeta {
            config: self.config.clone(),
            step: self.opt.step,
            history: self.history.clone(),
            textures: self.textures.textures.len(),
        };
        let json = serde_json::to_string(&meta).map_err(|e| TrainError::Config(e.to_string()))?;
        Ok(vec![("training".into(), json)])
    }

    /// Model + optimiser state + history, written atomically.
    pub fn save_checkpoint(&self, path: &Path) -> Result<(), TrainError> {
        let mut tensors = self.model_tensors()?;
        for slot in &self.opt.slots {
            tensors.push(tensor_entry(format!("opt.m.{}", slot.name), &slot.m)?);
            tensors.push(tensor_entry(format!("opt.v.{}", slot.name), &slot.v)?);
        }
        write_weights(
            path,
            self.config.arch,
            BN_EPS as f32,
            &tensors,
            &self.metadata()?,
        )?;
        Ok(())
    }

    /// The model alone (encoder and decoder, no optimiser state): the file to ship.
    pub fn export_weights(&self, path: &Path) -> Result<(), TrainError> {
        self.export_weights_with_epsilon(path, None)
    }

    /// [`Trainer::export_weights`], recording the ε the traversability layer should
    /// use with these weights (metadata `epsilon`, read by
    /// [`trav_encoder::Encoder::epsilon`]): a model trained with an invariance term spreads
    /// its latents on another scale than the plain VAE's.
    pub fn export_weights_with_epsilon(
        &self,
        path: &Path,
        epsilon: Option<f32>,
    ) -> Result<(), TrainError> {
        let mut metadata = self.metadata()?;
        if let Some(e) = epsilon {
            if !(e > 0.0 && e.is_finite()) {
                return Err(TrainError::Config(format!(
                    "epsilon must be a positive number, got {e}"
                )));
            }
            metadata.push(("epsilon".into(), e.to_string()));
        }
        write_weights(
            path,
            self.config.arch,
            BN_EPS as f32,
            &self.model_tensors()?,
            &metadata,
        )?;
        Ok(())
    }
}

fn tensor_entry(name: String, t: &Tensor) -> Result<NamedTensor, TrainError> {
    let shape = t.dims().to_vec();
    let values = t.flatten_all()?.to_vec1::<f32>()?;
    Ok((name, shape, values))
}

fn sorted_vars(varmap: &VarMap) -> Vec<(String, Var)> {
    let data = varmap.data().lock().unwrap_or_else(|e| e.into_inner());
    let mut vars: Vec<(String, Var)> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    vars
}

/// Variables the optimiser updates: all but batch norm's running statistics.
fn trainable(varmap: &VarMap) -> Vec<(String, Var)> {
    sorted_vars(varmap)
        .into_iter()
        .filter(|(n, _)| !n.ends_with("running_mean") && !n.ends_with("running_var"))
        .collect()
}
