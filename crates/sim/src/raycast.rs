//! Ray casting against the ground surface and the obstacles.
//!
//! The ground is sampled once into a raster (height and class at every vertex) with a
//! coarse max-height level over blocks of [`BLOCK`] × [`BLOCK`] cells; a ray skips every
//! block it passes above and is tested cell by cell (height linear along the ray
//! between the cell's entry and exit) only where it may touch the ground.

use rayon::prelude::*;

use crate::obstacles::{Primitive, Ray};
use crate::scene::Scene;

/// Cells per side of a max-height block.
pub const BLOCK: usize = 16;

/// What a ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f64,
    pub point: [f64; 3],
    pub normal: [f64; 3],
    pub class: u16,
    /// Obstacle instance (0 for the ground).
    pub instance: u32,
    /// Material index for ground hits, `None` for obstacles and water.
    pub material: Option<usize>,
}

/// The ground surface, sampled for fast ray casting.
#[derive(Clone, Debug)]
pub struct SurfaceRaster {
    origin: [f64; 2],
    resolution: f64,
    /// Vertices per side (cells + 1).
    nx: usize,
    ny: usize,
    height: Vec<f32>,
    class: Vec<u16>,
    /// u16::MAX for water.
    material: Vec<u16>,
    bx: usize,
    by: usize,
    block_max: Vec<f32>,
}

impl SurfaceRaster {
    /// Samples the scene's ground every `resolution` metres over its extent.
    pub fn new(scene: &Scene, resolution: f64) -> Self {
        let e = scene.spec().extent;
        let nx = ((e.max[0] - e.min[0]) / resolution).ceil() as usize + 1;
        let ny = ((e.max[1] - e.min[1]) / resolution).ceil() as usize + 1;
        let rows: Vec<(Vec<f32>, Vec<u16>, Vec<u16>)> = (0..ny)
            .into_par_iter()
            .map(|j| {
                let mut h = Vec::with_capacity(nx);
                let mut c = Vec::with_capacity(nx);
                let mut m = Vec::with_capacity(nx);
                for i in 0..nx {
                    let p = [
                        e.min[0] + i as f64 * resolution,
                        e.min[1] + j as f64 * resolution,
                    ];
                    let s = scene.ground.surface(p);
                    h.push(s.height as f32);
                    c.push(s.class);
                    m.push(if s.water.is_some() {
                        u16::MAX
                    } else {
                        s.material as u16
                    });
                }
                (h, c, m)
            })
            .collect();
        let mut height = Vec::with_capacity(nx * ny);
        let mut class = Vec::with_capacity(nx * ny);
        let mut material = Vec::with_capacity(nx * ny);
        for (h, c, m) in rows {
            height.extend(h);
            class.extend(c);
            material.extend(m);
        }
        let (bx, by) = ((nx - 1).div_ceil(BLOCK), (ny - 1).div_ceil(BLOCK));
        let mut block_max = vec![f32::NEG_INFINITY; bx * by];
        for j in 0..ny {
            for i in 0..nx {
                let v = height[j * nx + i];
                // A vertex bounds every block it is a corner of.
                for (bi, bj) in [
                    (i / BLOCK, j / BLOCK),
                    (i.saturating_sub(1) / BLOCK, j / BLOCK),
                    (i / BLOCK, j.saturating_sub(1) / BLOCK),
                    (i.saturating_sub(1) / BLOCK, j.saturating_sub(1) / BLOCK),
                ] {
                    if bi < bx && bj < by {
                        let b = &mut block_max[bj * bx + bi];
                        *b = b.max(v);
                    }
                }
            }
        }
        SurfaceRaster {
            origin: e.min,
            resolution,
            nx,
            ny,
            height,
            class,
            material,
            bx,
            by,
            block_max,
        }
    }

    /// Bilinear height; `None` outside the raster.
    pub fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        let u = (x - self.origin[0]) / self.resolution;
        let v = (y - self.origin[1]) / self.resolution;
        if !(u >= 0.0 && v >= 0.0 && u <= (self.nx - 1) as f64 && v <= (self.ny - 1) as f64) {
            return None;
        }
        let (i, j) = ((u as usize).min(self.nx - 2), (v as usize).min(self.ny - 2));
        let (fu, fv) = (u - i as f64, v - j as f64);
        let at = |a: usize, b: usize| self.height[b * self.nx + a] as f64;
        Some(
            (at(i, j) * (1.0 - fu) + at(i + 1, j) * fu) * (1.0 - fv)
                + (at(i, j + 1) * (1.0 - fu) + at(i + 1, j + 1) * fu) * fv,
        )
    }

    fn vertex_of(&self, x: f64, y: f64) -> usize {
        let i = (((x - self.origin[0]) / self.resolution).round() as usize).min(self.nx - 1);
        let j = (((y - self.origin[1]) / self.resolution).round() as usize).min(self.ny - 1);
        j * self.nx + i
    }

    /// First ground hit along the ray within `t_max`.
    pub fn cast(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        // Clip the ray to the raster's rectangle.
        let lo = self.origin;
        let hi = [
            lo[0] + (self.nx - 1) as f64 * self.resolution,
            lo[1] + (self.ny - 1) as f64 * self.resolution,
        ];
        let (mut t0, mut t1) = (0.0f64, t_max);
        for k in 0..2 {
            let d = ray.dir[k];
            if d.abs() < 1e-15 {
                if ray.origin[k] < lo[k] || ray.origin[k] > hi[k] {
                    return None;
                }
            } else {
                let (a, b) = ((lo[k] - ray.origin[k]) / d, (hi[k] - ray.origin[k]) / d);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
        }
        if t0 >= t1 {
            return None;
        }
        // Step through cells along the ray (2-D DDA), skipping whole blocks that lie
        // below the ray.
        let step = self.resolution;
        let horizontal = ray.dir[0].hypot(ray.dir[1]);
        let mut t = t0;
        let mut prev: Option<(f64, f64)> = None; // (t, ray z − ground) at the last sample
        while t <= t1 {
            let p = ray.at(t);
            let block = self.block_of(p[0], p[1]);
            if let Some(b) = block {
                let top = self.block_max[b] as f64;
                if p[2] > top + 1e-6 {
                    // Skip to where the ray leaves this block or drops to its top.
                    let t_exit = self.block_exit(ray, t, b).min(t1);
                    let t_drop = if ray.dir[2] < 0.0 {
                        t + (p[2] - top) / -ray.dir[2]
                    } else {
                        f64::INFINITY
                    };
                    let next = t_exit.min(t_drop).max(t + 1e-9);
                    if next > t + step {
                        prev = None;
                        t = next;
                        continue;
                    }
                }
            }
            let g = self.height_at(p[0], p[1])?;
            let f = p[2] - g;
            if f <= 0.0 {
                let t_hit = match prev {
                    Some((tp, fp)) if fp > 0.0 => tp + (t - tp) * fp / (fp - f),
                    _ => t,
                };
                let q = ray.at(t_hit);
                let v = self.vertex_of(q[0], q[1]);
                let gz = self.height_at(q[0], q[1]).unwrap_or(q[2]);
                let water = self.material[v] == u16::MAX;
                return Some(Hit {
                    t: t_hit,
                    point: [q[0], q[1], gz],
                    normal: self.normal_at(q[0], q[1]),
                    class: self.class[v],
                    instance: 0,
                    material: if water {
                        None
                    } else {
                        Some(self.material[v] as usize)
                    },
                });
            }
            prev = Some((t, f));
            // Half a cell per sample along the horizontal; steep rays step by height.
            t += (step * 0.5 / horizontal.max(1e-6))
                .min(f.max(step * 0.5) / ray.dir[2].abs().max(1e-6))
                .max(step * 0.05);
        }
        None
    }

    fn block_of(&self, x: f64, y: f64) -> Option<usize> {
        let u = (x - self.origin[0]) / self.resolution;
        let v = (y - self.origin[1]) / self.resolution;
        if u < 0.0 || v < 0.0 {
            return None;
        }
        let (bi, bj) = (u as usize / BLOCK, v as usize / BLOCK);
        (bi < self.bx && bj < self.by).then_some(bj * self.bx + bi)
    }

    fn block_exit(&self, ray: &Ray, t: f64, b: usize) -> f64 {
        let (bi, bj) = (b % self.bx, b / self.bx);
        let side = BLOCK as f64 * self.resolution;
        let lo = [
            self.origin[0] + bi as f64 * side,
            self.origin[1] + bj as f64 * side,
        ];
        let mut exit = f64::INFINITY;
        for (k, &start) in lo.iter().enumerate() {
            let d = ray.dir[k];
            if d.abs() > 1e-15 {
                let edge = if d > 0.0 { start + side } else { start };
                exit = exit.min((edge - ray.origin[k]) / d);
            }
        }
        exit.max(t) + 1e-9
    }

    /// Upward normal from the raster's central differences.
    pub fn normal_at(&self, x: f64, y: f64) -> [f64; 3] {
        let e = self.resolution;
        let h = |a: f64, b: f64| self.height_at(a, b);
        let (Some(xp), Some(xm), Some(yp), Some(ym)) =
            (h(x + e, y), h(x - e, y), h(x, y + e), h(x, y - e))
        else {
            return [0.0, 0.0, 1.0];
        };
        let (gx, gy) = ((xp - xm) / (2.0 * e), (yp - ym) / (2.0 * e));
        let n = (gx * gx + gy * gy + 1.0).sqrt();
        [-gx / n, -gy / n, 1.0 / n]
    }
}

/// Obstacle parts near a sensor, for a scan's worth of rays.
pub struct NearbyParts<'a> {
    parts: Vec<(&'a Primitive, u16, u32, [f64; 2], f64)>,
}

impl<'a> NearbyParts<'a> {
    /// Parts whose bounds come within `range` of `at` (horizontal).
    pub fn gather(scene: &'a Scene, at: [f64; 2], range: f64) -> Self {
        let mut parts = Vec::new();
        for o in &scene.obstacles {
            for p in &o.parts {
                let (lo, hi, _) = p.bounds();
                let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
                let r = (hi[0] - lo[0]).hypot(hi[1] - lo[1]) / 2.0;
                if (c[0] - at[0]).hypot(c[1] - at[1]) <= range + r {
                    parts.push((p, o.class, o.instance, c, r));
                }
            }
        }
        NearbyParts { parts }
    }

    /// Nearest obstacle hit within `t_max`.
    pub fn cast(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let h = ray.dir[0].hypot(ray.dir[1]);
        for &(p, class, instance, c, r) in &self.parts {
            // Horizontal distance from the part's centre to the ray's line: a cheap
            // reject before the exact test.
            if h > 1e-9 {
                let (ox, oy) = (c[0] - ray.origin[0], c[1] - ray.origin[1]);
                let along = (ox * ray.dir[0] + oy * ray.dir[1]) / h;
                let perp = (ox * ray.dir[1] - oy * ray.dir[0]).abs() / h;
                if perp > r || along < -r {
                    continue;
                }
            }
            let limit = best.map_or(t_max, |b| b.t);
            if let Some((t, normal)) = p.intersect(ray, 1e-6, limit) {
                best = Some(Hit {
                    t,
                    point: ray.at(t),
                    normal,
                    class,
                    instance,
                    material: None,
                });
            }
        }
        best
    }
}

/// Nearest hit of ground or obstacle.
pub fn cast(surface: &SurfaceRaster, parts: &NearbyParts, ray: &Ray, t_max: f64) -> Option<Hit> {
    let obstacle = parts.cast(ray, t_max);
    let ground = surface.cast(ray, obstacle.map_or(t_max, |h| h.t));
    match (ground, obstacle) {
        (Some(g), Some(o)) => Some(if g.t < o.t { g } else { o }),
        (g, o) => g.or(o),
    }
}
