//! The shipped weights encode committed patches to committed latents.
//!
//! A change to the weights, the normalisation or the kernel shows up here. After
//! deliberately retraining, regenerate with
//! `TRAV_REGENERATE_GOLDEN=1 cargo test -p trav-encoder-train --test integration golden` and say why in
//! the commit.

use trav_encoder::{Encoder, HandcraftedEncoder, Kernel, QuantisedVae, VaeEncoder, PATCH_LEN};
use trav_encoder_train::{draw_patch, Augment, TextureSet};

const FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/golden.json");

fn golden_patches() -> Vec<f32> {
    let set = TextureSet::load_dir(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../data/textures/sim"
    )))
    .expect("the sim textures are in the repository");
    let mut out = vec![0.0; 6 * PATCH_LEN];
    for (i, p) in out.chunks_exact_mut(PATCH_LEN).enumerate() {
        let aug = Augment {
            procedural_fraction: if i < 4 { 0.0 } else { 1.0 },
            ..Augment::default()
        };
        draw_patch(&set, &aug, 4242 + i as u64, p);
    }
    out
}

#[test]
fn shipped_weights_encode_committed_patches_to_committed_values() {
    let vae = VaeEncoder::default_model().expect("the shipped weights load");
    if std::env::var_os("TRAV_REGENERATE_GOLDEN").is_some() {
        let patches = golden_patches();
        let json = serde_json::json!({
            "patches": patches,
            "vae": vae.encode(&patches).unwrap(),
            "handcrafted": HandcraftedEncoder::default().encode(&patches).unwrap(),
        });
        std::fs::create_dir_all(std::path::Path::new(FIXTURE).parent().unwrap()).unwrap();
        std::fs::write(FIXTURE, serde_json::to_string(&json).unwrap()).unwrap();
    }
    let fixture: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(FIXTURE).expect("golden fixture")).unwrap();
    let floats = |k: &str| -> Vec<f32> {
        fixture[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap() as f32)
            .collect()
    };
    let patches = floats("patches");
    for (name, enc, tol) in [
        ("vae", &vae as &dyn Encoder, 1e-4f32),
        (
            "handcrafted",
            &HandcraftedEncoder::default() as &dyn Encoder,
            1e-5,
        ),
    ] {
        let got = enc.encode(&patches).unwrap();
        let want = floats(name);
        assert_eq!(got.len(), want.len());
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!(
                (g - w).abs() <= tol * w.abs().max(1.0),
                "{name}[{i}]: {g} vs {w}"
            );
        }
    }
}

/// The int8 engine is integer arithmetic plus one fixed `f32` epilogue: its latents are
/// the same bits on every machine and kernel, so the fixture is matched exactly.
/// (Regenerate with `TRAV_REGENERATE_GOLDEN_INT8=1` after a deliberate change.)
#[test]
fn int8_engine_encodes_committed_patches_to_committed_bits_on_every_kernel() {
    const INT8: &str = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/golden-int8.json"
    );
    let fixture: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(FIXTURE).expect("golden fixture")).unwrap();
    let patches: Vec<f32> = fixture["patches"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap() as f32)
        .collect();
    let q = QuantisedVae::default_model().expect("the shipped weights load");
    if std::env::var_os("TRAV_REGENERATE_GOLDEN_INT8").is_some() {
        let bits: Vec<u32> = q
            .encode(&patches)
            .unwrap()
            .iter()
            .map(|v| v.to_bits())
            .collect();
        std::fs::write(
            INT8,
            serde_json::to_string(&serde_json::json!({ "vae_int8_bits": bits })).unwrap(),
        )
        .unwrap();
    }
    let want: Vec<u32> = serde_json::from_str::<serde_json::Value>(
        &std::fs::read_to_string(INT8).expect("int8 golden fixture"),
    )
    .unwrap()["vae_int8_bits"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as u32)
        .collect();
    for kernel in Kernel::available() {
        let got: Vec<u32> = q
            .clone()
            .with_kernel(kernel)
            .unwrap()
            .encode(&patches)
            .unwrap()
            .iter()
            .map(|v| v.to_bits())
            .collect();
        assert_eq!(got, want, "{kernel:?}");
    }
}
