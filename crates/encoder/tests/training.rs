//! Training: it learns, it is reproducible, and resuming equals not stopping.

use std::path::PathBuf;

use trav_encoder::train::{DataError, TextureSet, TrainConfig, Trainer};
use trav_encoder::{VaeArch, VaeWeights};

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
