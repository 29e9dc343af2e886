//! The inference engine against candle's own forward pass, and its contract:
//! batch invariance, thread-count invariance, the NaN policy, bad batches.

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use trav_encoder::{
    normalise_patch, EncodeError, Encoder, VaeArch, VaeEncoder, VaeWeights, PATCH_LEN,
};
use trav_encoder_train::{draw_patch, Augment, TextureSet, TrainConfig, Trainer, VaeModel};

fn patches(n: usize, seed: u64) -> Vec<f32> {
    let set = TextureSet::default(); // empty set: procedural patches only
    let mut out = vec![0.0; n * PATCH_LEN];
    for (i, p) in out.chunks_exact_mut(PATCH_LEN).enumerate() {
        draw_patch(&set, &Augment::default(), seed * 1000 + i as u64, p);
    }
    out
}

/// A small model trained for a few steps, so batch-norm statistics are not trivial.
fn trained(arch: VaeArch) -> (Trainer, std::path::PathBuf) {
    let config = TrainConfig {
        arch,
        steps: 5,
        batch: 16,
        validation_patches: 16,
        ..TrainConfig::default()
    };
    let mut t = Trainer::new(config, TextureSet::default()).unwrap();
    for _ in 0..5 {
        t.train_step().unwrap();
    }
    // One folder per call: the tests run in parallel and would share the file.
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("trav-enc-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("w.safetensors");
    t.export_weights(&path).unwrap();
    (t, path)
}

#[test]
fn folded_gemm_inference_matches_candle_eval_forward() {
    for arch in [
        VaeArch::default(),
        VaeArch {
            channels: [8, 12, 20],
            latent: 5,
        },
    ] {
        let (_, path) = trained(arch);
        let weights = VaeWeights::load(&path).unwrap();
        let enc = VaeEncoder::from_weights(&weights).unwrap();
        let n = 150; // two full chunks and a partial one
        let raw = patches(n, 3);
        let ours = enc.encode(&raw).unwrap();

        // candle, in inference mode, on the same weights.
        let mut varmap = VarMap::new();
        let model = VaeModel::new(
            arch,
            VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu),
        )
        .unwrap();
        varmap.load(&path).unwrap();
        let mut x = vec![0.0f32; n * PATCH_LEN];
        for (src, dst) in raw
            .chunks_exact(PATCH_LEN)
            .zip(x.chunks_exact_mut(PATCH_LEN))
        {
            normalise_patch(src, dst);
        }
        let x = Tensor::from_vec(x, (n, 4, 16, 16), &Device::Cpu).unwrap();
        let (mu, _) = model.encode(&x, false).unwrap();
        let reference: Vec<f32> = mu.flatten_all().unwrap().to_vec1().unwrap();
        let scale = reference.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let worst = ours
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            worst <= 1e-4 * scale.max(1.0),
            "{arch:?}: max |diff| {worst} (scale {scale})"
        );
    }
}

#[test]
fn a_patch_encodes_to_the_same_bits_in_any_batch_and_thread_count() {
    let (_, path) = trained(VaeArch::default());
    let enc = VaeEncoder::from_weights(&VaeWeights::load(&path).unwrap()).unwrap();
    let batch = patches(200, 5);
    let full = enc.encode(&batch).unwrap();
    let d = enc.dim();
    for i in [0usize, 63, 64, 137, 199] {
        let alone = enc
            .encode(&batch[i * PATCH_LEN..(i + 1) * PATCH_LEN])
            .unwrap();
        assert_eq!(alone, full[i * d..(i + 1) * d], "patch {i}");
    }
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let serial = one_thread.install(|| enc.encode(&batch).unwrap());
    assert_eq!(serial, full);
}

#[test]
fn unknown_cells_give_a_nan_row_and_leave_the_rest_alone() {
    let (_, path) = trained(VaeArch::default());
    let enc = VaeEncoder::from_weights(&VaeWeights::load(&path).unwrap()).unwrap();
    let mut batch = patches(3, 7);
    let clean = enc.encode(&batch).unwrap();
    batch[PATCH_LEN + 900] = f32::NAN; // an unknown elevation in patch 1
    let out = enc.encode(&batch).unwrap();
    let d = enc.dim();
    assert!(out[d..2 * d].iter().all(|v| v.is_nan()));
    assert_eq!(out[..d], clean[..d]);
    assert_eq!(out[2 * d..], clean[2 * d..]);
    batch[2 * PATCH_LEN] = f32::INFINITY;
    assert!(enc.encode(&batch).unwrap()[2 * d..]
        .iter()
        .all(|v| v.is_nan()));
}

#[test]
fn encoding_ignores_the_absolute_height() {
    let (_, path) = trained(VaeArch::default());
    let enc = VaeEncoder::from_weights(&VaeWeights::load(&path).unwrap()).unwrap();
    let mut batch = patches(4, 9);
    let base = enc.encode(&batch).unwrap();
    for p in batch.chunks_exact_mut(PATCH_LEN) {
        for h in &mut p[768..] {
            *h += 37.25; // exactly representable shift keeps relative heights exact-ish
        }
    }
    let shifted = enc.encode(&batch).unwrap();
    for (a, b) in base.iter().zip(&shifted) {
        assert!((a - b).abs() < 1e-3, "{a} vs {b}");
    }
}

#[test]
fn bad_batches_are_errors_and_empty_batches_are_fine() {
    let (_, path) = trained(VaeArch::default());
    let enc = VaeEncoder::from_weights(&VaeWeights::load(&path).unwrap()).unwrap();
    assert_eq!(enc.encode(&[]).unwrap(), Vec::<f32>::new());
    assert_eq!(
        enc.encode(&[0.0; 1000]),
        Err(EncodeError::RaggedBatch { len: 1000 })
    );
    let mut out = vec![0.0; 3];
    assert!(matches!(
        enc.encode_into(&patches(1, 1), &mut out),
        Err(EncodeError::OutputSize {
            patches: 1,
            dim: 32,
            len: 3
        })
    ));
}
