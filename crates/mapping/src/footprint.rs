//! The robot's footprint swept along its poses into the `traversed` layer, and the
//! sub-map windows under the robot that the learner takes every so many metres.

use serde::{Deserialize, Serialize};
use trav_gridmap::iter::{polygon_area, PolygonIter};
use trav_gridmap::{GridMap, Region};

use crate::elevation::TRAVERSED;
use crate::transform::Isometry;

/// The footprint and how the learner samples it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FootprintConfig {
    /// Polygon in `base_link` (x forward, y left), metres, in order around it.
    pub polygon: Vec<[f64; 2]>,
    /// Distance driven between two takes of the windows under the robot (m).
    pub every: f64,
    /// Spacing of window centres over the footprint (m); the centre window is always
    /// taken, and the others inside the polygon. Why several: one window per take sees
    /// one cut of the ground's appearance, and windows elsewhere fall on other cuts.
    /// The default 0.3 (nine windows under a Husky, against one at 0.8) was chosen on
    /// the held-out worlds of `data/worlds/tuning/` (`scripts/tune.sh`, mean f0.5 over
    /// every observed cell of their six checkpoints): invariant VAE 0.858 → 0.884, VAE
    /// 0.836 → 0.839, hand-crafted 0.907 → 0.904.
    pub window_spacing: f64,
}

impl Default for FootprintConfig {
    /// A Clearpath Husky: 0.99 × 0.67 m.
    fn default() -> Self {
        FootprintConfig {
            polygon: vec![
                [0.495, 0.335],
                [-0.495, 0.335],
                [-0.495, -0.335],
                [0.495, -0.335],
            ],
            every: 0.2,
            window_spacing: 0.3,
        }
    }
}

impl FootprintConfig {
    pub fn validate(&self) -> Result<(), String> {
        if self.polygon.len() < 3 || !self.polygon.iter().flatten().all(|v| v.is_finite()) {
            return Err("[footprint] the polygon needs at least three finite corners".into());
        }
        if let Some((i, j)) = crossing_edges(&self.polygon) {
            return Err(format!(
                "[footprint] the polygon crosses itself (edges {i} and {j}): give its corners in order around it"
            ));
        }
        if polygon_area(&self.polygon).abs() < 1e-4 {
            return Err("[footprint] the polygon encloses no area".into());
        }
        if !(self.every > 0.0 && self.every.is_finite()) {
            return Err("[footprint] `every` must be a positive distance".into());
        }
        if self.window_spacing.is_nan() || self.window_spacing <= 0.0 {
            return Err("[footprint] window_spacing must be positive".into());
        }
        Ok(())
    }
}

/// Two edges of the closed polygon that are not neighbours and cross or touch: a
/// bow-tie footprint would sweep cells the robot never covers.
fn crossing_edges(p: &[[f64; 2]]) -> Option<(usize, usize)> {
    let n = p.len();
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let meet = |a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]| {
        let (d1, d2) = (cross(c, d, a), cross(c, d, b));
        let (d3, d4) = (cross(a, b, c), cross(a, b, d));
        if d1 == 0.0 && d2 == 0.0 {
            // On one line: they meet where their extents overlap.
            let overlap =
                |k: usize| a[k].min(b[k]) <= c[k].max(d[k]) && c[k].min(d[k]) <= a[k].max(b[k]);
            return overlap(0) && overlap(1);
        }
        d1 * d2 <= 0.0 && d3 * d4 <= 0.0
    };
    for i in 0..n {
        for j in i + 2..n {
            if i == 0 && j == n - 1 {
                continue; // neighbours through the closing edge
            }
            if meet(p[i], p[(i + 1) % n], p[j], p[(j + 1) % n]) {
                return Some((i, j));
            }
        }
    }
    None
}

/// Follows the robot's poses.
#[derive(Clone, Debug)]
pub struct FootprintTracker {
    config: FootprintConfig,
    window_cells: usize,
    last: Option<(f64, f64, f64)>,
    since_take: f64,
}

fn planar(pose: &Isometry) -> (f64, f64, f64) {
    let m = pose.matrix();
    (
        pose.translation[0],
        pose.translation[1],
        m[1][0].atan2(m[0][0]),
    )
}

impl FootprintTracker {
    /// `window_cells`: side of a learner window in cells (the encoder's patch, the
    /// traversability layer's window: one value for all three).
    pub fn new(config: FootprintConfig, window_cells: usize) -> Result<Self, String> {
        config.validate()?;
        if window_cells == 0 || window_cells > 1024 {
            return Err(format!(
                "[footprint] windows of 1–1024 cells, not {window_cells}"
            ));
        }
        Ok(FootprintTracker {
            config,
            window_cells,
            last: None,
            since_take: 0.0,
        })
    }

    pub fn config(&self) -> &FootprintConfig {
        &self.config
    }

    fn corners(&self, (x, y, yaw): (f64, f64, f64)) -> Vec<[f64; 2]> {
        let (s, c) = yaw.sin_cos();
        self.config
            .polygon
            .iter()
            .map(|p| [x + c * p[0] - s * p[1], y + s * p[0] + c * p[1]])
            .collect()
    }

    /// The robot is at `base_to_map` (its planar part is used): marks the footprint
    /// in `traversed` along the way from the previous pose (in steps of at most half a
    /// cell, so a fast robot leaves no gaps) and returns the learner's windows when
    /// `every` metres have been driven since the last take (the first pose takes at
    /// once). Windows reaching outside the map are left out.
    pub fn update(&mut self, map: &mut GridMap, base_to_map: &Isometry) -> Vec<Region> {
        let now = planar(base_to_map);
        if !(now.0.is_finite() && now.1.is_finite() && now.2.is_finite()) {
            return Vec::new();
        }
        let step = map.resolution() / 2.0;
        let poses: Vec<(f64, f64, f64)> = match self.last {
            None => vec![now],
            Some(prev) => {
                let dist = (now.0 - prev.0).hypot(now.1 - prev.1);
                self.since_take += dist;
                let n = ((dist / step).ceil() as usize).clamp(1, 10_000);
                let dyaw = (now.2 - prev.2 + std::f64::consts::PI)
                    .rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                (1..=n)
                    .map(|k| {
                        let f = k as f64 / n as f64;
                        (
                            prev.0 + f * (now.0 - prev.0),
                            prev.1 + f * (now.1 - prev.1),
                            prev.2 + f * dyaw,
                        )
                    })
                    .collect()
            }
        };
        let first = self.last.is_none();
        self.last = Some(now);
        let geometry = *map.geometry();
        if let Ok(mut layer) = map.layer_mut(TRAVERSED) {
            for pose in &poses {
                for index in PolygonIter::new(&geometry, &self.corners(*pose)) {
                    if let Some(v) = layer.get_mut(index) {
                        *v = 1.0;
                    }
                }
            }
        }
        if !(first || self.since_take >= self.config.every) {
            return Vec::new();
        }
        self.since_take = 0.0;
        self.windows_at(&geometry, now)
    }

    /// The windows under the robot at a planar pose: centres on a grid of
    /// `window_spacing` over the footprint (inside the polygon), the centre first.
    fn windows_at(
        &self,
        geometry: &trav_gridmap::GridGeometry,
        pose: (f64, f64, f64),
    ) -> Vec<Region> {
        let poly = &self.config.polygon;
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in poly {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let mut centres = vec![[0.0, 0.0]];
        let sp = self.config.window_spacing;
        let (ni, nj) = (
            ((hi[0] - lo[0]) / sp).floor() as i64,
            ((hi[1] - lo[1]) / sp).floor() as i64,
        );
        for i in -ni..=ni {
            for j in -nj..=nj {
                let c = [i as f64 * sp, j as f64 * sp];
                if (i, j) != (0, 0) && inside(poly, c) {
                    centres.push(c);
                }
            }
        }
        let side = self.window_cells as f64 * geometry.resolution();
        let (s, c) = pose.2.sin_cos();
        centres
            .into_iter()
            .filter_map(|p| {
                let at = [pose.0 + c * p[0] - s * p[1], pose.1 + s * p[0] + c * p[1]];
                let r = geometry.region_around(at, [side, side])?;
                (!r.was_clipped()).then_some(r.region)
            })
            .collect()
    }
}

/// Even–odd point-in-polygon test.
fn inside(poly: &[[f64; 2]], p: [f64; 2]) -> bool {
    let mut odd = false;
    let n = poly.len();
    for k in 0..n {
        let (a, b) = (poly[k], poly[(k + n - 1) % n]);
        if (a[1] > p[1]) != (b[1] > p[1])
            && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0]
        {
            odd = !odd;
        }
    }
    odd
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(polygon: &[[f64; 2]]) -> Result<(), String> {
        FootprintConfig {
            polygon: polygon.to_vec(),
            ..FootprintConfig::default()
        }
        .validate()
    }

    #[test]
    fn footprints_that_cross_themselves_or_enclose_nothing_are_refused() {
        assert!(check(&FootprintConfig::default().polygon).is_ok());
        // A U with two edges on one line is still a simple polygon.
        let u = [
            [0.0, 0.0],
            [1.0, 0.0],
            [1.0, 1.0],
            [2.0, 1.0],
            [2.0, 0.0],
            [3.0, 0.0],
            [3.0, 2.0],
            [0.0, 2.0],
        ];
        assert!(check(&u).is_ok());
        let bow_tie = [[-1.0, -1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, 1.0]];
        assert!(check(&bow_tie).unwrap_err().contains("crosses itself"));
        let flat = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]];
        assert!(check(&flat).is_err());
    }
}
