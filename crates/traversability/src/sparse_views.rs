//! Sparse views of a learned window: the same ground as the sensors will see it further
//! away.
//!
//! Why: the learner's windows lie under the robot, where the map was observed densely
//! on the way there. Beyond a few metres a spinning LiDAR leaves rings of coloured
//! points a metre or more apart, and the layer reads such a window only after its gaps
//! are filled ([`crate::fill`]): one or two bands of the ground's colour smeared across
//! the window. The encoders place that smeared window far from the dense one, so the
//! ground the robot has driven on stays unjudged-as-traversable a few metres away. A
//! sparse view keeps a few parallel bands of a learned window (random orientation,
//! spacing and width, a few cells dropped along them), drops the rest and fills it by
//! the layer's very rule; the learner inserts those views beside the window itself.
//!
//! Each view is a pure function of the window's contents, so learning stays
//! reproducible whatever the order windows arrive in.

use trav_encoder::{PATCH_CHANNELS, PATCH_LEN, PATCH_SIZE};

use crate::fill::fill_gaps;
use crate::patches::InputLayers;

const CELLS: usize = PATCH_SIZE * PATCH_SIZE;

/// How a window is thinned into its sparse views.
#[derive(Clone, Copy, Debug)]
pub struct SparseViews {
    /// Views per window.
    pub count: usize,
    /// The layer's `fill_reach`.
    pub fill_reach: usize,
    /// Fewest cells a view keeps (the layer's least observed share of a window).
    pub min_kept: usize,
    /// Most cells the fill may leave unknown (the layer's `max_unknown`).
    pub max_unknown: usize,
}

/// Draws after which a view that keeps too few cells is given up.
const TRIES: u64 = 8;

impl SparseViews {
    /// Appends the sparse views of `patch` (channel-major, every cell known) to `out`;
    /// returns how many were appended (a view that keeps too few cells after
    /// [`TRIES`] draws, or leaves too many unknown after the fill, is left out).
    pub fn append(&self, patch: &[f32], out: &mut Vec<f32>) -> usize {
        debug_assert_eq!(patch.len(), PATCH_LEN);
        let seed = content_seed(patch);
        let mut appended = 0;
        let mut planes: [Vec<f32>; PATCH_CHANNELS] = std::array::from_fn(|_| vec![0.0; CELLS]);
        let mut view = vec![0.0f32; PATCH_LEN];
        for v in 0..self.count as u64 {
            let Some(keep) = (0..TRIES)
                .map(|t| band_mask(mix(seed, v * TRIES + t)))
                .find(|m| m.iter().filter(|&&k| k).count() >= self.min_kept)
            else {
                continue;
            };
            for (c, plane) in planes.iter_mut().enumerate() {
                for (k, p) in plane.iter_mut().enumerate() {
                    *p = if keep[k] {
                        patch[c * CELLS + k]
                    } else {
                        f32::NAN
                    };
                }
                fill_gaps(plane, PATCH_SIZE, self.fill_reach);
            }
            if InputLayers::view(&planes, PATCH_SIZE).read(0, 0, self.max_unknown, &mut view) {
                out.extend_from_slice(&view);
                appended += 1;
            }
        }
        appended
    }
}

/// Which cells of a window a sparse view keeps: parallel bands 1–2 cells wide, 3–12
/// cells apart, at a random orientation and phase, with one cell in five along them
/// dropped (a ring's points do not land in every cell it crosses).
fn band_mask(seed: u64) -> [bool; CELLS] {
    let mut rng = SplitMix(seed);
    let angle = rng.unit() * std::f64::consts::PI;
    let spacing = 3.0 + 9.0 * rng.unit();
    let width = 1.0 + rng.unit();
    let phase = rng.unit() * spacing;
    let (s, c) = angle.sin_cos();
    let mut keep = [false; CELLS];
    for (k, cell) in keep.iter_mut().enumerate() {
        let (x, y) = ((k % PATCH_SIZE) as f64, (k / PATCH_SIZE) as f64);
        let across = (x * c + y * s + phase).rem_euclid(spacing);
        *cell = across < width && rng.unit() >= 0.2;
    }
    keep
}

/// A seed from the window's bits (FNV-1a over them).
fn content_seed(patch: &[f32]) -> u64 {
    patch.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, v| {
        (h ^ v.to_bits() as u64).wrapping_mul(0x0000_0100_0000_01B3)
    })
}

fn mix(a: u64, b: u64) -> u64 {
    SplitMix(a ^ b.wrapping_mul(0x9E37_79B9_7F4A_7C15)).next()
}

/// SplitMix64: small, seedable, and the same on every platform.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn views() -> SparseViews {
        SparseViews {
            count: 6,
            fill_reach: 16,
            min_kept: 26,
            max_unknown: 25,
        }
    }

    /// A window of one colour and height stays that window in every view (the fill
    /// only copies what was kept), and a textured window's views are distinct from it
    /// and from each other, keep its values' range, and are the same on every call.
    #[test]
    fn views_fill_from_kept_bands_and_are_reproducible() {
        let flat: Vec<f32> = (0..PATCH_LEN).map(|o| 0.1 * (o / CELLS) as f32).collect();
        let mut out = Vec::new();
        assert_eq!(views().append(&flat, &mut out), 6);
        for view in out.chunks(PATCH_LEN) {
            for (a, b) in view.iter().zip(&flat) {
                assert!((a - b).abs() < 1e-6);
            }
        }
        let textured: Vec<f32> = (0..PATCH_LEN)
            .map(|o| ((o * 2_654_435_761) % 1000) as f32 / 1000.0)
            .collect();
        let mut first = Vec::new();
        assert_eq!(views().append(&textured, &mut first), 6);
        let mut again = Vec::new();
        views().append(&textured, &mut again);
        assert_eq!(first, again);
        let all: Vec<&[f32]> = first.chunks(PATCH_LEN).collect();
        for (k, a) in all.iter().enumerate() {
            assert_ne!(*a, &textured[..]);
            assert!(a.iter().all(|v| (0.0..1.0).contains(v)));
            for b in &all[k + 1..] {
                assert_ne!(a, b);
            }
        }
    }

    /// Every mask keeps bands, not scattered cells: most kept cells have a kept
    /// 8-neighbour, and no mask keeps more than two thirds of the window.
    #[test]
    fn masks_keep_bands() {
        let n = PATCH_SIZE as i64;
        for seed in 0..200 {
            let keep = band_mask(seed);
            let kept = keep.iter().filter(|&&k| k).count();
            assert!((1..=CELLS * 2 / 3).contains(&kept), "seed {seed}: {kept}");
            let joined = (0..CELLS)
                .filter(|&k| keep[k])
                .filter(|&k| {
                    let (x, y) = ((k % PATCH_SIZE) as i64, (k / PATCH_SIZE) as i64);
                    (-1..=1)
                        .flat_map(|dy| (-1..=1).map(move |dx| (dx, dy)))
                        .any(|(dx, dy)| {
                            let (a, b) = (x + dx, y + dy);
                            (dx, dy) != (0, 0)
                                && (0..n).contains(&a)
                                && (0..n).contains(&b)
                                && keep[(b * n + a) as usize]
                        })
                })
                .count();
            assert!(
                joined * 10 >= kept * 7,
                "seed {seed}: {joined} of {kept} joined"
            );
        }
    }
}
