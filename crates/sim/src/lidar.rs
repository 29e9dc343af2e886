//! A spinning multi-beam LiDAR: beams at fixed elevations swept in azimuth, with range
//! noise, dropouts and a maximum range; every point keeps its class and instance.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::obstacles::Ray;
use crate::raycast::{Clearance, Hit, NearbyParts, Sight, SurfaceRaster, LANES};
use crate::scene::Scene;

/// Sensor parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarSpec {
    /// Elevation of every beam, degrees (uniform between the two when `beams` is set).
    pub fov_down: f64,
    pub fov_up: f64,
    pub beams: usize,
    /// Azimuth samples per revolution.
    pub columns: usize,
    pub min_range: f64,
    pub max_range: f64,
    /// Standard deviation of the range noise (m).
    pub range_noise: f64,
    /// Fraction of returns lost at random.
    pub dropout: f64,
    /// Revolutions per second (the scan rate).
    pub rate_hz: f64,
}

impl Default for LidarSpec {
    fn default() -> Self {
        LidarSpec::os1_64()
    }
}

impl LidarSpec {
    /// An Ouster OS1-64-like sensor: 64 beams over ±22.5°, 1024 columns, 10 Hz, 120 m.
    pub fn os1_64() -> Self {
        LidarSpec {
            fov_down: -22.5,
            fov_up: 22.5,
            beams: 64,
            columns: 1024,
            min_range: 0.3,
            max_range: 120.0,
            range_noise: 0.015,
            dropout: 0.01,
            rate_hz: 10.0,
        }
    }

    /// A Velodyne VLP-16-like sensor: 16 beams over ±15°, 1800 columns, 10 Hz, 100 m.
    pub fn vlp_16() -> Self {
        LidarSpec {
            fov_down: -15.0,
            fov_up: 15.0,
            beams: 16,
            columns: 1800,
            min_range: 0.4,
            max_range: 100.0,
            range_noise: 0.02,
            dropout: 0.01,
            rate_hz: 10.0,
        }
    }

    /// Elevation of beam `b`, radians (beam 0 lowest).
    pub fn elevation(&self, b: usize) -> f64 {
        let f = if self.beams > 1 {
            b as f64 / (self.beams - 1) as f64
        } else {
            0.5
        };
        (self.fov_down + f * (self.fov_up - self.fov_down)).to_radians()
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.beams == 0 || self.beams > 512 || self.columns == 0 || self.columns > 8192 {
            return Err("lidar: 1–512 beams and 1–8192 columns".into());
        }
        if !(self.fov_down <= self.fov_up && self.fov_down >= -90.0 && self.fov_up <= 90.0) {
            return Err("lidar: need −90 ≤ fov_down ≤ fov_up ≤ 90 degrees".into());
        }
        if !(0.0 <= self.min_range && self.min_range < self.max_range && self.max_range.is_finite())
        {
            return Err("lidar: need 0 ≤ min_range < max_range".into());
        }
        if !(self.range_noise >= 0.0 && (0.0..1.0).contains(&self.dropout) && self.rate_hz > 0.0) {
            return Err("lidar: range_noise ≥ 0, dropout in [0, 1), rate_hz > 0".into());
        }
        Ok(())
    }
}

/// A frame's pose in the world: its origin, and the rotation taking vectors in the
/// frame to world vectors (so the columns are the frame's axes in world coordinates).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub position: [f64; 3],
    /// Sensor-to-world rotation, row-major 3×3.
    pub rotation: [[f64; 3]; 3],
}

impl Pose {
    /// From position and yaw, pitch, roll (radians, ZYX as ROS).
    pub fn from_ypr(position: [f64; 3], yaw: f64, pitch: f64, roll: f64) -> Self {
        let (sy, cy) = yaw.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        let (sr, cr) = roll.sin_cos();
        Pose {
            position,
            rotation: [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ],
        }
    }

    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        [
            r[0][0] * v[0] + r[0][1] * v[1] + r[0][2] * v[2],
            r[1][0] * v[0] + r[1][1] * v[1] + r[1][2] * v[2],
            r[2][0] * v[0] + r[2][1] * v[1] + r[2][2] * v[2],
        ]
    }

    /// `self ∘ other`: `other` is a pose in this frame; the result is in this frame's
    /// parent (base in world ∘ sensor in base = sensor in world).
    pub fn compose(&self, other: &Pose) -> Pose {
        let a = &self.rotation;
        let b = &other.rotation;
        let mut rotation = [[0.0; 3]; 3];
        for (i, row) in rotation.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        let p = self.rotate(other.position);
        Pose {
            position: [
                self.position[0] + p[0],
                self.position[1] + p[1],
                self.position[2] + p[2],
            ],
            rotation,
        }
    }

    pub fn inverse(&self) -> Pose {
        let r = &self.rotation;
        let rotation = [
            [r[0][0], r[1][0], r[2][0]],
            [r[0][1], r[1][1], r[2][1]],
            [r[0][2], r[1][2], r[2][2]],
        ];
        let back = Pose {
            position: [0.0; 3],
            rotation,
        };
        let p = back.rotate(self.position);
        Pose {
            position: [-p[0], -p[1], -p[2]],
            rotation,
        }
    }

    /// World point → sensor frame.
    pub fn to_sensor(&self, p: [f64; 3]) -> [f64; 3] {
        let d = [
            p[0] - self.position[0],
            p[1] - self.position[1],
            p[2] - self.position[2],
        ];
        let r = &self.rotation;
        [
            r[0][0] * d[0] + r[1][0] * d[1] + r[2][0] * d[2],
            r[0][1] * d[0] + r[1][1] * d[1] + r[2][1] * d[2],
            r[0][2] * d[0] + r[1][2] * d[1] + r[2][2] * d[2],
        ]
    }
}

/// One return, in the sensor frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LidarPoint {
    pub xyz: [f32; 3],
    pub intensity: f32,
    pub ring: u16,
    /// Ground-truth class and obstacle instance (0 = ground).
    pub class: u16,
    pub instance: u32,
    /// Seconds after the scan's start (the column's azimuth time).
    pub time: f32,
}

/// Sweeps one revolution from `pose`; `seed` drives noise and dropouts (one seed per
/// scan gives reproducible bags). Columns run counter-clockwise from the sensor's +x.
pub fn scan(
    scene: &Scene,
    surface: &SurfaceRaster,
    spec: &LidarSpec,
    pose: &Pose,
    seed: u64,
) -> Vec<LidarPoint> {
    let parts = NearbyParts::gather(scene, [pose.position[0], pose.position[1]], spec.max_range);
    let sight = Sight::new(surface, &parts, pose.position);
    // Each beam's elevation, as its sine and cosine, once per scan: per beam and column
    // they were two `sin_cos` calls for each of 65 536 rays (libm's `sincos` fell from
    // 2.4 % to 1.7 % of a forest run's perf samples, the camera's share included).
    let elevations: Vec<(f64, f64)> = (0..spec.beams)
        .map(|b| spec.elevation(b).sin_cos())
        .collect();
    let azimuths: Vec<(f64, f64)> = (0..spec.columns)
        .map(|c| (std::f64::consts::TAU * c as f64 / spec.columns as f64).sin_cos())
        .collect();
    let beam_ray = |c: usize, b: usize| {
        let (az_sin, az_cos) = azimuths[c];
        let (el_sin, el_cos) = elevations[b];
        let local = [el_cos * az_cos, el_cos * az_sin, el_sin];
        let ray = Ray {
            origin: pose.position,
            dir: pose.rotate(local),
        };
        (local, ray)
    };
    // Columns a group of LANES at a time, each beam of the group's columns cast
    // together (their ground marches interleave), lowest beam first: a beam starts
    // its march where the beam below it found the ground still beneath it.
    let groups: Vec<Vec<LidarPoint>> = (0..spec.columns.div_ceil(LANES))
        .into_par_iter()
        .map(|g| {
            let first = g * LANES;
            let casts = if first + LANES <= spec.columns {
                cast_columns::<LANES>(&sight, spec, first, &beam_ray)
            } else {
                (first..spec.columns)
                    .flat_map(|c| cast_columns::<1>(&sight, spec, c, &beam_ray))
                    .collect()
            };
            casts
                .into_iter()
                .enumerate()
                .flat_map(|(k, hits)| column_points(spec, seed, first + k, hits))
                .collect()
        })
        .collect();
    groups.into_iter().flatten().collect()
}

/// The returns of column `c` from its casts: noise and dropouts drawn beam by beam,
/// in beam order, from the column's own seed.
fn column_points(spec: &LidarSpec, seed: u64, c: usize, hits: Vec<Cast>) -> Vec<LidarPoint> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed ^ (c as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let time = (c as f64 / spec.columns as f64 / spec.rate_hz) as f32;
    let mut out = Vec::with_capacity(spec.beams);
    // Noise drawn beam by beam, in beam order.
    for (b, (local, ray, hit)) in hits.into_iter().enumerate() {
        let Some(hit) = hit else {
            continue;
        };
        let dropped = rng.random::<f64>() < spec.dropout;
        let noise = spec.range_noise * gaussian(&mut rng);
        let range = hit.t + noise;
        if dropped || range < spec.min_range || range > spec.max_range {
            continue;
        }
        let cos_inc =
            -(hit.normal[0] * ray.dir[0] + hit.normal[1] * ray.dir[1] + hit.normal[2] * ray.dir[2]);
        let r = [local[0] * range, local[1] * range, local[2] * range];
        out.push(LidarPoint {
            xyz: [r[0] as f32, r[1] as f32, r[2] as f32],
            intensity: (100.0 * cos_inc.clamp(0.05, 1.0) / (1.0 + 0.01 * range)) as f32,
            ring: b as u16,
            class: hit.class,
            instance: hit.instance,
            time,
        });
    }
    out
}

/// A beam's local direction, its ray, and what it hit.
type Cast = ([f64; 3], Ray, Option<Hit>);

/// Casts every beam of columns `first..first + N`, beam by beam from the lowest, each
/// column a chain of [`Clearance`]s; one list of casts per column, in beam order.
fn cast_columns<const N: usize>(
    sight: &Sight,
    spec: &LidarSpec,
    first: usize,
    beam_ray: &impl Fn(usize, usize) -> ([f64; 3], Ray),
) -> Vec<Vec<Cast>> {
    let mut columns: Vec<Vec<Cast>> = (0..N).map(|_| Vec::with_capacity(spec.beams)).collect();
    let mut after: [Option<Clearance>; N] = [None; N];
    for b in 0..spec.beams {
        let beams: [([f64; 3], Ray); N] = std::array::from_fn(|k| beam_ray(first + k, b));
        let rays = beams.map(|(_, r)| r);
        let found = sight.cast_lanes_after(&rays, &after, spec.max_range);
        for (k, ((local, ray), (hit, clearance))) in beams.into_iter().zip(found).enumerate() {
            columns[k].push((local, ray, hit));
            after[k] = clearance;
        }
    }
    columns
}

/// A standard normal (Box–Muller).
pub(crate) fn gaussian(rng: &mut Pcg64Mcg) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
