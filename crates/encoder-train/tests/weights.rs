//! Bad weight files are clear errors, never panics.

use trav_encoder::{VaeArch, VaeWeights, WeightsError};
use trav_encoder_train::{TextureSet, TrainConfig, Trainer};

/// A tiny untrained model.
fn small_trainer() -> Trainer {
    let config = TrainConfig {
        arch: VaeArch {
            channels: [4, 8, 8],
            latent: 3,
        },
        batch: 4,
        validation_patches: 4,
        ..TrainConfig::default()
    };
    Trainer::new(config, TextureSet::default()).unwrap()
}

fn small_weights() -> Vec<u8> {
    let t = small_trainer();
    // One file per call: the tests run in parallel.
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let path = std::env::temp_dir().join(format!(
        "trav-weights-{}-{n}.safetensors",
        std::process::id()
    ));
    t.export_weights(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    bytes
}

/// Rewrites the JSON header of a safetensors file (8-byte little-endian length + JSON).
fn edit_header(bytes: &[u8], edit: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    edit(&mut header);
    let mut text = serde_json::to_vec(&header).unwrap();
    while !text.len().is_multiple_of(8) {
        text.push(b' ');
    }
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend(text);
    out.extend(&bytes[8 + n..]);
    out
}

#[test]
fn a_good_file_loads() {
    let w = VaeWeights::from_bytes(&small_weights(), "test").unwrap();
    assert_eq!(w.arch().latent, 3);
    assert!(w.tensor_names().contains(&"dec.fc.weight"));
}

#[test]
fn wrong_format_version_and_architecture_are_named() {
    let good = small_weights();
    let e = VaeWeights::from_bytes(
        &edit_header(&good, |h| h["__metadata__"]["format"] = "other".into()),
        "f",
    )
    .unwrap_err();
    assert!(matches!(e, WeightsError::WrongFormat { .. }), "{e}");
    let e = VaeWeights::from_bytes(
        &edit_header(&good, |h| h["__metadata__"]["version"] = "9".into()),
        "f",
    )
    .unwrap_err();
    assert!(
        matches!(&e, WeightsError::UnsupportedVersion { found, .. } if found == "9"),
        "{e}"
    );
    let e = VaeWeights::from_bytes(
        &edit_header(&good, |h| {
            h["__metadata__"]["arch"] = r#"{"channels":[4,8,9],"latent":3}"#.into()
        }),
        "f",
    )
    .unwrap_err();
    assert!(
        matches!(&e, WeightsError::WrongShape { name, .. } if name == "enc.conv2.weight"),
        "{e}"
    );
    let e = VaeWeights::from_bytes(
        &edit_header(&good, |h| h["__metadata__"]["arch"] = "nonsense".into()),
        "f",
    )
    .unwrap_err();
    assert!(matches!(e, WeightsError::BadArchitecture { .. }), "{e}");
    let e = VaeWeights::from_bytes(
        &edit_header(&good, |h| {
            h.as_object_mut().unwrap().remove("enc.mu.bias");
        }),
        "f",
    );
    // Removing a header entry leaves unreferenced bytes: either error is acceptable,
    // but it must be an error.
    assert!(e.is_err());
}

#[test]
fn truncated_and_garbage_files_are_errors() {
    let good = small_weights();
    for cut in [0, 4, 8, 100, good.len() / 2, good.len() - 1] {
        assert!(
            VaeWeights::from_bytes(&good[..cut], "cut").is_err(),
            "cut at {cut}"
        );
    }
    assert!(matches!(
        VaeWeights::from_bytes(b"definitely not weights", "junk"),
        Err(WeightsError::NotSafetensors { .. })
    ));
    let missing = std::path::Path::new("/nonexistent/trav.safetensors");
    assert!(matches!(
        VaeWeights::load(missing),
        Err(WeightsError::Io { .. })
    ));
}

#[test]
fn non_finite_weights_are_rejected() {
    let good = small_weights();
    let n = u64::from_le_bytes(good[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&good[8..8 + n]).unwrap();
    let start = header["enc.mu.weight"]["data_offsets"][0].as_u64().unwrap() as usize;
    let mut bad = good.clone();
    bad[8 + n + start..8 + n + start + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    let e = VaeWeights::from_bytes(&bad, "nan").unwrap_err();
    assert!(
        matches!(&e, WeightsError::NonFinite { name, .. } if name == "enc.mu.weight"),
        "{e}"
    );
}

/// A file's bytes are a function of its content: the same model written several times
/// (each write a fresh metadata map, in a fresh hash order) is the same bytes, with the
/// header's keys in sorted order, and it loads with the ε it was given.
#[test]
fn the_same_model_is_written_as_the_same_bytes() {
    let files: Vec<Vec<u8>> = (0..4).map(|_| small_weights()).collect();
    for f in &files[1..] {
        assert_eq!(f, &files[0]);
    }
    let n = u64::from_le_bytes(files[0][..8].try_into().unwrap()) as usize;
    let header = std::str::from_utf8(&files[0][8..8 + n]).unwrap();
    let keys = [
        "\"arch\"",
        "\"bn_eps\"",
        "\"format\"",
        "\"training\"",
        "\"version\"",
    ];
    let at: Vec<usize> = keys.iter().map(|k| header.find(k).unwrap()).collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "{header}");
    let t = small_trainer();
    let path = std::env::temp_dir().join(format!(
        "trav-weights-eps-{}.safetensors",
        std::process::id()
    ));
    t.export_weights_with_epsilon(&path, Some(0.75)).unwrap();
    let enc = trav_encoder::VaeEncoder::from_weights(&VaeWeights::load(&path).unwrap()).unwrap();
    assert_eq!(trav_encoder::Encoder::epsilon(&enc), 0.75);
    assert!(t
        .export_weights_with_epsilon(&path, Some(f32::NAN))
        .is_err());
    let _ = std::fs::remove_file(&path);
}
