//! Windows whose cells changed, but not what the encoder reads of them, keep their
//! latent.
//!
//! Why: the inputs are compared at 1 mm and 1/255 steps, but the int8 engine reads
//! heights in 1 cm steps relative to the window's mean; as the elevation filter
//! converges, a window's cells move by millimetres and its codes often stay the same.
//! On the simulated park recording 22 % of the windows re-encoded had codes equal to
//! their last encoding. Comparing the codes costs two window reads; encoding one costs
//! ten times that.
//!
//! Exactness: a window that has a latent was encoded from the previous update's
//! inputs at its cells, or had codes equal to those (by induction: a window not
//! re-encoded had unchanged inputs). So its codes under the previous snapshot are the
//! codes its latent came from, and equal codes give the same bits
//! ([`trav_encoder::Encoder::input_codes`]).

use rayon::prelude::*;
use trav_encoder::{Encoder, PATCH_LEN};

use crate::patches::InputLayers;

thread_local! {
    static SCRATCH: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
    static PATCHES: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// For each window (map-local min cell, `candidates`), whether `encoder`'s input codes
/// of it in `now` equal those in `before` (the same world cells, at local
/// `(ix + shift.0, iy + shift.1)` there). `false` where either read is refused or the
/// encoder has no codes.
pub fn same_codes(
    encoder: &dyn Encoder,
    now: &InputLayers,
    before: &InputLayers,
    shift: (i64, i64),
    max_unknown: usize,
    candidates: &[(usize, usize)],
) -> Vec<bool> {
    candidates
        .par_iter()
        .map(|&(ix, iy)| {
            let (bx, by) = (ix as i64 + shift.0, iy as i64 + shift.1);
            let (Ok(bx), Ok(by)) = (usize::try_from(bx), usize::try_from(by)) else {
                return false;
            };
            PATCHES.with_borrow_mut(|p| {
                SCRATCH.with_borrow_mut(|codes| {
                    p.resize(2 * PATCH_LEN, 0.0);
                    codes.resize(2 * PATCH_LEN, 0);
                    let (p0, p1) = p.split_at_mut(PATCH_LEN);
                    let (c0, c1) = codes.split_at_mut(PATCH_LEN);
                    now.read(ix, iy, max_unknown, p0)
                        && before.read(bx, by, max_unknown, p1)
                        && encoder.input_codes(p0, c0)
                        && encoder.input_codes(p1, c1)
                        && c0 == c1
                })
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::patches::quantise;
    use trav_encoder::{QuantisedVae, PATCH_CHANNELS, PATCH_SIZE};

    /// `now` is `before` moved by a known shift with one corner raised 5 cm: windows
    /// away from the corner match their cells in `before`, the others do not.
    #[test]
    fn codes_are_compared_at_the_same_world_cells() {
        let encoder = QuantisedVae::default_model().unwrap();
        let (nx, ny, shift) = (40usize, 30usize, (3i64, -2i64));
        let mut seed = 11u64;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 40) as f32 / (1u64 << 24) as f32
        };
        let before: [Vec<f32>; PATCH_CHANNELS] = std::array::from_fn(|c| {
            (0..nx * ny)
                .map(|_| quantise(c, if c < 3 { next() } else { 0.3 * next() }))
                .collect()
        });
        let now: [Vec<f32>; PATCH_CHANNELS] = std::array::from_fn(|c| {
            let mut layer = vec![f32::NAN; nx * ny];
            for iy in 0..ny {
                for ix in 0..nx {
                    let (bx, by) = (ix as i64 + shift.0, iy as i64 + shift.1);
                    if (0..nx as i64).contains(&bx) && (0..ny as i64).contains(&by) {
                        let v = before[c][by as usize * nx + bx as usize];
                        let raised = c == 3 && ix < 12 && iy > 20;
                        layer[iy * nx + ix] = if raised { quantise(c, v + 0.05) } else { v };
                    }
                }
            }
            layer
        });
        let (now, before) = (InputLayers::view(&now, nx), InputLayers::view(&before, nx));
        // Windows whose cells, and their cells in `before`, are all inside the maps.
        let windows: Vec<(usize, usize)> = (2..ny - PATCH_SIZE - 2)
            .flat_map(|iy| (0..nx - PATCH_SIZE - 3).map(move |ix| (ix, iy)))
            .collect();
        let same = same_codes(&encoder, &now, &before, shift, 0, &windows);
        for (&(ix, iy), &same) in windows.iter().zip(&same) {
            let touches_raised = ix < 12 && iy + PATCH_SIZE > 21;
            assert_eq!(same, !touches_raised, "window at ({ix}, {iy})");
        }
    }
}
