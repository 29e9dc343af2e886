//! `trav train-encoder`: train the patch VAE, with progress, checkpoints and resume.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use plotters::style::RGBColor;
use trav_encoder::VaeArch;
use trav_encoder_train::{TextureSet, TrainConfig, Trainer};

use crate::plot::{line_plot, Series};
use trav_runtime::config::LimitsConfig;

/// The command line of `trav train-encoder`.
#[derive(clap::Args)]
pub struct Options {
    /// Folder of images, or a DTD root (images/<category>/*.jpg).
    pub data: PathBuf,
    /// Weights file to write; checkpoints, loss CSV and loss PNG go beside it.
    #[arg(long, default_value = "vae.safetensors")]
    pub out: PathBuf,
    /// Optimisation steps (default 600; with --resume, raises the total).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Patches per step (default 256).
    #[arg(long)]
    pub batch: Option<usize>,
    /// Seed of initial weights and of every batch (default 1).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Widths of the three convolutions (default 32,64,128).
    #[arg(long, value_delimiter = ',')]
    pub channels: Option<Vec<usize>>,
    /// Latent size (default 32).
    #[arg(long)]
    pub latent: Option<usize>,
    /// Peak learning rate (default 2e-3).
    #[arg(long)]
    pub lr: Option<f64>,
    /// Weight of the KL term (default 1).
    #[arg(long)]
    pub beta: Option<f64>,
    /// Weight of the height channel in the reconstruction loss (default 4).
    #[arg(long)]
    pub height_weight: Option<f64>,
    /// Weight of the invariance term: each step draws pairs of views of one ground
    /// and pulls their latents together (default 0: the paper's plain VAE).
    #[arg(long)]
    pub invariance: Option<f64>,
    /// ε to record in the weights file: the latent distance at which the
    /// traversability layer's score reaches 0 with this model (default: none, the
    /// paper VAE's 3 is used).
    #[arg(long)]
    pub epsilon: Option<f32>,
    /// Fraction of procedural patches (default 0.3).
    #[arg(long)]
    pub procedural: Option<f32>,
    /// Continue from a checkpoint (its configuration wins, except --steps).
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Validate and checkpoint every N steps.
    #[arg(long, default_value_t = 250)]
    pub checkpoint_every: u64,
    /// Print a JSON summary.
    #[arg(long)]
    pub json: bool,
}

/// `model.safetensors` → `model.ckpt.safetensors`, `model.loss.png`, `model.loss.csv`.
fn sibling(out: &Path, suffix: &str) -> PathBuf {
    let stem = out
        .file_name()
        .and_then(|s| s.to_str())
        .map(|s| s.trim_end_matches(".safetensors"))
        .unwrap_or("vae");
    out.with_file_name(format!("{stem}.{suffix}"))
}

/// Memory a training step takes per patch of the batch (or of the validation set),
/// activations and gradients included: a run's peak resident memory grew by ≈ 300 KB
/// per patch from a batch of 256 to 2 048 and by ≈ 400 KB from 2 048 to 4 096
/// (`/usr/bin/time -v trav train-encoder … --steps 2`); the estimate takes the larger.
const TRAIN_BYTES_PER_PATCH: u64 = 400 << 10;

/// Refuses a batch (or validation set) too big for the machine, with the estimate,
/// before anything is allocated.
fn check_memory(batch: usize, validation: usize) -> Result<()> {
    let patches = batch.max(validation) as u64;
    LimitsConfig::default().check(
        patches.saturating_mul(TRAIN_BYTES_PER_PATCH),
        &format!("a step over {patches} patches"),
        &format!("{} KB per patch", TRAIN_BYTES_PER_PATCH >> 10),
        "lower --batch",
    )
}

pub fn run(o: Options) -> Result<()> {
    anyhow::ensure!(
        o.checkpoint_every >= 1,
        "--checkpoint-every must be at least 1"
    );
    let textures = TextureSet::load_dir(&o.data)?;
    for (path, why) in &textures.skipped {
        eprintln!("warning: skipped {}: {why}", path.display());
    }
    let checkpoint = sibling(&o.out, "ckpt.safetensors");
    let mut trainer = trainer(&o, textures)?;
    check_memory(trainer.config().batch, trainer.config().validation_patches)?;
    let steps = trainer.config().steps;
    eprintln!(
        "training VAE {:?} on {} textures from {} (+{:.0}% procedural), batch {}, {} steps",
        trainer.config().arch,
        trainer.textures().textures.len(),
        o.data.display(),
        trainer.config().augment.procedural_fraction * 100.0,
        trainer.config().batch,
        steps
    );
    let started = std::time::Instant::now();
    train(&o, &mut trainer, &checkpoint, steps)?;
    trainer.export_weights_with_epsilon(&o.out, o.epsilon)?;
    let history = trainer.history();
    write_loss_csv(&sibling(&o.out, "loss.csv"), trainer.history())?;
    let png = sibling(&o.out, "loss.png");
    plot_loss(history, &png)?;
    let last = history.validation.last().copied();
    if o.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "weights": o.out,
                "checkpoint": checkpoint,
                "steps": trainer.step(),
                "seconds": started.elapsed().as_secs_f64(),
                "validation": last,
                "config": trainer.config(),
            }))?
        );
    } else {
        eprintln!(
            "wrote {} ({} steps in {:.0} s); loss curve {}",
            o.out.display(),
            trainer.step(),
            started.elapsed().as_secs_f64(),
            png.display()
        );
    }
    Ok(())
}

/// A new trainer from the options, or the one a checkpoint resumes.
fn trainer(o: &Options, textures: TextureSet) -> Result<Trainer> {
    if let Some(resume) = &o.resume {
        let t = Trainer::resume(resume, textures, o.steps)
            .with_context(|| format!("resuming from {}", resume.display()))?;
        eprintln!("resumed at step {} of {}", t.step(), t.config().steps);
        Ok(t)
    } else {
        let mut c = TrainConfig::default();
        if let Some(ch) = &o.channels {
            anyhow::ensure!(
                ch.len() == 3,
                "--channels takes three widths, e.g. 32,64,128"
            );
            c.arch = VaeArch {
                channels: [ch[0], ch[1], ch[2]],
                latent: c.arch.latent,
            };
        }
        c.arch.latent = o.latent.unwrap_or(c.arch.latent);
        c.steps = o.steps.unwrap_or(c.steps);
        c.batch = o.batch.unwrap_or(c.batch);
        c.seed = o.seed.unwrap_or(c.seed);
        c.lr = o.lr.unwrap_or(c.lr);
        c.beta = o.beta.unwrap_or(c.beta);
        c.height_weight = o.height_weight.unwrap_or(c.height_weight);
        c.invariance = o.invariance.unwrap_or(c.invariance);
        c.augment.procedural_fraction = o.procedural.unwrap_or(c.augment.procedural_fraction);
        Ok(Trainer::new(c, textures)?)
    }
}

/// The optimisation steps, with progress, validation and a checkpoint every
/// `--checkpoint-every` steps; SIGINT or SIGTERM saves the checkpoint and stops.
fn train(o: &Options, trainer: &mut Trainer, checkpoint: &Path, steps: u64) -> Result<()> {
    let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) && !o.json {
        ProgressBar::new(steps)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} [{elapsed_precise} < {eta_precise}] {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(trainer.step());
    crate::interrupt::flag()?;
    while trainer.step() < steps {
        if crate::interrupt::requested() {
            trainer.save_checkpoint(checkpoint)?;
            bar.finish_and_clear();
            anyhow::bail!(
                "interrupted at step {} of {steps}; resume with --resume {}",
                trainer.step(),
                checkpoint.display()
            );
        }
        let p = trainer.train_step()?;
        bar.set_position(p.step);
        bar.set_message(format!(
            "loss {:.2} (recon {:.2}, kl {:.2}, invariance {:.2})",
            p.total, p.recon, p.kl, p.invariance
        ));
        if p.step % o.checkpoint_every == 0 || p.step == steps {
            let v = trainer.validate()?;
            trainer.save_checkpoint(checkpoint)?;
            let line = format!(
                "step {}: train loss {:.3}, validation {:.3} (recon {:.3}, kl {:.3}, invariance {:.3}); checkpoint {}",
                p.step,
                p.total,
                v.total,
                v.recon,
                v.kl,
                v.invariance,
                checkpoint.display()
            );
            if bar.is_hidden() {
                eprintln!("{line}");
            } else {
                bar.println(line);
            }
        }
    }
    bar.finish_and_clear();
    Ok(())
}

/// The loss curves (train total, reconstruction, KL, invariance; validation total)
/// as a PNG, when there are at least two steps to draw.
fn plot_loss(history: &trav_encoder_train::History, png: &Path) -> Result<()> {
    let smooth = |pts: Vec<(f64, f64)>| -> Vec<(f64, f64)> {
        let w = (pts.len() / 100).max(1);
        pts.chunks(w)
            .map(|c| {
                (
                    c[c.len() / 2].0,
                    c.iter().map(|p| p.1).sum::<f64>() / c.len() as f64,
                )
            })
            .collect()
    };
    let mut series = vec![
        Series {
            name: "train total",
            points: smooth(
                history
                    .train
                    .iter()
                    .map(|p| (p.step as f64, p.total))
                    .collect(),
            ),
            colour: RGBColor(31, 119, 180),
        },
        Series {
            name: "train recon",
            points: smooth(
                history
                    .train
                    .iter()
                    .map(|p| (p.step as f64, p.recon))
                    .collect(),
            ),
            colour: RGBColor(44, 160, 44),
        },
        Series {
            name: "train KL",
            points: smooth(
                history
                    .train
                    .iter()
                    .map(|p| (p.step as f64, p.kl))
                    .collect(),
            ),
            colour: RGBColor(148, 103, 189),
        },
        Series {
            name: "train invariance",
            points: smooth(
                history
                    .train
                    .iter()
                    .filter(|p| p.invariance > 0.0)
                    .map(|p| (p.step as f64, p.invariance))
                    .collect(),
            ),
            colour: RGBColor(23, 190, 207),
        },
        Series {
            name: "validation total",
            points: history
                .validation
                .iter()
                .map(|p| (p.step as f64, p.total))
                .collect(),
            colour: RGBColor(214, 39, 40),
        },
    ];
    series.retain(|s| !s.points.is_empty());
    if history.train.len() >= 2 {
        line_plot(
            png,
            "VAE training loss",
            "step",
            "loss per patch",
            &series,
            true,
        )?;
    }
    Ok(())
}

fn write_loss_csv(path: &Path, h: &trav_encoder_train::History) -> Result<()> {
    let mut s = String::from("split,step,total,recon,kl,invariance\n");
    for (split, pts) in [("train", &h.train), ("validation", &h.validation)] {
        for p in pts.iter() {
            s.push_str(&format!(
                "{split},{},{},{},{},{}\n",
                p.step, p.total, p.recon, p.kl, p.invariance
            ));
        }
    }
    std::fs::write(path, s).with_context(|| format!("writing {}", path.display()))
}
