//! Traversability from geometry alone — slope, steps and roughness of the elevation
//! layer against a robot's limits — the LiDAR-geometry family of methods (NAEX's).
//! It is the evaluation's geometric baseline, and the check behind an optional safety
//! veto on the learned layer.
//!
//! Per cell, over the known cells of a square of half-side `radius`: a least-squares
//! plane gives the slope and the roughness (RMS residual); the step is the largest
//! height difference between two 4-neighbouring cells in the square. A cell is
//! traversable (1) when all three are within the limits, not (0) otherwise, unknown
//! (NaN) when its own elevation is unknown or too few cells around it are known.
//! Sums come from summed-area tables and the step from separable running maxima, so
//! the cost per cell does not grow with the radius.

use serde::{Deserialize, Serialize};
use trav_gridmap::{GridMap, GridMapError};
use trav_mapping::elevation::ELEVATION;

/// The robot's geometric limits (defaults: a Clearpath Husky).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeometricLimits {
    /// Half-side of the square each cell's plane is fitted over (m): about half the
    /// robot's width.
    pub radius: f64,
    /// Steepest slope the robot climbs (degrees).
    pub max_slope_deg: f64,
    /// Highest step between two neighbouring cells it drives over (m): the Husky's
    /// ground clearance is 0.13 m.
    pub max_step: f64,
    /// Largest RMS deviation from the fitted plane (m).
    pub max_roughness: f64,
    /// Least share of the square's cells that must be known to judge a cell.
    pub min_known: f64,
}

impl Default for GeometricLimits {
    fn default() -> Self {
        GeometricLimits {
            radius: 0.35,
            max_slope_deg: 20.0,
            max_step: 0.15,
            max_roughness: 0.05,
            min_known: 0.5,
        }
    }
}

impl GeometricLimits {
    pub fn validate(&self, what: &str) -> Result<(), String> {
        let positive = |v: f64| v > 0.0 && v.is_finite();
        if !positive(self.radius)
            || !positive(self.max_slope_deg)
            || !positive(self.max_step)
            || !positive(self.max_roughness)
        {
            return Err(format!(
                "[{what}] radius, max_slope_deg, max_step and max_roughness must be positive"
            ));
        }
        if !(0.0..=1.0).contains(&self.min_known) {
            return Err(format!("[{what}] min_known must be in [0, 1]"));
        }
        Ok(())
    }
}

/// Per-cell geometry and the verdict.
#[derive(Clone, Debug, Default)]
pub struct Geometry {
    pub slope_deg: Vec<f32>,
    pub step: Vec<f32>,
    pub roughness: Vec<f32>,
    /// 1 traversable, 0 not, NaN unknown.
    pub traversable: Vec<f32>,
}

/// Row-major summed-area table with one extra row and column of zeros.
struct Integral {
    nx1: usize,
    sums: Vec<[f64; 10]>,
}

impl Integral {
    fn new(z: &[f32], nx: usize, ny: usize) -> Self {
        let nx1 = nx + 1;
        let mut sums = vec![[0.0; 10]; nx1 * (ny + 1)];
        for iy in 0..ny {
            let mut row = [0.0f64; 10];
            for ix in 0..nx {
                let v = z[iy * nx + ix];
                if !v.is_nan() {
                    let (x, y, v) = (ix as f64, iy as f64, v as f64);
                    let terms = [1.0, x, y, v, x * x, y * y, x * y, x * v, y * v, v * v];
                    for (r, t) in row.iter_mut().zip(terms) {
                        *r += t;
                    }
                }
                let above = sums[iy * nx1 + ix + 1];
                let cell = &mut sums[(iy + 1) * nx1 + ix + 1];
                for k in 0..10 {
                    cell[k] = above[k] + row[k];
                }
            }
        }
        Integral { nx1, sums }
    }

    /// Sums over cells x0..x1, y0..y1 (exclusive ends).
    fn window(&self, x0: usize, x1: usize, y0: usize, y1: usize) -> [f64; 10] {
        let at = |x: usize, y: usize| &self.sums[y * self.nx1 + x];
        let (a, b, c, d) = (at(x1, y1), at(x0, y1), at(x1, y0), at(x0, y0));
        std::array::from_fn(|k| a[k] - b[k] - c[k] + d[k])
    }
}

/// Running maximum over `2r + 1` values along rows (`stride` 1) or columns, NaN
/// ignored.
fn running_max(values: &[f32], nx: usize, ny: usize, r: usize, along_x: bool) -> Vec<f32> {
    let mut out = vec![f32::NAN; values.len()];
    for iy in 0..ny {
        for ix in 0..nx {
            let (c, n) = if along_x { (ix, nx) } else { (iy, ny) };
            let (lo, hi) = (c.saturating_sub(r), (c + r).min(n - 1));
            let mut m = f32::NAN;
            for k in lo..=hi {
                let v = if along_x {
                    values[iy * nx + k]
                } else {
                    values[k * nx + ix]
                };
                m = m.max(v); // f32::max ignores NaN
            }
            out[iy * nx + ix] = m;
        }
    }
    out
}

/// The geometry of an elevation layer (`nx` × `ny`, row-major, NaN unknown) of cell
/// size `resolution`.
pub fn geometric_traversability(
    elevation: &[f32],
    nx: usize,
    ny: usize,
    resolution: f64,
    limits: &GeometricLimits,
) -> Geometry {
    let n = nx * ny;
    assert_eq!(elevation.len(), n, "elevation layer size");
    let r = ((limits.radius / resolution).round() as usize).max(1);
    let full = ((2 * r + 1) * (2 * r + 1)) as f64;
    let min_count = (limits.min_known * full).max(3.0);
    // Largest height jump from each cell to a 4-neighbour: both cells of a step hold
    // it, so the cells blocked by a step lie symmetrically on both sides of it.
    let mut jump = vec![f32::NAN; n];
    for iy in 0..ny {
        for ix in 0..nx {
            let z = elevation[iy * nx + ix];
            let mut m = f32::NAN;
            if ix > 0 {
                m = m.max((elevation[iy * nx + ix - 1] - z).abs());
            }
            if ix + 1 < nx {
                m = m.max((elevation[iy * nx + ix + 1] - z).abs());
            }
            if iy > 0 {
                m = m.max((elevation[(iy - 1) * nx + ix] - z).abs());
            }
            if iy + 1 < ny {
                m = m.max((elevation[(iy + 1) * nx + ix] - z).abs());
            }
            jump[iy * nx + ix] = m;
        }
    }
    let step = running_max(&running_max(&jump, nx, ny, r, true), nx, ny, r, false);
    let integral = Integral::new(elevation, nx, ny);
    let mut out = Geometry {
        slope_deg: vec![f32::NAN; n],
        step,
        roughness: vec![f32::NAN; n],
        traversable: vec![f32::NAN; n],
    };
    let max_slope = limits.max_slope_deg as f32;
    for iy in 0..ny {
        let (y0, y1) = (iy.saturating_sub(r), (iy + r + 1).min(ny));
        for ix in 0..nx {
            let i = iy * nx + ix;
            if elevation[i].is_nan() {
                out.step[i] = f32::NAN;
                continue;
            }
            let (x0, x1) = (ix.saturating_sub(r), (ix + r + 1).min(nx));
            let [c, sx, sy, sz, sxx, syy, sxy, sxz, syz, szz] = integral.window(x0, x1, y0, y1);
            if c < min_count {
                out.step[i] = f32::NAN;
                continue;
            }
            let (mx, my, mz) = (sx / c, sy / c, sz / c);
            let cxx = sxx - sx * mx;
            let cyy = syy - sy * my;
            let cxy = sxy - sx * my;
            let cxz = sxz - sx * mz;
            let cyz = syz - sy * mz;
            let czz = szz - sz * mz;
            let det = cxx * cyy - cxy * cxy;
            if det <= 1e-9 * cxx.max(cyy).max(1.0) {
                out.step[i] = f32::NAN;
                continue;
            }
            // Plane z = mz + b (x − mx) + c (y − my), gradients per cell.
            let b = (cxz * cyy - cyz * cxy) / det;
            let g = (cyz * cxx - cxz * cxy) / det;
            let residual = (czz - b * cxz - g * cyz).max(0.0);
            let slope = ((b * b + g * g).sqrt() / resolution).atan().to_degrees() as f32;
            let roughness = (residual / c).sqrt() as f32;
            out.slope_deg[i] = slope;
            out.roughness[i] = roughness;
            let ok = slope <= max_slope
                && out.step[i] <= limits.max_step as f32
                && roughness <= limits.max_roughness as f32;
            out.traversable[i] = if ok { 1.0 } else { 0.0 };
        }
    }
    out
}

/// The verdict (1 / 0 / NaN) on a grid map's `elevation` layer.
pub fn geometric_verdict(
    map: &GridMap,
    limits: &GeometricLimits,
) -> Result<Vec<f32>, GridMapError> {
    let size = map.size();
    let elevation = map.layer(ELEVATION)?;
    Ok(
        geometric_traversability(elevation.data(), size.nx, size.ny, map.resolution(), limits)
            .traversable,
    )
}

/// The safety veto: cells the geometric `verdict` rejects (0) are set to 0 in `values`;
/// unknown values stay unknown. What `[safety] veto` does to the published layer.
pub fn apply_veto(values: &mut [f32], verdict: &[f32]) {
    for (v, ok) in values.iter_mut().zip(verdict) {
        if *ok == 0.0 && !v.is_nan() {
            *v = 0.0;
        }
    }
}
