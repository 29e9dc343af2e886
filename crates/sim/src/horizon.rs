//! Bounds on where the ground can be, so that rays which cannot meet it skip the
//! march.
//!
//! A rising ray marches until it climbs above the highest ground of the whole world or
//! leaves it: in a valley (`hill`) that is the sky's pixels, the LiDAR's upper beams
//! and every shadow ray — measured there, ≈ 40 % of a camera frame and 30 % of a
//! LiDAR scan. Both bounds here are rigorous (a ray they clear has every point above
//! the sampled ground), so skipping its march changes no result: the march would have
//! found nothing.

use crate::obstacles::Ray;
use crate::raycast::{Squares, SurfaceRaster, LEVEL_CELLS};

/// Added to every ground height bound, far above the rounding of the march's own
/// arithmetic (≈ 1e-12 m), so a ray the bound clears is clear in the march's terms too.
const MARGIN: f64 = 1e-4;

/// Sectors of azimuth in a [`Horizon`].
const SECTORS: usize = 2048;

/// How steeply the ground rises around one viewpoint, per sector of azimuth: the
/// largest (ground − viewpoint height) / horizontal distance of any ground in the
/// sector (−∞ where all of it lies below the viewpoint). A ray from the viewpoint
/// climbing more steeply meets no ground.
pub struct Horizon {
    at: [f64; 3],
    slope: Vec<f64>,
}

impl Horizon {
    /// The horizon around `at`, from the surface's max-height squares: coarse ones far
    /// away, finer ones near the viewpoint, where a coarse square's bound (its top
    /// over its nearest distance) would say little.
    pub fn around(surface: &SurfaceRaster, at: [f64; 3]) -> Self {
        let mut horizon = Horizon {
            at,
            slope: vec![f64::NEG_INFINITY; SECTORS],
        };
        let coarse = surface.squares(LEVEL_CELLS[0]);
        for j in 0..coarse.ny {
            for i in 0..coarse.nx {
                horizon.visit(surface, 0, i, j);
            }
        }
        horizon
    }

    /// Bounds the ground of square (i, j) of level `level`, refining near the viewpoint.
    fn visit(&mut self, surface: &SurfaceRaster, level: usize, i: usize, j: usize) {
        let squares = surface.squares(LEVEL_CELLS[level]);
        let rise = squares.top(i, j) + MARGIN - self.at[2];
        if rise < 0.0 {
            return; // all below the viewpoint: no rising ray meets it
        }
        let (lo, hi) = squares.rect(i, j);
        let near = rect_distance(lo, hi, [self.at[0], self.at[1]]);
        // Refine squares within two sides of the viewpoint: their bound shrinks most.
        if level + 1 < LEVEL_CELLS.len() && near < 2.0 * squares.side {
            let finer = surface.squares(LEVEL_CELLS[level + 1]);
            let k = LEVEL_CELLS[level] / LEVEL_CELLS[level + 1];
            for cj in j * k..((j + 1) * k).min(finer.ny) {
                for ci in i * k..((i + 1) * k).min(finer.nx) {
                    self.visit(surface, level + 1, ci, cj);
                }
            }
            return;
        }
        let bound = if near > 0.0 {
            rise / near
        } else {
            f64::INFINITY
        };
        self.raise(lo, hi, near, bound);
    }

    /// Raises every sector the rectangle lo–hi spans to at least `bound`.
    fn raise(&mut self, lo: [f64; 2], hi: [f64; 2], near: f64, bound: f64) {
        let (x, y) = (self.at[0], self.at[1]);
        if near == 0.0 {
            for s in &mut self.slope {
                *s = s.max(bound);
            }
            return;
        }
        // Seen from outside, a rectangle spans less than half a turn, between two of
        // its corners; pseudo-angles keep that order and that half-turn symmetry.
        let corners = [
            [lo[0], lo[1]],
            [hi[0], lo[1]],
            [lo[0], hi[1]],
            [hi[0], hi[1]],
        ]
        .map(|c| pseudo_angle(c[0] - x, c[1] - y));
        let (mut from, mut to) = (0.0f64, 0.0f64);
        for a in &corners[1..] {
            let mut d = a - corners[0];
            if d > 2.0 {
                d -= 4.0;
            } else if d <= -2.0 {
                d += 4.0;
            }
            from = from.min(d);
            to = to.max(d);
        }
        let first = sector_of(corners[0] + from);
        let last = sector_of(corners[0] + to);
        let mut s = first;
        loop {
            self.slope[s] = self.slope[s].max(bound);
            if s == last {
                break;
            }
            s = (s + 1) % SECTORS;
        }
    }

    /// Whether a ray from the viewpoint along `dir` surely meets no ground: it rises
    /// more steeply than the ground anywhere in its sector.
    pub fn clears(&self, dir: &[f64; 3]) -> bool {
        let horizontal = (dir[0] * dir[0] + dir[1] * dir[1]).sqrt();
        if dir[2] < 0.0 || horizontal < 1e-9 {
            return false;
        }
        dir[2] / horizontal > self.slope[sector_of(pseudo_angle(dir[0], dir[1]))]
    }

    /// The viewpoint the horizon was made for.
    pub fn viewpoint(&self) -> [f64; 3] {
        self.at
    }
}

/// A monotone stand-in for the angle of (dx, dy) in [0, 4) ("diamond angle"), one
/// division instead of `atan2`; opposite directions lie 2 apart.
fn pseudo_angle(dx: f64, dy: f64) -> f64 {
    let l1 = dx.abs() + dy.abs();
    if l1 == 0.0 {
        return 0.0;
    }
    match (dx >= 0.0, dy >= 0.0) {
        (true, true) => dy / l1,
        (false, true) => 1.0 - dx / l1,
        (false, false) => 2.0 - dy / l1,
        (true, false) => 3.0 + dx / l1,
    }
}

/// The sector of a pseudo-angle (any real: wrapped into [0, 4)).
fn sector_of(angle: f64) -> usize {
    let a = angle.rem_euclid(4.0);
    ((a * (SECTORS as f64 / 4.0)) as usize).min(SECTORS - 1)
}

/// Horizontal distance from `p` to the rectangle lo–hi (0 inside).
fn rect_distance(lo: [f64; 2], hi: [f64; 2], p: [f64; 2]) -> f64 {
    let dx = (lo[0] - p[0]).max(p[0] - hi[0]).max(0.0);
    let dy = (lo[1] - p[1]).max(p[1] - hi[1]).max(0.0);
    (dx * dx + dy * dy).sqrt()
}

/// Horizontal distance beyond which a shadow ray's ground test is answered by a
/// [`SunClearance`] bound; the ground nearer than that is bounded by its slope, or
/// marched.
pub const SUN_NEAR: f64 = 0.5;

/// For sun rays (all parallel), per fine max-height square: the height above which a
/// sun ray starting in the square passes over all ground farther than [`SUN_NEAR`]
/// (horizontally), and how steeply the ground nearer than that can rise. A shadow ray
/// that starts higher and climbs faster meets no ground; one that only starts higher
/// need only be marched [`SUN_NEAR`] far. (A march step costs ≈ 50 ns; on `park` a
/// shadow ray took 2.8 steps, 0.5 with these bounds.)
pub struct SunClearance {
    fine: usize,
    /// The sun ray's rise per horizontal metre, and its horizontal share per unit of
    /// ray length.
    rise: f64,
    horizontal: f64,
    /// Per fine square (row-major): the start height needed (+∞ where no bound holds),
    /// and the near ground's slope bound.
    above: Vec<f64>,
    near_slope: Vec<f64>,
    /// The shadow ray length the bounds were made for.
    t_max: f64,
}

impl SunClearance {
    /// The bounds for sun direction `sun` (unit vector), shadow rays of length `t_max`.
    pub fn new(surface: &SurfaceRaster, sun: [f64; 3], t_max: f64) -> Self {
        use rayon::prelude::*;
        let fine_cells = LEVEL_CELLS[LEVEL_CELLS.len() - 1];
        let fine = surface.squares(fine_cells);
        let mid = surface.squares(LEVEL_CELLS[1]);
        let horizontal = (sun[0] * sun[0] + sun[1] * sun[1]).sqrt();
        let n = fine.nx * fine.ny;
        if sun[2] <= 0.0 || horizontal < 1e-9 {
            // The sun at or below the horizon, or overhead: no bound is worth it.
            return SunClearance {
                fine: fine_cells,
                rise: 0.0,
                horizontal,
                above: vec![f64::INFINITY; n],
                near_slope: vec![f64::INFINITY; n],
                t_max,
            };
        }
        let toward = [sun[0] / horizontal, sun[1] / horizontal];
        let rise = sun[2] / horizontal;
        let sweep = Sweep {
            fine,
            mid,
            toward,
            rise,
            reach: t_max * horizontal,
            global: surface.global_max() + MARGIN,
        };
        let (above, near_slope): (Vec<f64>, Vec<f64>) = (0..fine.ny)
            .into_par_iter()
            .flat_map_iter(|j| {
                let sweep = &sweep;
                (0..fine.nx).map(move |i| {
                    let (lo, hi) = fine.rect(i, j);
                    let (x, y) = swept(lo, hi, toward, 0.0, SUN_NEAR);
                    (
                        sweep.start_height(lo, hi),
                        surface.slope_bound_over([x[0], y[0]], [x[1], y[1]]),
                    )
                })
            })
            .unzip();
        SunClearance {
            fine: fine_cells,
            rise,
            horizontal,
            above,
            near_slope,
            t_max,
        }
    }

    /// How much of a shadow ray from `origin` must be marched.
    pub fn march_needed(&self, surface: &SurfaceRaster, origin: [f64; 3]) -> ShadowMarch {
        let fine = surface.squares(self.fine);
        let Some((i, j)) = fine.index(origin[0], origin[1]) else {
            return ShadowMarch::Full;
        };
        let k = j * fine.nx + i;
        if origin[2] <= self.above[k] {
            return ShadowMarch::Full;
        }
        // Clear beyond SUN_NEAR. Nearer, the ground rises at most `near_slope` per
        // metre from under the origin, so a ray starting above it and climbing faster
        // stays clear.
        if self.rise > self.near_slope[k] {
            if let Some(ground) = surface.height_at(origin[0], origin[1]) {
                if origin[2] - ground > MARGIN {
                    return ShadowMarch::None;
                }
            }
        }
        ShadowMarch::Near(SUN_NEAR / self.horizontal)
    }

    /// Whether the ground hides the sun from `ray`'s origin (`ray` points at the sun):
    /// exactly what [`SurfaceRaster::cast`] within `t_max` says, with less marching
    /// (none saved for rays longer than the bounds were made for).
    pub fn ground_hides(&self, surface: &SurfaceRaster, ray: &Ray, t_max: f64) -> bool {
        if t_max > self.t_max {
            return surface.cast(ray, t_max).is_some();
        }
        match self.march_needed(surface, ray.origin) {
            ShadowMarch::None => false,
            ShadowMarch::Near(t_clear) => surface.hits_before(ray, t_max, t_clear),
            ShadowMarch::Full => surface.cast(ray, t_max).is_some(),
        }
    }
}

/// How much of a shadow ray [`SunClearance`] leaves to march.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ShadowMarch {
    /// Nothing: no ground can hide the sun.
    None,
    /// Up to this ray length; past it the ray is clear.
    Near(f64),
    /// All of it: no bound holds.
    Full,
}

/// The square lo–hi swept from `d` to `e` metres along the unit horizontal direction
/// `toward`, as a box (x range, y range).
fn swept(lo: [f64; 2], hi: [f64; 2], toward: [f64; 2], d: f64, e: f64) -> ([f64; 2], [f64; 2]) {
    let span = |k: usize| {
        let (a, b) = (toward[k] * d, toward[k] * e);
        [lo[k] + a.min(b), hi[k] + a.max(b)]
    };
    (span(0), span(1))
}

/// The sun and the ground, for sweeping fine squares along the sun's track.
struct Sweep<'a> {
    fine: Squares<'a>,
    mid: Squares<'a>,
    /// Unit horizontal direction towards the sun; the sun ray's rise per metre.
    toward: [f64; 2],
    rise: f64,
    /// Horizontal reach of a shadow ray.
    reach: f64,
    /// The highest ground anywhere (+ margin).
    global: f64,
}

impl Sweep<'_> {
    /// The lowest start height from which a sun ray leaving anywhere in the square
    /// lo–hi clears all ground between [`SUN_NEAR`] (a little less, for rounding) and
    /// the reach, horizontally: the maximum over stretches of the sweep of (highest
    /// ground the swept square meets − the ray's rise at the stretch's start).
    fn start_height(&self, lo: [f64; 2], hi: [f64; 2]) -> f64 {
        let mut need = f64::NEG_INFINITY;
        let mut d = 0.9 * SUN_NEAR;
        while d < self.reach {
            if self.global - d * self.rise <= need {
                break; // nothing farther can be higher than what is needed already
            }
            // Beyond a few metres the coarser squares bound the ground well enough.
            let level = if d < 4.0 { &self.fine } else { &self.mid };
            let e = (d + level.side).min(self.reach);
            let (x, y) = swept(lo, hi, self.toward, d, e);
            match level.max_over([x[0], y[0]], [x[1], y[1]]) {
                Some(top) => need = need.max(top + MARGIN - d * self.rise),
                // Outside the raster: is the sweep leaving it for good?
                None if outside_for_good(level, x, y, self.toward) => break,
                None => {}
            }
            d = e;
        }
        need
    }
}

/// Whether a box outside the level, moving along `toward`, never comes back to it.
fn outside_for_good(level: &Squares, x: [f64; 2], y: [f64; 2], toward: [f64; 2]) -> bool {
    let lo = level.origin;
    let hi = [
        lo[0] + level.nx as f64 * level.side,
        lo[1] + level.ny as f64 * level.side,
    ];
    (x[0] > hi[0] && toward[0] >= 0.0)
        || (x[1] < lo[0] && toward[0] <= 0.0)
        || (y[0] > hi[1] && toward[1] >= 0.0)
        || (y[1] < lo[1] && toward[1] <= 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pseudo_angle_is_monotone_in_the_angle() {
        let mut last = -1.0;
        for k in 0..10_000 {
            let a = std::f64::consts::TAU * k as f64 / 10_000.0;
            let p = pseudo_angle(a.cos(), a.sin());
            assert!(p >= last, "{a}: {p} < {last}");
            assert!((0.0..4.0).contains(&p));
            let opposite = pseudo_angle(-a.cos(), -a.sin());
            assert!(((opposite - p).rem_euclid(4.0) - 2.0).abs() < 1e-9);
            last = p;
        }
    }

    #[test]
    fn rectangle_distance() {
        let (lo, hi) = ([0.0, 0.0], [2.0, 1.0]);
        assert_eq!(rect_distance(lo, hi, [1.0, 0.5]), 0.0);
        assert_eq!(rect_distance(lo, hi, [5.0, 0.5]), 3.0);
        assert_eq!(rect_distance(lo, hi, [5.0, 5.0]), 5.0);
    }
}
