//! Reading a window of the fused map as an encoder patch, filling a few unknown cells.
//!
//! Inputs are quantised on the way in — colour to the camera's own 1/255 steps,
//! elevation to 1 mm — so that the sub-millimetre drift of a converged Kalman cell
//! does not make a window "changed": incremental updates re-encode only windows whose
//! quantised inputs changed, and a full recompute sees the very same inputs.

use std::borrow::Cow;

use trav_encoder::{PATCH_CHANNELS, PATCH_LEN, PATCH_SIZE};
use trav_gridmap::{GridMap, GridMapError};
use trav_mapping::elevation::{BLUE, ELEVATION, GREEN, RED};

/// The layers the encoders read, in their channel order.
pub const INPUTS: [&str; PATCH_CHANNELS] = [RED, GREEN, BLUE, ELEVATION];

/// The map's input layers, in the encoders' channel order (r, g, b, elevation):
/// borrowed and quantised cell by cell as windows are read (a few windows), or
/// quantised whole once (every window of the map, [`crate::changes`]).
pub struct InputLayers<'a> {
    layers: [Cow<'a, [f32]>; PATCH_CHANNELS],
    nx: usize,
    quantised: bool,
}

impl<'a> InputLayers<'a> {
    /// The map's layers as they are; [`read`](Self::read) quantises what it copies.
    pub fn of(map: &'a GridMap) -> Result<Self, GridMapError> {
        let l = map.layers_data(&INPUTS)?;
        Ok(InputLayers {
            layers: [l[0], l[1], l[2], l[3]].map(Cow::Borrowed),
            nx: map.size().nx,
            quantised: false,
        })
    }

    /// Layers already quantised (by [`crate::changes::read_changes`]), `nx` cells a
    /// row.
    pub fn from_quantised(layers: [Vec<f32>; PATCH_CHANNELS], nx: usize) -> InputLayers<'static> {
        InputLayers {
            layers: layers.map(Cow::Owned),
            nx,
            quantised: true,
        }
    }

    /// Already quantised layers, borrowed (a previous update's snapshot).
    pub fn view(layers: &'a [Vec<f32>; PATCH_CHANNELS], nx: usize) -> InputLayers<'a> {
        InputLayers {
            layers: [&layers[0], &layers[1], &layers[2], &layers[3]].map(|l| Cow::Borrowed(&l[..])),
            nx,
            quantised: true,
        }
    }

    /// Channel `c`'s values (quantised if built by [`quantised`](Self::quantised)).
    pub fn layer(&self, c: usize) -> &[f32] {
        &self.layers[c]
    }

    /// The quantised buffers, to keep as the next update's reference.
    pub fn into_buffers(self) -> [Vec<f32>; PATCH_CHANNELS] {
        self.layers.map(Cow::into_owned)
    }

    /// Copies the window whose min cell is (ix, iy) into `out` (channel-major) and
    /// fills its unknown cells with the mean of its known ones, channel by channel. A
    /// cell is unknown when any channel is NaN (no colour yet, or no elevation).
    /// Returns false, leaving `out` unspecified, when more than `max_unknown` cells
    /// are unknown.
    pub fn read(&self, ix: usize, iy: usize, max_unknown: usize, out: &mut [f32]) -> bool {
        debug_assert_eq!(out.len(), PATCH_LEN);
        let n = PATCH_SIZE;
        for (c, layer) in self.layers.iter().enumerate() {
            for row in 0..n {
                let src = (iy + row) * self.nx + ix;
                let dst = &mut out[c * n * n + row * n..c * n * n + (row + 1) * n];
                if self.quantised {
                    dst.copy_from_slice(&layer[src..src + n]);
                } else {
                    for (d, v) in dst.iter_mut().zip(&layer[src..src + n]) {
                        *d = quantise(c, *v);
                    }
                }
            }
        }
        // Which cells are unknown, channel planes OR-ed together, and how many: plain
        // loops over whole planes, which vectorise (this runs for every window read,
        // and windows near the edge of what the sensors saw have a few unknown cells).
        const CELLS: usize = PATCH_SIZE * PATCH_SIZE;
        let mut unknown = [0u8; CELLS];
        for plane in out.chunks_exact(CELLS) {
            for (u, v) in unknown.iter_mut().zip(plane) {
                *u |= v.is_nan() as u8;
            }
        }
        let missing: usize = unknown.iter().map(|&u| u as usize).sum();
        if missing == 0 {
            return true;
        }
        if missing > max_unknown {
            return false;
        }
        // Each channel's mean over the known cells: an f64 sum in cell order (adding
        // 0 for an unknown cell leaves it as skipping it would: the sum starts at +0
        // and so is never −0), the four channels' sums side by side so that their
        // additions overlap.
        let (mut sums, known) = ([0.0f64; PATCH_CHANNELS], (CELLS - missing).max(1) as f64);
        for (k, &u) in unknown.iter().enumerate() {
            for (c, sum) in sums.iter_mut().enumerate() {
                *sum += if u == 0 {
                    out[c * CELLS + k] as f64
                } else {
                    0.0
                };
            }
        }
        for (plane, sum) in out.chunks_exact_mut(CELLS).zip(sums) {
            let mean = (sum / known) as f32;
            for (v, &u) in plane.iter_mut().zip(&unknown) {
                *v = if u == 0 { *v } else { mean };
            }
        }
        true
    }
}

/// The value the encoders see for channel `c` (0–2 colour, 3 elevation): rounded to
/// the nearest 1/255 or 1 mm (ties to even, by the 1.5 · 2⁵² trick: libm's `round`
/// is a function call, this is two additions; exact for |v| < 2⁵¹ steps; NaN stays
/// NaN).
#[inline]
pub fn quantise(c: usize, v: f32) -> f32 {
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let (scale, step) = if c < 3 {
        (255.0, 1.0 / 255.0)
    } else {
        (1000.0, 1.0 / 1000.0)
    };
    (((v as f64 * scale + MAGIC) - MAGIC) * step) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A window with a few unknown cells (one unknown in a single channel only) reads
    /// with those cells filled, in every channel, by the mean of that channel's cells
    /// known in all channels; one unknown cell more than allowed and it is refused.
    #[test]
    fn unknown_cells_are_filled_with_the_known_cells_mean_or_the_window_refused() {
        let (nx, ny) = (20usize, 18usize);
        let mut layers: [Vec<f32>; PATCH_CHANNELS] = std::array::from_fn(|c| {
            (0..nx * ny)
                .map(|i| {
                    quantise(
                        c,
                        if c < 3 {
                            (i % 97) as f32 / 97.0
                        } else {
                            3.0 + 0.01 * i as f32
                        },
                    )
                })
                .collect()
        });
        let (ix, iy) = (3usize, 1usize);
        let cell = |x: usize, y: usize| (iy + y) * nx + ix + x;
        // Unknown: two cells in every channel, one in the elevation only.
        let holes = [cell(0, 0), cell(7, 9), cell(15, 15)];
        for &h in &holes[..2] {
            for layer in &mut layers {
                layer[h] = f32::NAN;
            }
        }
        layers[3][holes[2]] = f32::NAN;
        let inputs = InputLayers::view(&layers, nx);
        let mut out = vec![0.0; PATCH_LEN];
        assert!(
            !inputs.read(ix, iy, 2, &mut out),
            "three unknown cells, two allowed"
        );
        assert!(inputs.read(ix, iy, 3, &mut out));
        let n = PATCH_SIZE;
        for (c, layer) in layers.iter().enumerate() {
            let known: Vec<f64> = (0..n * n)
                .map(|k| cell(k % n, k / n))
                .filter(|i| !holes.contains(i))
                .map(|i| layer[i] as f64)
                .collect();
            let mean = (known.iter().sum::<f64>() / known.len() as f64) as f32;
            for k in 0..n * n {
                let i = cell(k % n, k / n);
                let expected = if holes.contains(&i) { mean } else { layer[i] };
                assert_eq!(
                    out[c * n * n + k].to_bits(),
                    expected.to_bits(),
                    "channel {c}, cell {k}"
                );
            }
        }
        // No unknown cell: the window as it is.
        for &h in &holes {
            for (c, layer) in layers.iter_mut().enumerate() {
                layer[h] = quantise(c, 0.5);
            }
        }
        let inputs = InputLayers::view(&layers, nx);
        assert!(inputs.read(ix, iy, 0, &mut out));
        for (c, layer) in layers.iter().enumerate() {
            for k in 0..n * n {
                assert_eq!(out[c * n * n + k], layer[cell(k % n, k / n)]);
            }
        }
    }
}
