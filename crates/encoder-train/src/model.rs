//! The full VAE in candle, for training: encoder (conv–BN–ReLU ×3, µ and log σ² heads)
//! and a mirrored transposed-convolution decoder.
//!
//! Variable names follow `weights.rs` (PyTorch layouts), so the trained `VarMap` is
//! written as is and read back by the inference engine.

use candle_core::{DType, Device, Module, ModuleT, Result, Tensor, D};
use candle_nn::{
    BatchNorm, BatchNormConfig, Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig,
    Linear, VarBuilder,
};

use trav_encoder::VaeArch;

/// Batch-norm epsilon used in training and recorded in the weights file.
pub const BN_EPS: f64 = 1e-5;

pub struct VaeModel {
    arch: VaeArch,
    enc_convs: Vec<Conv2d>,
    enc_bns: Vec<BatchNorm>,
    mu: Linear,
    logvar: Linear,
    dec_fc: Linear,
    dec_convs: Vec<ConvTranspose2d>,
    dec_bns: Vec<BatchNorm>,
}

/// Output of one forward pass with its loss terms (means over the batch).
pub struct VaeLoss {
    pub total: Tensor,
    pub recon: Tensor,
    pub kl: Tensor,
}

impl VaeModel {
    pub fn new(arch: VaeArch, vb: VarBuilder) -> Result<Self> {
        let conv_cfg = Conv2dConfig {
            padding: 1,
            stride: 2,
            ..Default::default()
        };
        let deconv_cfg = ConvTranspose2dConfig {
            padding: 1,
            stride: 2,
            ..Default::default()
        };
        let bn_cfg = BatchNormConfig {
            eps: BN_EPS,
            ..Default::default()
        };
        let enc = vb.pp("enc");
        let dec = vb.pp("dec");
        let mut enc_convs = Vec::new();
        let mut enc_bns = Vec::new();
        for i in 0..3 {
            enc_convs.push(candle_nn::conv2d_no_bias(
                arch.conv_in(i),
                arch.channels[i],
                4,
                conv_cfg,
                enc.pp(format!("conv{i}")),
            )?);
            enc_bns.push(candle_nn::batch_norm(
                arch.channels[i],
                bn_cfg,
                enc.pp(format!("bn{i}")),
            )?);
        }
        let mu = candle_nn::linear(arch.flat(), arch.latent, enc.pp("mu"))?;
        let logvar = candle_nn::linear(arch.flat(), arch.latent, enc.pp("logvar"))?;
        let dec_fc = candle_nn::linear(arch.latent, arch.flat(), dec.pp("fc"))?;
        // Decoder widths mirror the encoder: c2 → c1 → c0 → 4 channels.
        let widths = [arch.channels[2], arch.channels[1], arch.channels[0], 4];
        let mut dec_convs = Vec::new();
        let mut dec_bns = Vec::new();
        for i in 0..3 {
            let name = format!("deconv{i}");
            if i < 2 {
                dec_convs.push(candle_nn::conv_transpose2d_no_bias(
                    widths[i],
                    widths[i + 1],
                    4,
                    deconv_cfg,
                    dec.pp(name),
                )?);
                dec_bns.push(candle_nn::batch_norm(
                    widths[i + 1],
                    bn_cfg,
                    dec.pp(format!("bn{i}")),
                )?);
            } else {
                dec_convs.push(candle_nn::conv_transpose2d(
                    widths[i],
                    widths[i + 1],
                    4,
                    deconv_cfg,
                    dec.pp(name),
                )?);
            }
        }
        Ok(VaeModel {
            arch,
            enc_convs,
            enc_bns,
            mu,
            logvar,
            dec_fc,
            dec_convs,
            dec_bns,
        })
    }

    /// `x`: `[B, 4, 16, 16]` normalised input → (µ, log σ²), each `[B, latent]`.
    pub fn encode(&self, x: &Tensor, train: bool) -> Result<(Tensor, Tensor)> {
        let mut h = x.clone();
        for (conv, bn) in self.enc_convs.iter().zip(&self.enc_bns) {
            h = bn.forward_t(&conv.forward(&h)?, train)?.relu()?;
        }
        let h = h.flatten_from(1)?;
        Ok((self.mu.forward(&h)?, self.logvar.forward(&h)?))
    }

    pub fn decode(&self, z: &Tensor, train: bool) -> Result<Tensor> {
        let b = z.dim(0)?;
        let mut h = self
            .dec_fc
            .forward(z)?
            .relu()?
            .reshape((b, self.arch.channels[2], 2, 2))?;
        for (i, conv) in self.dec_convs.iter().enumerate() {
            h = conv.forward(&h)?;
            if let Some(bn) = self.dec_bns.get(i) {
                h = bn.forward_t(&h, train)?.relu()?;
            }
        }
        Ok(h)
    }

    /// Reconstruction (squared error summed over a patch) + β·KL, means over the
    /// batch. `noise` (`[B, latent]`, standard normal) is the reparameterisation's ε,
    /// drawn by the caller's seeded generator.
    ///
    /// `height_weight` multiplies the height channel's squared error: with plain
    /// weights the three colour channels outvote the one height channel, and the
    /// latent would describe colour far better than relief.
    pub fn loss(
        &self,
        x: &Tensor,
        noise: &Tensor,
        beta: f64,
        height_weight: f64,
        train: bool,
    ) -> Result<VaeLoss> {
        let (mu, logvar) = self.encode(x, train)?;
        let (recon, kl) = self.vae_terms(x, &mu, &logvar, noise, height_weight, train)?;
        let total = (&recon + kl.affine(beta, 0.0)?)?;
        Ok(VaeLoss { total, recon, kl })
    }

    /// Reconstruction error and KL divergence (means over the batch) of an encoded batch.
    fn vae_terms(
        &self,
        x: &Tensor,
        mu: &Tensor,
        logvar: &Tensor,
        noise: &Tensor,
        height_weight: f64,
        train: bool,
    ) -> Result<(Tensor, Tensor)> {
        let z = (mu + (logvar.affine(0.5, 0.0)?.exp()? * noise)?)?;
        let xhat = self.decode(&z, train)?;
        let weights = Tensor::from_vec(
            vec![1.0f32, 1.0, 1.0, height_weight as f32],
            (1, 4, 1, 1),
            x.device(),
        )?;
        let recon = (xhat - x)?
            .sqr()?
            .broadcast_mul(&weights)?
            .flatten_from(1)?
            .sum(D::Minus1)?
            .mean_all()?;
        let kl = ((logvar.exp()? + mu.sqr()?)? - logvar)?
            .affine(1.0, -1.0)?
            .sum(D::Minus1)?
            .mean_all()?
            .affine(0.5, 0.0)?;
        Ok((recon, kl))
    }
}

/// Loss terms of a batch of view pairs (means over the pairs' patches).
pub struct PairLoss {
    pub total: Tensor,
    pub recon: Tensor,
    pub kl: Tensor,
    /// Squared distance between the two views' µ, summed over the latent.
    pub invariance: Tensor,
}

impl VaeModel {
    /// The VAE's loss on both views of every pair, plus `invariance` times the squared
    /// distance between the two views' µ: two looks at one ground should land on one
    /// latent, which the traversability layer compares by distance. `xa`, `xb`:
    /// `[B, 4, 16, 16]`, pair `i` is (`xa[i]`, `xb[i]`); `noise`: `[2B, latent]`. The
    /// views share one batch-norm batch.
    #[allow(clippy::too_many_arguments)]
    pub fn pair_loss(
        &self,
        xa: &Tensor,
        xb: &Tensor,
        noise: &Tensor,
        beta: f64,
        height_weight: f64,
        invariance: f64,
        train: bool,
    ) -> Result<PairLoss> {
        let b = xa.dim(0)?;
        let x = Tensor::cat(&[xa, xb], 0)?;
        let (mu, logvar) = self.encode(&x, train)?;
        let (recon, kl) = self.vae_terms(&x, &mu, &logvar, noise, height_weight, train)?;
        let inv = (mu.narrow(0, 0, b)? - mu.narrow(0, b, b)?)?
            .sqr()?
            .sum(D::Minus1)?
            .mean_all()?;
        let total = ((&recon + kl.affine(beta, 0.0)?)? + inv.affine(invariance, 0.0)?)?;
        Ok(PairLoss {
            total,
            recon,
            kl,
            invariance: inv,
        })
    }
}

/// Builds a `[B, 4, 16, 16]` f32 tensor from normalised channel-major patches.
pub fn batch_tensor(data: Vec<f32>, device: &Device) -> Result<Tensor> {
    let b = data.len() / trav_encoder::PATCH_LEN;
    Tensor::from_vec(data, (b, 4, 16, 16), device)?.to_dtype(DType::F32)
}
