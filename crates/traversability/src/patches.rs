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
        let unknown = |k: usize| (0..PATCH_CHANNELS).any(|c| out[c * n * n + k].is_nan());
        // Fast path: no unknown cell (a check on the bits that vectorises; a sum in
        // order would wait on 1 024 dependent additions).
        if trav_encoder::patch_is_finite(out) {
            return true;
        }
        let missing = (0..n * n).filter(|&k| unknown(k)).count();
        if missing > max_unknown {
            return false;
        }
        if missing > 0 {
            let mask: Vec<bool> = (0..n * n).map(unknown).collect();
            for c in 0..PATCH_CHANNELS {
                let plane = &mut out[c * n * n..(c + 1) * n * n];
                let (sum, count) = plane
                    .iter()
                    .zip(&mask)
                    .filter(|(_, &m)| !m)
                    .fold((0.0f64, 0usize), |(s, k), (v, _)| (s + *v as f64, k + 1));
                let mean = (sum / count.max(1) as f64) as f32;
                for (v, &m) in plane.iter_mut().zip(&mask) {
                    if m {
                        *v = mean;
                    }
                }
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
