//! Training: it learns, it is reproducible, and resuming equals not stopping.

use std::path::PathBuf;

use trav_encoder::{Encoder, VaeArch, VaeEncoder, VaeWeights, PATCH_LEN};
use trav_encoder_train::{
    draw_patch, draw_views, Augment, DataError, TextureSet, TrainConfig, Trainer, ViewAugment,
};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("trav-train-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A DTD-shaped folder: images/<category>/*.jpg (and a PNG, and a non-image).
fn dtd_folder(name: &str) -> PathBuf {
    let root = temp_dir(name);
    for (cat, colour) in [("banded", [200u8, 40, 40]), ("dotted", [30, 90, 200])] {
        let dir = root.join("images").join(cat);
        std::fs::create_dir_all(&dir).unwrap();
        let img = image::RgbImage::from_fn(64, 48, |x, y| {
            let k = ((x / 4 + y / 6) % 2) as u8;
            image::Rgb([
                colour[0] / (1 + k),
                colour[1] / (1 + k),
                colour[2] / (1 + k),
            ])
        });
        img.save(dir.join(format!("{cat}_0001.jpg"))).unwrap();
        img.save(dir.join(format!("{cat}_0002.png"))).unwrap();
        std::fs::write(dir.join("notes.txt"), "not an image").unwrap();
    }
    std::fs::write(root.join("images/banded/broken.jpg"), b"not a jpeg").unwrap();
    root
}

fn small(steps: u64) -> TrainConfig {
    TrainConfig {
        arch: VaeArch {
            channels: [8, 16, 16],
            latent: 8,
        },
        steps,
        batch: 32,
        warmup: 5,
        validation_patches: 64,
        ..TrainConfig::default()
    }
}

#[test]
fn dtd_layout_loads_recursively_and_reports_unreadable_files() {
    let set = TextureSet::load_dir(&dtd_folder("dtd-load")).unwrap();
    assert_eq!(set.textures.len(), 4);
    assert_eq!(set.skipped.len(), 1, "{:?}", set.skipped);
    assert!(set.skipped[0].0.ends_with("broken.jpg"));
    let empty = temp_dir("empty");
    assert!(matches!(
        TextureSet::load_dir(&empty),
        Err(DataError::Empty(_))
    ));
    assert!(matches!(
        TextureSet::load_dir(&empty.join("missing")),
        Err(DataError::Io { .. })
    ));
}

#[test]
fn the_loss_falls() {
    let set = TextureSet::load_dir(&dtd_folder("dtd-loss")).unwrap();
    let mut t = Trainer::new(small(60), set).unwrap();
    let before = t.validate().unwrap();
    for _ in 0..60 {
        t.train_step().unwrap();
    }
    let after = t.validate().unwrap();
    assert!(
        after.recon < 0.75 * before.recon,
        "validation reconstruction {} → {}",
        before.recon,
        after.recon
    );
}

#[test]
fn same_seed_same_weights_and_resume_equals_an_unbroken_run() {
    let set = TextureSet::load_dir(&dtd_folder("dtd-resume")).unwrap();
    let dir = temp_dir("resume");
    let mut straight = Trainer::new(small(6), set.clone()).unwrap();
    for _ in 0..6 {
        straight.train_step().unwrap();
    }
    straight
        .export_weights(&dir.join("straight.safetensors"))
        .unwrap();

    let mut first = Trainer::new(small(6), set.clone()).unwrap();
    for _ in 0..3 {
        first.train_step().unwrap();
    }
    first
        .save_checkpoint(&dir.join("ckpt.safetensors"))
        .unwrap();
    drop(first);
    let mut resumed = Trainer::resume(&dir.join("ckpt.safetensors"), set, None).unwrap();
    assert_eq!(resumed.step(), 3);
    while resumed.step() < 6 {
        resumed.train_step().unwrap();
    }
    resumed
        .export_weights(&dir.join("resumed.safetensors"))
        .unwrap();

    let a = VaeWeights::load(&dir.join("straight.safetensors")).unwrap();
    let b = VaeWeights::load(&dir.join("resumed.safetensors")).unwrap();
    assert_eq!(a.tensor_names(), b.tensor_names());
    for name in a.tensor_names() {
        assert_eq!(a.tensor(name), b.tensor(name), "tensor {name}");
    }
    assert_eq!(
        straight.history().train,
        resumed.history().train,
        "the loss history continues across the resume"
    );
}

/// Two views of one ground are drawn from the seed alone, differ from each other (place,
/// heading, jitter), and are closer to each other than two patches of different draws
/// (their colour and relief come from one texture and one relief).
#[test]
fn two_views_of_one_ground_are_alike_and_reproducible() {
    let set = TextureSet::load_dir(&dtd_folder("dtd-views")).unwrap();
    let (aug, view) = (Augment::default(), ViewAugment::default());
    let draw = |seed: u64| {
        let (mut a, mut b) = (vec![0.0f32; PATCH_LEN], vec![0.0f32; PATCH_LEN]);
        draw_views(&set, &aug, &view, seed, &mut a, &mut b);
        (a, b)
    };
    // Per channel: mean colour and relief range, the statistics two views share.
    let summary = |p: &[f32]| -> Vec<f32> {
        p.chunks_exact(PATCH_LEN / 4)
            .enumerate()
            .map(|(c, plane)| {
                let (lo, hi) = plane
                    .iter()
                    .fold((f32::MAX, f32::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
                if c < 3 {
                    plane.iter().sum::<f32>() / plane.len() as f32
                } else {
                    hi - lo
                }
            })
            .collect()
    };
    let dist = |x: &[f32], y: &[f32]| -> f32 {
        summary(x)
            .iter()
            .zip(summary(y))
            .map(|(p, q)| (p - q).abs())
            .sum()
    };
    let (mut same, mut other) = (0.0, 0.0);
    for seed in 0..200u64 {
        let (a, b) = draw(seed);
        assert_eq!(
            (a.clone(), b.clone()),
            draw(seed),
            "seed {seed} redraws the same pair"
        );
        assert_ne!(a, b, "the two views of seed {seed} are two different cuts");
        let (c, _) = draw(seed + 1000);
        same += dist(&a, &b);
        other += dist(&a, &c);
    }
    assert!(
        same < 0.6 * other,
        "views {same} vs different grounds {other}"
    );
    // The plain VAE's patches do not depend on the views' drawing.
    let (mut p, mut q) = (vec![0.0f32; PATCH_LEN], vec![0.0f32; PATCH_LEN]);
    draw_patch(&set, &aug, 7, &mut p);
    draw_patch(&set, &aug, 7, &mut q);
    assert_eq!(p, q);
}

/// With an invariance term the two views' latents are pulled together: after training,
/// their µ are closer (relative to the latents' spread) than without it, from the same
/// seed and steps.
#[test]
fn the_invariance_term_brings_two_views_together() {
    let set = TextureSet::load_dir(&dtd_folder("dtd-invariance")).unwrap();
    let dir = temp_dir("invariance");
    let trained = |invariance: f64, name: &str| -> VaeEncoder {
        let mut t = Trainer::new(
            TrainConfig {
                invariance,
                ..small(40)
            },
            set.clone(),
        )
        .unwrap();
        for _ in 0..40 {
            let p = t.train_step().unwrap();
            assert!(p.total.is_finite());
            assert_eq!(p.invariance > 0.0, invariance > 0.0, "{p:?}");
        }
        let path = dir.join(format!("{name}.safetensors"));
        t.export_weights(&path).unwrap();
        VaeEncoder::from_weights(&VaeWeights::load(&path).unwrap()).unwrap()
    };
    let (aug, view) = (Augment::default(), ViewAugment::default());
    let ratio = |enc: &VaeEncoder| -> f32 {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for seed in 0..64u64 {
            let (mut x, mut y) = (vec![0.0f32; PATCH_LEN], vec![0.0f32; PATCH_LEN]);
            draw_views(&set, &aug, &view, 50_000 + seed, &mut x, &mut y);
            a.extend(x);
            b.extend(y);
        }
        let (za, zb) = (enc.encode(&a).unwrap(), enc.encode(&b).unwrap());
        let d = enc.dim();
        let sq = |p: &[f32], q: &[f32]| p.iter().zip(q).map(|(u, v)| (u - v).powi(2)).sum::<f32>();
        let n = za.len() / d;
        let views: f32 = (0..n)
            .map(|i| sq(&za[i * d..][..d], &zb[i * d..][..d]))
            .sum();
        let others: f32 = (0..n)
            .map(|i| sq(&za[i * d..][..d], &zb[((i + 1) % n) * d..][..d]))
            .sum();
        views / others
    };
    let (plain, invariant) = (ratio(&trained(0.0, "plain")), ratio(&trained(10.0, "inv")));
    assert!(
        invariant < 0.8 * plain,
        "view distance / other distance: plain {plain}, invariant {invariant}"
    );
}

#[test]
fn impossible_configurations_are_refused() {
    for bad in [
        TrainConfig {
            batch: 1,
            ..small(1)
        },
        TrainConfig {
            lr: -1.0,
            ..small(1)
        },
        TrainConfig {
            beta: f64::NAN,
            ..small(1)
        },
        TrainConfig {
            invariance: -1.0,
            ..small(1)
        },
        TrainConfig {
            invariance: 1.0,
            batch: 33,
            ..small(1)
        },
        TrainConfig {
            arch: VaeArch {
                channels: [0, 8, 8],
                latent: 4,
            },
            ..small(1)
        },
    ] {
        assert!(Trainer::new(bad, TextureSet::default()).is_err());
    }
}
