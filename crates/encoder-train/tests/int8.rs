//! The int8 engine on real texture patches: close to the f32 engine, and the same bits
//! on every kernel this machine has.

use trav_encoder::{Encoder, Kernel, QuantisedVae, VaeEncoder, PATCH_LEN, PATCH_SIZE};
use trav_encoder_train::{draw_patch, Augment, TextureSet};

const PLANE: usize = PATCH_SIZE * PATCH_SIZE;

#[test]
fn int8_latents_are_close_to_f32_and_identical_on_both_kernels() {
    let f = VaeEncoder::default_model().unwrap();
    let q = QuantisedVae::new(&f);
    let set = TextureSet::load_dir(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../data/textures/sim"
    )))
    .unwrap();
    let aug = Augment {
        procedural_fraction: 0.0,
        ..Augment::default()
    };
    let mut patches = vec![0.0; 1000 * PATCH_LEN];
    for (i, p) in patches.chunks_exact_mut(PATCH_LEN).enumerate() {
        draw_patch(&set, &aug, 99 + i as u64, p);
        for v in &mut p[..3 * PLANE] {
            *v = (*v * 255.0).round() / 255.0;
        }
    }
    let want = f.encode(&patches).unwrap();
    let on = |kernel| {
        q.clone()
            .with_kernel(kernel)
            .unwrap()
            .encode(&patches)
            .unwrap()
    };
    let got = on(Kernel::Portable);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for kernel in Kernel::available() {
        assert_eq!(
            bits(&on(kernel)),
            bits(&got),
            "{kernel:?} = portable, bit for bit"
        );
    }
    let (mut err, mut norm) = (0.0f64, 0.0f64);
    for (w, g) in want.chunks_exact(32).zip(got.chunks_exact(32)) {
        err += w
            .iter()
            .zip(g)
            .map(|(a, b)| ((a - b) as f64).powi(2))
            .sum::<f64>()
            .sqrt();
        norm += w.iter().map(|a| (*a as f64).powi(2)).sum::<f64>().sqrt();
    }
    eprintln!(
        "mean |Δ| / mean |z| = {:.4} ({:.4} / {:.4})",
        err / norm,
        err / 1000.0,
        norm / 1000.0
    );
    assert!(err / norm < 0.05);
}
