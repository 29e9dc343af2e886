//! The fused map's layers and the per-cell update rules.
//!
//! Layers (all `f32`, NaN = never observed):
//!
//! | layer | meaning |
//! |---|---|
//! | `elevation` | height of the ground surface in the map frame (m) |
//! | `variance` | variance of `elevation` (m²) |
//! | `r`, `g`, `b` | mean colour in [0, 1]: the plain average of the 8-bit sRGB values of the pixels the cell's points landed on (gamma-encoded, as cameras deliver them and as the encoder was trained) |
//! | `observations` | points that updated `elevation` |
//! | `colour_observations` | points that brought a colour |
//! | `last_update` | seconds since the map's first cloud when `elevation` last changed |
//! | `traversed` | 1 where the robot's footprint has been, NaN elsewhere |

use trav_gridmap::{GridGeometry, GridMap, GridMapError};

use crate::config::{Estimator, FusionConfig};

pub const ELEVATION: &str = "elevation";
pub const VARIANCE: &str = "variance";
pub const RED: &str = "r";
pub const GREEN: &str = "g";
pub const BLUE: &str = "b";
pub const OBSERVATIONS: &str = "observations";
pub const COLOUR_OBSERVATIONS: &str = "colour_observations";
pub const LAST_UPDATE: &str = "last_update";
pub const TRAVERSED: &str = "traversed";

/// The layers the fusion writes per point, in [`Layers`]' order.
pub const FUSED: [&str; 8] = [
    ELEVATION,
    VARIANCE,
    RED,
    GREEN,
    BLUE,
    OBSERVATIONS,
    COLOUR_OBSERVATIONS,
    LAST_UPDATE,
];

/// Every layer of the fused map, in the order they are added: [`FUSED`], then
/// `traversed`.
pub const LAYERS: [&str; 9] = {
    let mut all = [TRAVERSED; 9];
    let mut i = 0;
    while i < FUSED.len() {
        all[i] = FUSED[i];
        i += 1;
    }
    all
};

/// A new map with every layer unknown.
pub fn new_map(geometry: GridGeometry, frame: &str) -> GridMap {
    let mut map = GridMap::new(geometry, frame);
    for l in LAYERS {
        map.add_layer(l, f32::NAN);
    }
    // grid_map's "basic layers": a cell is valid where these are.
    let _ = map.set_basic_layers(&[ELEVATION]);
    map
}

/// The parameters of [`update_elevation`], taken from the configuration once.
#[derive(Clone, Copy, Debug)]
pub struct CellRule {
    pub estimator: Estimator,
    pub threshold: f32,
    pub multi_height_noise: f32,
    pub min_variance: f32,
}

impl CellRule {
    pub fn from_config(c: &FusionConfig) -> Self {
        CellRule {
            estimator: c.estimator,
            threshold: c.mahalanobis_threshold as f32,
            multi_height_noise: c.multi_height_noise as f32,
            min_variance: c.min_variance as f32,
        }
    }
}

/// One cell's state, as mutable references into the layers.
pub struct Cell<'a> {
    pub elevation: &'a mut f32,
    pub variance: &'a mut f32,
    pub observations: &'a mut f32,
    pub last_update: &'a mut f32,
}

/// Folds a height measurement `z` with variance `var` into a cell at time `now`
/// (seconds since the map's first cloud; equal to the cell's `last_update` when the
/// cell was already updated by this cloud). Returns whether the estimate changed.
#[inline]
pub fn update_elevation(rule: &CellRule, cell: Cell<'_>, z: f32, var: f32, now: f32) -> bool {
    let Cell {
        elevation: h,
        variance: v,
        observations: n,
        last_update: t,
    } = cell;
    let count = if n.is_nan() { 0.0 } else { *n };
    if h.is_nan() || v.is_nan() {
        *h = z;
        *v = var.max(rule.min_variance);
        *n = 1.0;
        *t = now;
        return true;
    }
    match rule.estimator {
        Estimator::Kalman => {
            let d = (z - *h).abs() / v.sqrt();
            if d > rule.threshold {
                if *t == now {
                    // Within one cloud the highest return is the surface (a lower one
                    // passed under an edge or came off a reflection).
                    if z > *h {
                        *h = z;
                        *v = var.max(rule.min_variance);
                        *n = count + 1.0;
                        return true;
                    }
                    return false;
                }
                // Disagreeing with the past: grow the doubt so that a lasting change
                // is accepted after a few clouds, while a lone outlier is not.
                *v += rule.multi_height_noise;
                return false;
            }
            let sum = *v + var;
            *h = (*v * z + var * *h) / sum;
            *v = (*v * var / sum).max(rule.min_variance);
        }
        Estimator::Mean => {
            let k = count + 1.0;
            let delta = z - *h;
            *h += delta / k;
            // Welford: the variance layer holds the running population variance.
            let m2 = *v * count + delta * (z - *h);
            *v = (m2 / k).max(rule.min_variance);
        }
        Estimator::Max => {
            if z <= *h {
                *n = count + 1.0;
                return false;
            }
            *h = z;
            *v = var.max(rule.min_variance);
        }
    }
    *n = count + 1.0;
    *t = now;
    true
}

/// Adds an 8-bit colour to a cell's running mean.
#[inline]
pub fn update_colour(rgb: [&mut f32; 3], count: &mut f32, colour: [u8; 3]) {
    let k = if count.is_nan() { 0.0 } else { *count } + 1.0;
    for (c, &v) in rgb.into_iter().zip(&colour) {
        let x = v as f32 / 255.0;
        *c = if c.is_nan() { x } else { *c + (x - *c) / k };
    }
    *count = k;
}

/// Mutable slices of every layer at once (the fusion's fast path).
pub struct Layers<'a> {
    pub elevation: &'a mut [f32],
    pub variance: &'a mut [f32],
    pub r: &'a mut [f32],
    pub g: &'a mut [f32],
    pub b: &'a mut [f32],
    pub observations: &'a mut [f32],
    pub colour_observations: &'a mut [f32],
    pub last_update: &'a mut [f32],
}

impl<'a> Layers<'a> {
    pub fn of(map: &'a mut GridMap) -> Result<Self, GridMapError> {
        let mut it = map.layers_data_mut(&FUSED)?.into_iter();
        let mut next = || it.next().unwrap_or_default();
        Ok(Layers {
            elevation: next(),
            variance: next(),
            r: next(),
            g: next(),
            b: next(),
            observations: next(),
            colour_observations: next(),
            last_update: next(),
        })
    }
}
