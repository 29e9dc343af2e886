//! Procedural "describable" textures drawn straight at patch resolution: stripes,
//! checkers and grids, dots, blotches and multi-scale noise in random colours — the
//! kinds of pattern DTD is made of, so the VAE learns to describe patterns rather than
//! memorise the training photos.

use rand::Rng;
use rand_pcg::Pcg64Mcg;

use crate::patch::PLANE;
use crate::PATCH_SIZE;

/// Fills `rgb` (3 × 256, channel-major) with one random pattern.
pub fn draw(rng: &mut Pcg64Mcg, rgb: &mut [f32]) {
    let a = random_colour(rng);
    let b = random_colour(rng);
    let mut mask = [0.0f32; PLANE];
    match rng.random_range(0..5u8) {
        0 => stripes(rng, &mut mask),
        1 => grid(rng, &mut mask),
        2 => dots(rng, &mut mask),
        3 => {
            {
                let cell = rng.random_range(2.0..8.0);
                smooth_noise(rng, cell, &mut mask);
            }
            let t = rng.random_range(-0.3..0.3f32);
            let hard = rng.random_range(2.0..30.0f32);
            for m in mask.iter_mut() {
                *m = 1.0 / (1.0 + (-(*m - t) * hard).exp());
            }
        }
        _ => {
            {
                let cell = rng.random_range(0.7..6.0);
                smooth_noise(rng, cell, &mut mask);
            }
            for m in mask.iter_mut() {
                *m = (*m * 0.5 + 0.5).clamp(0.0, 1.0);
            }
        }
    }
    let grain = rng.random_range(0.0..0.08f32);
    for i in 0..PLANE {
        let n = grain * (rng.random::<f32>() * 2.0 - 1.0);
        for c in 0..3 {
            rgb[c * PLANE + i] = (a[c] + (b[c] - a[c]) * mask[i] + n).clamp(0.0, 1.0);
        }
    }
}

fn random_colour(rng: &mut Pcg64Mcg) -> [f32; 3] {
    let h = rng.random::<f32>() * 6.0;
    let s = rng.random::<f32>().powf(1.5);
    let v = rng.random_range(0.1..1.0f32);
    let c = v * s;
    let x = c * (1.0 - ((h % 2.0) - 1.0).abs());
    let (r, g, b) = match h as u8 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r + m, g + m, b + m]
}

fn stripes(rng: &mut Pcg64Mcg, mask: &mut [f32]) {
    let period = rng.random_range(2.0..16.0f32);
    let angle = rng.random_range(0.0..std::f32::consts::PI);
    let duty = rng.random_range(0.2..0.8f32);
    let phase = rng.random::<f32>();
    let (dx, dy) = (angle.cos(), angle.sin());
    for y in 0..PATCH_SIZE {
        for x in 0..PATCH_SIZE {
            let t = ((x as f32 * dx + y as f32 * dy) / period + phase).rem_euclid(1.0);
            mask[y * PATCH_SIZE + x] = if t < duty { 1.0 } else { 0.0 };
        }
    }
}

fn grid(rng: &mut Pcg64Mcg, mask: &mut [f32]) {
    let period = rng.random_range(3.0..12.0f32);
    let width = rng.random_range(0.1..0.5f32);
    let checker = rng.random::<bool>();
    let (ox, oy) = (rng.random::<f32>() * period, rng.random::<f32>() * period);
    for y in 0..PATCH_SIZE {
        for x in 0..PATCH_SIZE {
            let u = ((x as f32 + ox) / period).rem_euclid(1.0);
            let v = ((y as f32 + oy) / period).rem_euclid(1.0);
            mask[y * PATCH_SIZE + x] = if checker {
                (((x as f32 + ox) / period).floor() + ((y as f32 + oy) / period).floor())
                    .rem_euclid(2.0)
            } else if u < width || v < width {
                1.0
            } else {
                0.0
            };
        }
    }
}

fn dots(rng: &mut Pcg64Mcg, mask: &mut [f32]) {
    let count = rng.random_range(1..20);
    let radius = rng.random_range(0.6..4.0f32);
    mask.fill(0.0);
    for _ in 0..count {
        let (cx, cy) = (
            rng.random_range(0.0..16.0f32),
            rng.random_range(0.0..16.0f32),
        );
        for y in 0..PATCH_SIZE {
            for x in 0..PATCH_SIZE {
                let d2 = (x as f32 + 0.5 - cx).powi(2) + (y as f32 + 0.5 - cy).powi(2);
                if d2 <= radius * radius {
                    mask[y * PATCH_SIZE + x] = 1.0;
                }
            }
        }
    }
}

/// Value noise in about [−1, 1]: random values on a lattice of `cell` patch cells,
/// smoothly interpolated, plus one octave at half the cell size.
pub fn smooth_noise(rng: &mut Pcg64Mcg, cell: f32, out: &mut [f32]) {
    out.fill(0.0);
    for (octave, amp) in [(1.0f32, 0.7f32), (0.5, 0.3)] {
        let step = (cell * octave).max(0.5);
        let n = (PATCH_SIZE as f32 / step).ceil() as usize + 2;
        let lattice: Vec<f32> = (0..n * n)
            .map(|_| rng.random::<f32>() * 2.0 - 1.0)
            .collect();
        let (ox, oy) = (rng.random::<f32>(), rng.random::<f32>());
        for y in 0..PATCH_SIZE {
            for x in 0..PATCH_SIZE {
                let (u, v) = (x as f32 / step + ox, y as f32 / step + oy);
                let (iu, iv) = (u.floor() as usize, v.floor() as usize);
                let (fu, fv) = (smooth(u.fract()), smooth(v.fract()));
                let l = |a: usize, b: usize| lattice[(b.min(n - 1)) * n + a.min(n - 1)];
                let top = l(iu, iv) * (1.0 - fu) + l(iu + 1, iv) * fu;
                let bottom = l(iu, iv + 1) * (1.0 - fu) + l(iu + 1, iv + 1) * fu;
                out[y * PATCH_SIZE + x] += amp * (top * (1.0 - fv) + bottom * fv);
            }
        }
    }
}

fn smooth(t: f32) -> f32 {
    t * t * (3.0 - 2.0 * t)
}
