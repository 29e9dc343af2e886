//! Hand-crafted features on patches whose statistics are known by construction.

use trav_encoder::{Encoder, HandcraftedEncoder, HANDCRAFTED_FEATURES, PATCH_LEN};

fn uniform(r: f32, g: f32, b: f32, height: impl Fn(usize, usize) -> f32) -> Vec<f32> {
    let mut p = vec![0.0; PATCH_LEN];
    for y in 0..16 {
        for x in 0..16 {
            let i = y * 16 + x;
            p[i] = r;
            p[256 + i] = g;
            p[512 + i] = b;
            p[768 + i] = height(x, y);
        }
    }
    p
}

fn features(p: &[f32]) -> Vec<f32> {
    HandcraftedEncoder::new(0.1).encode(p).unwrap()
}

#[test]
fn a_flat_uniform_patch_has_its_colour_and_no_texture_or_relief() {
    let f = features(&uniform(0.2, 0.6, 0.4, |_, _| 123.0));
    assert_eq!(f.len(), HANDCRAFTED_FEATURES);
    assert!((f[0] - 0.2).abs() < 1e-6 && (f[1] - 0.6).abs() < 1e-6 && (f[2] - 0.4).abs() < 1e-6);
    for (i, v) in f
        .iter()
        .enumerate()
        .filter(|(i, _)| [3, 4, 5, 10, 11, 12, 13, 14].contains(i))
    {
        assert!(v.abs() < 1e-5, "feature {i} = {v}");
    }
    // green-cyan: hue 150°, saturation 2/3, value 0.6
    let s = 2.0 / 3.0;
    let hue = 150f32.to_radians();
    assert!((f[6] - s * hue.cos()).abs() < 1e-5 && (f[7] - s * hue.sin()).abs() < 1e-5);
    assert!((f[8] - s).abs() < 1e-5 && (f[9] - 0.6).abs() < 1e-6);
}

#[test]
fn slope_roughness_and_step_are_measured_in_metres_and_radians() {
    // 20 % grade along x at 0.1 m cells: 0.02 m per cell.
    let f = features(&uniform(0.5, 0.5, 0.5, |x, _| 10.0 + 0.02 * x as f32));
    let expected = 0.2f32.atan() / std::f32::consts::FRAC_PI_4;
    assert!(
        (f[12] - expected).abs() < 1e-4,
        "slope {} vs {expected}",
        f[12]
    );
    assert!(f[13].abs() < 1e-3, "a plane has no roughness: {}", f[13]);
    assert!((f[14] - 0.02 / 0.2).abs() < 1e-4, "max step {}", f[14]);

    // A 0.3 m step between columns 7 and 8.
    let f = features(&uniform(
        0.5,
        0.5,
        0.5,
        |x, _| if x < 8 { 0.0 } else { 0.3 },
    ));
    assert!((f[14] - 0.3 / 0.2).abs() < 1e-5, "max step {}", f[14]);
    assert!(f[13] > 0.5, "a step is rough for a plane fit: {}", f[13]);
}

#[test]
fn hue_is_circular() {
    // Two reds on either side of hue 0 are neighbours, not opposites.
    let a = features(&uniform(1.0, 0.0, 0.06, |_, _| 0.0)); // hue ≈ 0.99
    let b = features(&uniform(1.0, 0.06, 0.0, |_, _| 0.0)); // hue ≈ 0.01
    assert!((a[6] - b[6]).abs() < 0.01 && (a[7] + b[7]).abs() < 0.01 && a[7].abs() < 0.1);
}

#[test]
fn stripes_are_anisotropic_and_textured() {
    let mut p = uniform(0.0, 0.0, 0.0, |_, _| 0.0);
    for y in 0..16 {
        for x in 0..16 {
            let v = if (x / 2) % 2 == 0 { 0.9 } else { 0.1 };
            for c in 0..3 {
                p[c * 256 + y * 16 + x] = v;
            }
        }
    }
    let f = features(&p);
    assert!(f[10] > 0.5, "gradient energy {}", f[10]);
    assert!(
        f[11] > 0.99,
        "vertical stripes are fully anisotropic: {}",
        f[11]
    );
}

#[test]
fn unknown_cells_give_nan_features() {
    let mut batch = uniform(0.5, 0.5, 0.5, |_, _| 0.0);
    batch.extend(uniform(0.5, 0.5, 0.5, |_, _| 0.0));
    batch[PATCH_LEN + 5] = f32::NAN;
    let f = features(&batch);
    assert!(f[..HANDCRAFTED_FEATURES].iter().all(|v| v.is_finite()));
    assert!(f[HANDCRAFTED_FEATURES..].iter().all(|v| v.is_nan()));
}
