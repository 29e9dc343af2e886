//! Hand-crafted patch features: a fast, explainable baseline for the VAE.
//!
//! Each feature is divided by a documented "typical large value" so that all of them
//! live in roughly [0, 1] and no single one dominates a Euclidean distance (BIRCH's
//! threshold is one radius for all dimensions).
//!
//! | # | feature | scale |
//! |---|---|---|
//! | 0–2 | mean r, g, b | 1 |
//! | 3–5 | standard deviation of r, g, b | ÷ 0.25 |
//! | 6–7 | saturation-weighted mean hue as (cos, sin) — hue is circular, so red at 0.01 and 0.99 agree | 1 |
//! | 8 | mean saturation (HSV) | 1 |
//! | 9 | mean value (HSV) | 1 |
//! | 10 | gradient energy: RMS Sobel gradient of luminance per cell | ÷ 0.25 |
//! | 11 | gradient anisotropy from the structure tensor, (λ₁−λ₂)/(λ₁+λ₂) | 1 |
//! | 12 | slope of the least-squares plane through the heights, radians | ÷ π/4 |
//! | 13 | roughness: RMS residual from that plane, metres | ÷ 0.05 m |
//! | 14 | max step: largest height difference between 4-neighbours, metres | ÷ 0.2 m |

use rayon::prelude::*;

use crate::patch::PLANE;
use crate::{check_batch, patch_is_finite, EncodeError, Encoder, PATCH_LEN, PATCH_SIZE};

/// Length of a hand-crafted feature vector.
pub const HANDCRAFTED_FEATURES: usize = 15;

/// The hand-crafted features' ε ([`Encoder::epsilon`]), chosen on the held-out meadow
/// world (`data/worlds/tuning/meadow.toml`, `scripts/tune.sh`): f0.5 after driving the
/// road / after also crossing the meadow 0.961/0.930 at 0.5, 0.974/0.964 at 0.75,
/// 0.854/0.968 at 1, 0.529/0.971 at 2.
pub const HANDCRAFTED_EPSILON: f32 = 0.75;

/// Colour, texture and geometry statistics of a patch.
#[derive(Clone, Copy, Debug)]
pub struct HandcraftedEncoder {
    cell_size: f32,
}

impl HandcraftedEncoder {
    /// `cell_size` (metres) turns height differences per cell into slopes.
    pub fn new(cell_size: f32) -> Self {
        HandcraftedEncoder { cell_size }
    }

    pub fn cell_size(&self) -> f32 {
        self.cell_size
    }

    fn features(&self, patch: &[f32], out: &mut [f32]) {
        let n = PLANE as f32;
        let (r, g, b) = (
            &patch[..PLANE],
            &patch[PLANE..2 * PLANE],
            &patch[2 * PLANE..3 * PLANE],
        );
        let h = &patch[3 * PLANE..4 * PLANE];
        for (c, ch) in [r, g, b].iter().enumerate() {
            let mean = ch.iter().sum::<f32>() / n;
            let var = ch.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / n;
            out[c] = mean;
            out[3 + c] = var.sqrt() / 0.25;
        }
        let (mut hx, mut hy, mut sat, mut val) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
        let mut luma = [0.0f32; PLANE];
        for i in 0..PLANE {
            let (hue, s, v) = hsv(r[i], g[i], b[i]);
            let angle = hue * std::f32::consts::TAU;
            hx += s * angle.cos();
            hy += s * angle.sin();
            sat += s;
            val += v;
            luma[i] = 0.299 * r[i] + 0.587 * g[i] + 0.114 * b[i];
        }
        out[6] = hx / n;
        out[7] = hy / n;
        out[8] = sat / n;
        out[9] = val / n;

        // Sobel on the interior (14×14), normalised to a per-cell derivative.
        let (mut jxx, mut jyy, mut jxy) = (0.0f32, 0.0f32, 0.0f32);
        let at = |x: usize, y: usize| luma[y * PATCH_SIZE + x];
        for y in 1..PATCH_SIZE - 1 {
            for x in 1..PATCH_SIZE - 1 {
                let gx = (at(x + 1, y - 1) + 2.0 * at(x + 1, y) + at(x + 1, y + 1)
                    - at(x - 1, y - 1)
                    - 2.0 * at(x - 1, y)
                    - at(x - 1, y + 1))
                    / 8.0;
                let gy = (at(x - 1, y + 1) + 2.0 * at(x, y + 1) + at(x + 1, y + 1)
                    - at(x - 1, y - 1)
                    - 2.0 * at(x, y - 1)
                    - at(x + 1, y - 1))
                    / 8.0;
                jxx += gx * gx;
                jyy += gy * gy;
                jxy += gx * gy;
            }
        }
        let inner = ((PATCH_SIZE - 2) * (PATCH_SIZE - 2)) as f32;
        out[10] = ((jxx + jyy) / inner).sqrt() / 0.25;
        let trace = jxx + jyy;
        out[11] = if trace > 1e-12 {
            ((jxx - jyy).powi(2) + 4.0 * jxy * jxy).sqrt() / trace
        } else {
            0.0
        };

        // Plane fit h = a + bx·x + by·y over the centred grid (x, y symmetric, so the
        // normal equations decouple), in f64: heights are absolute.
        let c = (PATCH_SIZE as f64 - 1.0) / 2.0;
        let (mut sh, mut sxh, mut syh, mut sxx) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for y in 0..PATCH_SIZE {
            for x in 0..PATCH_SIZE {
                let v = h[y * PATCH_SIZE + x] as f64;
                let (dx, dy) = (x as f64 - c, y as f64 - c);
                sh += v;
                sxh += dx * v;
                syh += dy * v;
                sxx += dx * dx;
            }
        }
        let mean_h = sh / PLANE as f64;
        let (bx, by) = (sxh / sxx, syh / sxx);
        let mut resid = 0.0f64;
        for y in 0..PATCH_SIZE {
            for x in 0..PATCH_SIZE {
                let fit = mean_h + bx * (x as f64 - c) + by * (y as f64 - c);
                resid += (h[y * PATCH_SIZE + x] as f64 - fit).powi(2);
            }
        }
        let grade = (bx * bx + by * by).sqrt() / self.cell_size as f64;
        out[12] = (grade.atan() / std::f64::consts::FRAC_PI_4) as f32;
        out[13] = ((resid / PLANE as f64).sqrt() / 0.05) as f32;
        let mut step = 0.0f32;
        for y in 0..PATCH_SIZE {
            for x in 0..PATCH_SIZE {
                let v = h[y * PATCH_SIZE + x];
                if x + 1 < PATCH_SIZE {
                    step = step.max((v - h[y * PATCH_SIZE + x + 1]).abs());
                }
                if y + 1 < PATCH_SIZE {
                    step = step.max((v - h[(y + 1) * PATCH_SIZE + x]).abs());
                }
            }
        }
        out[14] = step / 0.2;
    }
}

impl Default for HandcraftedEncoder {
    /// 0.1 m cells, the paper's best resolution.
    fn default() -> Self {
        HandcraftedEncoder::new(0.1)
    }
}

/// RGB in [0, 1] → (hue in [0, 1), saturation, value).
fn hsv(r: f32, g: f32, b: f32) -> (f32, f32, f32) {
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let delta = max - min;
    let s = if max > 0.0 { delta / max } else { 0.0 };
    if delta <= 0.0 {
        return (0.0, s, max);
    }
    let h = if max == r {
        ((g - b) / delta).rem_euclid(6.0)
    } else if max == g {
        (b - r) / delta + 2.0
    } else {
        (r - g) / delta + 4.0
    };
    (h / 6.0, s, max)
}

impl Encoder for HandcraftedEncoder {
    fn dim(&self) -> usize {
        HANDCRAFTED_FEATURES
    }

    fn name(&self) -> &str {
        "handcrafted"
    }

    /// Chosen on the held-out meadow world (`scripts/tune.sh`).
    fn epsilon(&self) -> f32 {
        HANDCRAFTED_EPSILON
    }

    fn encode_into(&self, patches: &[f32], out: &mut [f32]) -> Result<(), EncodeError> {
        check_batch(patches, out, HANDCRAFTED_FEATURES)?;
        patches
            .par_chunks(PATCH_LEN)
            .zip(out.par_chunks_mut(HANDCRAFTED_FEATURES))
            .with_min_len(64)
            .for_each(|(p, o)| {
                if patch_is_finite(p) {
                    self.features(p, o);
                } else {
                    o.fill(f32::NAN);
                }
            });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hsv_matches_known_colours() {
        assert_eq!(hsv(1.0, 0.0, 0.0), (0.0, 1.0, 1.0));
        let (h, s, v) = hsv(0.0, 0.5, 0.0);
        assert!((h - 1.0 / 3.0).abs() < 1e-6 && s == 1.0 && v == 0.5);
        assert_eq!(hsv(0.3, 0.3, 0.3), (0.0, 0.0, 0.3));
    }
}
