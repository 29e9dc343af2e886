//! The relief: height of the bare ground at any point (before materials add their
//! roughness and offsets, see `ground.rs`).

use crate::world::{RasterSpec, TerrainSpec, WorldError};

/// Value noise: a seeded lattice of values in [−1, 1] smoothly interpolated; a pure
/// function of the position, so any point can be evaluated alone, in any order.
pub fn value_noise(x: f64, y: f64, wavelength: f64, seed: u64) -> f64 {
    let (u, v) = (x / wavelength, y / wavelength);
    let (iu, iv) = (u.floor(), v.floor());
    let (fu, fv) = (smooth(u - iu), smooth(v - iv));
    let l = |a: f64, b: f64| lattice(a as i64, b as i64, seed);
    let top = l(iu, iv) * (1.0 - fu) + l(iu + 1.0, iv) * fu;
    let bottom = l(iu, iv + 1.0) * (1.0 - fu) + l(iu + 1.0, iv + 1.0) * fu;
    top * (1.0 - fv) + bottom * fv
}

fn smooth(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// A hash of a lattice point to [−1, 1] (SplitMix64 finaliser).
pub fn lattice(i: i64, j: i64, seed: u64) -> f64 {
    let mut h = seed
        ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^= h >> 31;
    (h >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

/// A height raster (row-major, row 0 at `origin.y`, column 0 at `origin.x`).
#[derive(Clone, Debug)]
pub struct Raster {
    origin: [f64; 2],
    resolution: f64,
    width: usize,
    height: usize,
    values: Vec<f32>,
}

impl Raster {
    pub fn load(spec: &RasterSpec, what: &str) -> Result<Self, WorldError> {
        let bad = |message: String| WorldError::Invalid {
            path: what.to_owned(),
            message: format!("terrain.raster {}: {message}", spec.file.display()),
        };
        if spec.resolution.is_nan() || spec.resolution <= 0.0 {
            return Err(bad("resolution must be positive".into()));
        }
        let ext = spec.file.extension().and_then(|e| e.to_str()).unwrap_or("");
        let (width, height, values) = if ext.eq_ignore_ascii_case("png") {
            let img = image::open(&spec.file)
                .map_err(|e| bad(e.to_string()))?
                .to_luma16();
            let (w, h) = (img.width() as usize, img.height() as usize);
            let vals = img
                .as_raw()
                .iter()
                .map(|&v| (v as f64 * spec.scale + spec.offset) as f32)
                .collect();
            (w, h, vals)
        } else {
            return Err(bad(
                "use a 16-bit grey PNG (`scale` m per unit, `offset` m)".into(),
            ));
        };
        if width < 2 || height < 2 {
            return Err(bad("a raster needs at least 2×2 values".into()));
        }
        Ok(Raster {
            origin: spec.origin,
            resolution: spec.resolution,
            width,
            height,
            values,
        })
    }

    /// Bilinear height; positions outside take the nearest edge value.
    pub fn sample(&self, x: f64, y: f64) -> f64 {
        let u = ((x - self.origin[0]) / self.resolution).clamp(0.0, (self.width - 1) as f64);
        let v = ((y - self.origin[1]) / self.resolution).clamp(0.0, (self.height - 1) as f64);
        let (i, j) = (
            (u as usize).min(self.width - 2),
            (v as usize).min(self.height - 2),
        );
        let (fu, fv) = (u - i as f64, v - j as f64);
        let at = |a: usize, b: usize| self.values[b * self.width + a] as f64;
        let top = at(i, j) * (1.0 - fu) + at(i + 1, j) * fu;
        let bottom = at(i, j + 1) * (1.0 - fu) + at(i + 1, j + 1) * fu;
        top * (1.0 - fv) + bottom * fv
    }
}

/// The relief of a world, ready to evaluate.
#[derive(Clone, Debug)]
pub struct Terrain {
    spec: TerrainSpec,
    seed: u64,
    raster: Option<Raster>,
}

impl Terrain {
    pub fn new(spec: &TerrainSpec, seed: u64, what: &str) -> Result<Self, WorldError> {
        let raster = spec
            .raster
            .as_ref()
            .map(|r| Raster::load(r, what))
            .transpose()?;
        Ok(Terrain {
            spec: spec.clone(),
            seed,
            raster,
        })
    }

    /// Height of the bare ground (m).
    pub fn height(&self, x: f64, y: f64) -> f64 {
        let t = &self.spec;
        let mut h = t.base_height + self.raster.as_ref().map_or(0.0, |r| r.sample(x, y));
        for (k, o) in t.noise.iter().enumerate() {
            h += o.amplitude
                * value_noise(x, y, o.wavelength, self.seed.wrapping_add(k as u64 * 7919));
        }
        for hill in &t.hills {
            let radius = hill.effective_radius().unwrap_or(1.0);
            let r = (x - hill.center[0]).hypot(y - hill.center[1]);
            if r < radius {
                h += hill.height * (1.0 + (std::f64::consts::PI * r / radius).cos()) / 2.0;
            }
        }
        for s in &t.slopes {
            let (dx, dy) = (s.to[0] - s.from[0], s.to[1] - s.from[1]);
            let run = dx.hypot(dy);
            let along = ((x - s.from[0]) * dx + (y - s.from[1]) * dy) / run;
            h += along.clamp(0.0, run) * s.inclination.to_radians().tan();
        }
        for f in &t.flats {
            let inside = f.area.inside_distance([x, y]);
            if inside > 0.0 {
                let w = smooth((inside / f.blend.max(1e-9)).min(1.0));
                h += (f.height - h) * w;
            }
        }
        h
    }

    /// Upward unit normal by central differences over `eps` metres.
    pub fn normal(&self, x: f64, y: f64, eps: f64) -> [f64; 3] {
        let gx = (self.height(x + eps, y) - self.height(x - eps, y)) / (2.0 * eps);
        let gy = (self.height(x, y + eps) - self.height(x, y - eps)) / (2.0 * eps);
        let n = (gx * gx + gy * gy + 1.0).sqrt();
        [-gx / n, -gy / n, 1.0 / n]
    }
}
