//! A pinhole RGB camera rendered by ray casting: material textures sampled with
//! bilinear filtering at their physical tile size, sun shading with cast shadows, sky.

use std::path::Path;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::lidar::Pose;
use crate::obstacles::Ray;
use crate::raycast::{Clearance, Hit, NearbyParts, Sight, SurfaceRaster, LANES};
use crate::scene::Scene;
use crate::sunlight::SunlitGround;
use crate::world::{ObstacleKind, WorldError};

/// Intrinsics and exposure. The optical frame is ROS's: z forward, x right, y down.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSpec {
    pub width: u32,
    pub height: u32,
    /// Horizontal field of view, degrees (square pixels, principal point at the centre).
    pub hfov: f64,
    /// Brightness multiplier.
    pub exposure: f64,
    pub max_range: f64,
    pub rate_hz: f64,
}

impl Default for CameraSpec {
    fn default() -> Self {
        CameraSpec {
            width: 640,
            height: 480,
            hfov: 90.0,
            exposure: 1.0,
            max_range: 80.0,
            rate_hz: 10.0,
        }
    }
}

impl CameraSpec {
    pub fn fx(&self) -> f64 {
        self.width as f64 / 2.0 / (self.hfov.to_radians() / 2.0).tan()
    }

    /// The intrinsic matrix K, row-major, as `sensor_msgs/CameraInfo` carries it.
    pub fn k(&self) -> [f64; 9] {
        let f = self.fx();
        [
            f,
            0.0,
            self.width as f64 / 2.0,
            0.0,
            f,
            self.height as f64 / 2.0,
            0.0,
            0.0,
            1.0,
        ]
    }

    /// Pixel coordinates (u right, v down; pixel centres at +0.5) of a point in the
    /// optical frame, if in front of the camera.
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        let k = self.k();
        (p[2] > 0.0).then(|| [k[0] * p[0] / p[2] + k[2], k[4] * p[1] / p[2] + k[5]])
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 || self.width > 8192 || self.height > 8192 {
            return Err("camera: width and height must be 1–8192 pixels".into());
        }
        if !(self.hfov > 1.0
            && self.hfov < 179.0
            && self.exposure > 0.0
            && self.max_range > 0.0
            && self.rate_hz > 0.0)
        {
            return Err(
                "camera: hfov in (1, 179) degrees, positive exposure, max_range and rate".into(),
            );
        }
        Ok(())
    }
}

/// A decoded material texture (linear interpretation of its 8-bit values).
#[derive(Clone, Debug)]
struct Texture {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
    tile: f64,
}

impl Texture {
    fn sample(&self, x: f64, y: f64) -> [f64; 3] {
        let u = fract(x / self.tile) * self.width as f64 - 0.5;
        let v = (1.0 - fract(y / self.tile)) * self.height as f64 - 0.5;
        let (i0, j0) = (floor(u), floor(v));
        let (fu, fv) = (u - i0, v - j0);
        // u ∈ [−0.5, width − 0.5]: the texel columns are i0 and i0 + 1, wrapped.
        let wrap = |a: f64, n: usize| {
            let a = a as i64;
            if a < 0 {
                n - 1
            } else if a as usize >= n {
                a as usize - n
            } else {
                a as usize
            }
        };
        let (i, j) = (wrap(i0, self.width), wrap(j0, self.height));
        let (i1, j1) = (wrap(i0 + 1.0, self.width), wrap(j0 + 1.0, self.height));
        let mut out = [0.0; 3];
        for (i, j, w) in [
            (i, j, (1.0 - fu) * (1.0 - fv)),
            (i1, j, fu * (1.0 - fv)),
            (i, j1, (1.0 - fu) * fv),
            (i1, j1, fu * fv),
        ] {
            for (c, o) in out.iter_mut().enumerate() {
                *o += w * self.rgb[(j * self.width + i) * 3 + c] as f64 / 255.0;
            }
        }
        out
    }
}

/// ⌊x⌋ for |x| < 2⁶³ by truncation: the same value as `f64::floor`, which on the
/// baseline x86-64 target is a call into libm (a few per pixel added up to a few
/// percent of a frame).
#[inline(always)]
fn floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

/// x − ⌊x⌋, in [0, 1] (exact: the same value as `x.rem_euclid(1.0)`).
#[inline(always)]
fn fract(x: f64) -> f64 {
    x - floor(x)
}

/// Renders camera frames of a scene.
pub struct Renderer<'a> {
    scene: &'a Scene,
    surface: &'a SurfaceRaster,
    textures: Vec<Texture>,
    sun: [f64; 3],
    /// Which ground the sun reaches, and the shadow rays of everything else.
    sunlit: SunlitGround<'a>,
    ambient: f64,
}

/// How far a shadow ray looks for what hides the sun (m).
pub const SHADOW_REACH: f64 = 60.0;

impl<'a> Renderer<'a> {
    /// Loads every material's texture (an unreadable one is an error naming it).
    pub fn new(scene: &'a Scene, surface: &'a SurfaceRaster) -> Result<Self, WorldError> {
        let spec = scene.spec();
        let mut textures = Vec::new();
        for m in &spec.materials {
            let img = image::open(Path::new(&m.texture)).map_err(|e| WorldError::Texture {
                path: spec.name.clone(),
                texture: m.texture.clone(),
                message: e.to_string(),
            })?;
            let rgb = img.to_rgb8();
            textures.push(Texture {
                width: rgb.width() as usize,
                height: rgb.height() as usize,
                rgb: rgb.into_raw(),
                tile: m.tile_size,
            });
        }
        let (az, el) = (
            spec.sun.azimuth.to_radians(),
            spec.sun.elevation.to_radians(),
        );
        let sun = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
        Ok(Renderer {
            scene,
            surface,
            textures,
            sun,
            sunlit: SunlitGround::new(scene, surface, sun, SHADOW_REACH),
            ambient: spec.sun.ambient,
        })
    }

    /// Unit vector towards the sun.
    pub fn sun(&self) -> [f64; 3] {
        self.sun
    }

    /// Light reaching a surface point with normal `n`: ambient sky light plus direct
    /// sun unless something lies between the point and the sun (a shadow ray; `parts`
    /// must hold everything within [`SHADOW_REACH`] of the point).
    pub fn illumination(&self, parts: &NearbyParts, point: [f64; 3], n: [f64; 3]) -> f64 {
        let cos = n[0] * self.sun[0] + n[1] * self.sun[1] + n[2] * self.sun[2];
        if cos <= 0.0 || self.sunlit.hidden_from(parts, point, n) {
            self.ambient
        } else {
            self.ambient + (1.0 - self.ambient) * cos
        }
    }

    /// [`illumination`](Self::illumination) of the ground at `point` (normal `n`),
    /// with the sun's share from the world's [`SunlitGround`] instead of a shadow ray.
    pub fn ground_illumination(&self, point: [f64; 3], n: [f64; 3]) -> f64 {
        let cos = n[0] * self.sun[0] + n[1] * self.sun[1] + n[2] * self.sun[2];
        if cos <= 0.0 {
            return self.ambient;
        }
        let lit = self.sunlit.fraction(point[0], point[1]);
        self.ambient + (1.0 - self.ambient) * cos * lit
    }

    fn albedo(&self, hit: &Hit) -> [f64; 3] {
        if let Some(m) = hit.material {
            return self.textures[m].sample(hit.point[0], hit.point[1]);
        }
        if hit.instance == 0 {
            // Water: its colour with a share of sky.
            let w = self
                .scene
                .spec()
                .water
                .first()
                .map_or([52, 86, 110], |w| w.colour);
            return [
                w[0] as f64 / 255.0 * 0.8 + 0.12,
                w[1] as f64 / 255.0 * 0.8 + 0.14,
                w[2] as f64 / 255.0 * 0.8 + 0.17,
            ];
        }
        let kind = self.scene.obstacles[hit.instance as usize - 1].kind;
        match (kind, hit.part) {
            (ObstacleKind::Tree, 0) => [0.33, 0.24, 0.15],
            (ObstacleKind::Tree, _) => [0.18, 0.36, 0.12],
            (ObstacleKind::Bush, _) => [0.22, 0.42, 0.16],
            (ObstacleKind::Rock, _) => [0.5, 0.48, 0.45],
            (ObstacleKind::FallenTrunk, _) => [0.4, 0.3, 0.2],
            (ObstacleKind::LampPost, _) => [0.3, 0.3, 0.32],
            (ObstacleKind::Wall, _) => [0.62, 0.56, 0.5],
            (ObstacleKind::Building, _) => [0.72, 0.66, 0.6],
        }
    }

    fn sky(dir: [f64; 3]) -> [f64; 3] {
        let t = dir[2].clamp(0.0, 1.0);
        [0.78 - 0.4 * t, 0.84 - 0.28 * t, 0.92 - 0.05 * t]
    }

    /// The colour of a pixel whose ray met `hit` (the sky if nothing).
    fn shade(
        &self,
        parts: &NearbyParts,
        spec: &CameraSpec,
        ray: &Ray,
        hit: Option<Hit>,
    ) -> [u8; 3] {
        let colour = match hit {
            Some(hit) => {
                let a = self.albedo(&hit);
                let light = if hit.instance == 0 {
                    self.ground_illumination(hit.point, hit.normal)
                } else {
                    self.illumination(parts, hit.point, hit.normal)
                };
                let l = light * spec.exposure;
                [a[0] * l, a[1] * l, a[2] * l]
            }
            None => Self::sky(ray.dir),
        };
        // In [0.5, 255.5]: truncation rounds halves up, as `round` did.
        colour.map(|c| (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8)
    }

    /// An `rgb8` image (row-major, top row first) seen from `pose` (optical frame →
    /// world).
    pub fn render(&self, spec: &CameraSpec, pose: &Pose) -> Vec<u8> {
        let parts = NearbyParts::gather(
            self.scene,
            [pose.position[0], pose.position[1]],
            spec.max_range + 60.0,
        );
        let (w, h) = (spec.width as usize, spec.height as usize);
        let sight = Sight::new(self.surface, &parts, pose.position);
        let view = View {
            renderer: self,
            parts: &parts,
            sight: &sight,
            spec,
            pose,
            k: spec.k(),
        };
        // Strips of LANES columns, each rendered bottom row first: a pixel's ground
        // march starts where the pixel below found the ground still beneath it, and
        // the strip's columns march together (interleaved).
        let strips: Vec<(usize, Vec<u8>)> = (0..w.div_ceil(LANES))
            .into_par_iter()
            .map(|s| {
                let first = s * LANES;
                let n = LANES.min(w - first);
                let mut strip = vec![0u8; n * h * 3];
                view.strip(first, n, &mut strip);
                (first, strip)
            })
            .collect();
        let mut img = vec![0u8; w * h * 3];
        for (first, strip) in strips {
            let n = strip.len() / (h * 3);
            for (v, row) in strip.chunks_exact(n * 3).enumerate() {
                let at = (v * w + first) * 3;
                img[at..at + n * 3].copy_from_slice(row);
            }
        }
        img
    }
}

/// One frame's rendering state: what its rays are cast through and shaded by.
struct View<'r, 'a> {
    renderer: &'r Renderer<'a>,
    parts: &'r NearbyParts<'a>,
    sight: &'r Sight<'r>,
    spec: &'r CameraSpec,
    pose: &'r Pose,
    k: [f64; 9],
}

impl View<'_, '_> {
    fn ray_at(&self, u: usize, v: usize) -> Ray {
        let k = &self.k;
        let d = [
            (u as f64 + 0.5 - k[2]) / k[0],
            (v as f64 + 0.5 - k[5]) / k[4],
            1.0,
        ];
        let n = (d[0] * d[0] + d[1] * d[1] + 1.0).sqrt();
        Ray {
            origin: self.pose.position,
            dir: self.pose.rotate([d[0] / n, d[1] / n, d[2] / n]),
        }
    }

    /// Renders the `n` (≤ LANES) columns from `first`, bottom row first, into `out`
    /// (rows of `n` pixels). A strip at the image's right edge narrower than LANES casts
    /// its missing lanes too, past the edge, and drops them: the lanes are independent,
    /// so every strip runs the same code.
    fn strip(&self, first: usize, n: usize, out: &mut [u8]) {
        let (spec, h) = (self.spec, self.spec.height as usize);
        let mut after: [Option<Clearance>; LANES] = [None; LANES];
        for v in (0..h).rev() {
            let rays: [Ray; LANES] = std::array::from_fn(|j| self.ray_at(first + j, v));
            let found = self.sight.cast_lanes_after(&rays, &after, spec.max_range);
            for (j, (ray, (hit, clearance))) in rays.iter().zip(found).enumerate().take(n) {
                let at = (v * n + j) * 3;
                let rgb = self.renderer.shade(self.parts, spec, ray, hit);
                out[at..at + 3].copy_from_slice(&rgb);
                after[j] = clearance;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The texture lookup as first written (`rem_euclid` and libm's `floor`): the
    /// faster one must give the same colours.
    fn sample_reference(t: &Texture, x: f64, y: f64) -> [f64; 3] {
        let u = (x / t.tile).rem_euclid(1.0) * t.width as f64 - 0.5;
        let v = (1.0 - (y / t.tile).rem_euclid(1.0)) * t.height as f64 - 0.5;
        let (i0, j0) = (u.floor(), v.floor());
        let (fu, fv) = (u - i0, v - j0);
        let wrap = |a: f64, n: usize| (a as i64).rem_euclid(n as i64) as usize;
        let mut out = [0.0; 3];
        for (di, dj, w) in [
            (0.0, 0.0, (1.0 - fu) * (1.0 - fv)),
            (1.0, 0.0, fu * (1.0 - fv)),
            (0.0, 1.0, (1.0 - fu) * fv),
            (1.0, 1.0, fu * fv),
        ] {
            let (i, j) = (wrap(i0 + di, t.width), wrap(j0 + dj, t.height));
            for (c, o) in out.iter_mut().enumerate() {
                *o += w * t.rgb[(j * t.width + i) * 3 + c] as f64 / 255.0;
            }
        }
        out
    }

    #[test]
    fn texture_lookup_matches_its_reference() {
        let (width, height) = (7, 5);
        let texture = Texture {
            width,
            height,
            rgb: (0..width * height * 3)
                .map(|k| (k * 37 % 256) as u8)
                .collect(),
            tile: 1.3,
        };
        let mut k = 0u64;
        for _ in 0..20_000 {
            // A deterministic spread of points, negative and positive, on tile edges too.
            k = k
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let x = ((k >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 80.0;
            let y = ((k >> 3) % 1000) as f64 * 0.013 - 6.5;
            for (x, y) in [(x, y), (x.round() * 1.3, y), (x, (y * 10.0).round() * 0.13)] {
                assert_eq!(
                    texture.sample(x, y),
                    sample_reference(&texture, x, y),
                    "({x}, {y})"
                );
            }
        }
    }

    #[test]
    fn floor_and_fract_match_the_standard_library() {
        let mut x = -1.0e6f64;
        let values = std::iter::from_fn(|| {
            x += 0.377_123;
            (x < 1.0e6).then_some(x)
        })
        .chain([-0.0, 0.0, -1.0, 1.0, -0.5, 0.5, -1e-300, 2.5e12, -2.5e12]);
        for v in values {
            assert_eq!(floor(v), v.floor(), "floor {v}");
            assert_eq!(fract(v), v.rem_euclid(1.0), "fract {v}");
        }
    }
}
