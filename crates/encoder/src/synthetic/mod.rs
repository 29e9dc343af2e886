//! Synthetic patches without any dataset: procedural colour patterns (stripes, dots,
//! grids, blotches, noise) over synthesised relief, with colour jitter. The int8
//! engine calibrates its activation scales on them, and training mixes them with
//! texture crops (`trav-encoder-train`).
//!
//! Each patch is a pure function of its seed, so calibration is the same on every
//! machine and thread count.

pub mod procedural;

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

use crate::patch::PLANE;
use crate::{turned_source, PATCH_LEN, PATCH_SIZE};

/// How patches are drawn.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Augment {
    /// Fraction of patches drawn procedurally (stripes, dots, grids, blotches, noise).
    pub procedural_fraction: f32,
    /// Range of source pixels per map cell (log-uniform).
    pub scale: (f32, f32),
    /// Brightness, contrast and saturation jitter: factors in [1 − j, 1 + j].
    pub colour_jitter: f32,
}

impl Default for Augment {
    fn default() -> Self {
        Augment {
            procedural_fraction: 0.3,
            scale: (0.5, 6.0),
            colour_jitter: 0.25,
        }
    }
}

/// Draws one procedural patch (the crate's patch contract: r, g, b in [0, 1],
/// elevation in m) from its seed.
pub fn draw_procedural_patch(aug: &Augment, seed: u64, out: &mut [f32]) {
    debug_assert_eq!(out.len(), PATCH_LEN);
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    procedural::draw(&mut rng, &mut out[..3 * PLANE]);
    jitter_colour(aug.colour_jitter, &mut rng, &mut out[..3 * PLANE]);
    synthesise_height(&mut rng, &mut out[3 * PLANE..]);
}

/// A plane turned by `rot` quarter turns, then mirrored across its columns if `flip`.
pub fn turn_plane(plane: &mut [f32], rot: u8, flip: bool) {
    let n = PATCH_SIZE;
    let src: Vec<f32> = plane.to_vec();
    for row in 0..n {
        for col in 0..n {
            let (r, q) = turned_source(row, col, rot, flip);
            plane[row * n + col] = src[r * n + q];
        }
    }
}

/// Brightness, contrast, saturation and white-balance jitter of factor `j`.
pub fn jitter_colour(j: f32, rng: &mut Pcg64Mcg, rgb: &mut [f32]) {
    if j <= 0.0 {
        return;
    }
    let mut f = || rng.random_range(1.0 - j..=1.0 + j);
    let (brightness, contrast, saturation) = (f(), f(), f());
    let gains = [f() * 0.3 + 0.7, f() * 0.3 + 0.7, f() * 0.3 + 0.7];
    let norm = (gains[0] + gains[1] + gains[2]) / 3.0;
    let mean = rgb.iter().sum::<f32>() / rgb.len() as f32;
    for i in 0..PLANE {
        let grey = 0.299 * rgb[i] + 0.587 * rgb[PLANE + i] + 0.114 * rgb[2 * PLANE + i];
        for c in 0..3 {
            let v = &mut rgb[c * PLANE + i];
            let mut x = grey + (*v - grey) * saturation;
            x = mean + (x - mean) * contrast;
            x *= brightness * gains[c] / norm;
            *v = x.clamp(0.0, 1.0);
        }
    }
}

/// Relief at 0.1 m cells: a random absolute offset plus flat / slope / step / bumps /
/// rough ground, and optional fine roughness on top.
pub fn synthesise_height(rng: &mut Pcg64Mcg, h: &mut [f32]) {
    const CELL: f32 = 0.1;
    let offset = rng.random_range(-50.0..50.0f32);
    let c = (PATCH_SIZE as f32 - 1.0) / 2.0;
    let kind = rng.random::<f32>();
    let angle = rng.random_range(0.0..std::f32::consts::TAU);
    let (dx, dy) = (angle.cos(), angle.sin());
    h.fill(0.0);
    if kind < 0.35 {
        // flat
    } else if kind < 0.55 {
        let grade = rng.random_range(0.0..0.7f32.tan());
        for y in 0..PATCH_SIZE {
            for x in 0..PATCH_SIZE {
                h[y * PATCH_SIZE + x] = grade * CELL * ((x as f32 - c) * dx + (y as f32 - c) * dy);
            }
        }
    } else if kind < 0.7 {
        let height = rng.random_range(0.05..0.5f32) * if rng.random() { 1.0 } else { -1.0 };
        let at = rng.random_range(-5.0..5.0f32);
        let soft = rng.random_range(0.05..1.5f32);
        for y in 0..PATCH_SIZE {
            for x in 0..PATCH_SIZE {
                let s = (x as f32 - c) * dx + (y as f32 - c) * dy - at;
                h[y * PATCH_SIZE + x] = height / (1.0 + (-s / soft).exp());
            }
        }
    } else if kind < 0.85 {
        for _ in 0..rng.random_range(1..=4) {
            let (bx, by) = (
                rng.random_range(0.0..16.0f32),
                rng.random_range(0.0..16.0f32),
            );
            let sigma = rng.random_range(1.0..4.0f32);
            let amp = rng.random_range(-0.3..0.3f32);
            for y in 0..PATCH_SIZE {
                for x in 0..PATCH_SIZE {
                    let d2 = (x as f32 - bx).powi(2) + (y as f32 - by).powi(2);
                    h[y * PATCH_SIZE + x] += amp * (-d2 / (2.0 * sigma * sigma)).exp();
                }
            }
        }
    } else {
        let sigma = rng.random_range(0.02..0.15f32);
        {
            let cell = rng.random_range(1.0..4.0);
            procedural::smooth_noise(rng, cell, h);
        }
        for v in h.iter_mut() {
            *v *= sigma * 2.0;
        }
    }
    if rng.random::<f32>() < 0.5 {
        let sigma = rng.random_range(0.0..0.03f32);
        for v in h.iter_mut() {
            *v += sigma * (rng.random::<f32>() * 2.0 - 1.0);
        }
    }
    for v in h.iter_mut() {
        *v += offset;
    }
}
