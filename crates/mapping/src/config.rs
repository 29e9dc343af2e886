//! The map and the fusion, with a documented default for every field (the `[map]` and
//! `[fusion]` tables of trav's configuration file).

use serde::{Deserialize, Serialize};

/// How each cell's elevation is estimated from the points that fall in it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Estimator {
    /// elevation_mapping's 1-D Kalman filter per cell: each point's variance comes from
    /// the range noise model; a point farther than `mahalanobis_threshold` standard
    /// deviations from the estimate is an outlier — within one cloud the highest
    /// return wins, across clouds the cell's variance grows by `multi_height_noise` so
    /// that a persistent change is taken up.
    Kalman,
    /// Running mean (variance = running sample variance).
    Mean,
    /// Highest point seen.
    Max,
}

/// The map: where it lies and how fine it is (the `[map]` table).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapSpec {
    /// The fixed frame the map lives in.
    pub frame_id: String,
    /// Cell size (m).
    pub resolution: f64,
    /// Side lengths (m).
    pub length: [f64; 2],
    /// Re-centre the map on the robot before each cloud (a moving window; cells that
    /// leave it are forgotten); otherwise it stays centred on `center`.
    pub follow_robot: bool,
    /// Centre of a fixed map in `frame_id` (m).
    pub center: [f64; 2],
}

impl Default for MapSpec {
    fn default() -> Self {
        MapSpec {
            frame_id: "map".into(),
            resolution: 0.1,
            length: [40.0, 40.0],
            follow_robot: true,
            center: [0.0, 0.0],
        }
    }
}

impl MapSpec {
    pub fn validate(&self) -> Result<(), String> {
        let positive = |v: f64| v > 0.0 && v.is_finite();
        if !positive(self.resolution) || !positive(self.length[0]) || !positive(self.length[1]) {
            return Err("[map] resolution and length must be positive".into());
        }
        let cells = (self.length[0] / self.resolution) * (self.length[1] / self.resolution);
        if cells > 1.0e8 {
            return Err(format!(
                "[map] {cells:.0} cells is too many (at most 10⁸: length / resolution ≤ 10 000 per side)"
            ));
        }
        if self.frame_id.is_empty() {
            return Err("[map] frame_id must not be empty".into());
        }
        // 10 000 km: any projected coordinate on Earth (UTM northings reach 10⁷ m);
        // beyond it cell indices lose their precision.
        if !self.center.iter().all(|c| c.is_finite() && c.abs() <= 1e7) {
            return Err(format!(
                "[map] center must be finite and within 10 000 km of the frame's origin, got {:?}",
                self.center
            ));
        }
        Ok(())
    }
}

/// The range-dependent noise of a point's height: σ(r) = `base` + `per_m` · r.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseModel {
    pub base: f64,
    pub per_m: f64,
}

impl Default for NoiseModel {
    fn default() -> Self {
        NoiseModel {
            base: 0.01,
            per_m: 0.002,
        }
    }
}

/// A camera that colours points.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// A name for messages (usually the image topic).
    pub name: String,
    /// Use this frame instead of the images' `frame_id`.
    #[serde(default)]
    pub frame: Option<String>,
    /// Seconds added to image stamps (a camera whose clock runs late has a positive
    /// offset).
    #[serde(default)]
    pub time_offset: f64,
}

/// How clouds and images become cells (the `[fusion]` table).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FusionConfig {
    /// The robot's body frame (body box, height band, the centre of a following map).
    pub base_frame: String,
    /// Points nearer to or farther from the sensor are dropped (m).
    pub min_range: f64,
    pub max_range: f64,
    /// Points inside this box in `base_frame` are the robot itself (min, max corners).
    pub body_box: [[f64; 3]; 2],
    /// Points below or above these heights in `base_frame` are dropped (overhangs,
    /// canopies, reflections far below).
    pub min_height: f64,
    pub max_height: f64,
    pub estimator: Estimator,
    pub noise: NoiseModel,
    pub mahalanobis_threshold: f64,
    pub multi_height_noise: f64,
    /// Floor of a cell's variance (m²): keeps the filter able to move.
    pub min_variance: f64,
    /// An image may colour a cloud up to this far apart in time (s).
    pub image_tolerance: f64,
    /// Take colour from a cloud's own `rgb`/`rgba` field when it has one (before any
    /// camera).
    pub use_cloud_colour: bool,
    pub cameras: Vec<CameraConfig>,
}

impl Default for FusionConfig {
    fn default() -> Self {
        FusionConfig {
            base_frame: "base_link".into(),
            min_range: 0.5,
            max_range: 30.0,
            body_box: [[-0.6, -0.45, -0.3], [0.6, 0.45, 0.9]],
            min_height: -3.0,
            max_height: 1.5,
            estimator: Estimator::Kalman,
            noise: NoiseModel::default(),
            mahalanobis_threshold: 2.5,
            multi_height_noise: 1e-4,
            min_variance: 1e-6,
            image_tolerance: 0.05,
            use_cloud_colour: true,
            cameras: Vec::new(),
        }
    }
}

impl FusionConfig {
    /// Checks every field; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |v: f64| v > 0.0 && v.is_finite();
        if self.base_frame.is_empty() {
            return Err("[fusion] base_frame must not be empty".into());
        }
        if !(self.min_range >= 0.0 && self.min_range < self.max_range && self.max_range.is_finite())
        {
            return Err("[fusion] need 0 ≤ min_range < max_range".into());
        }
        if self.min_height.is_nan()
            || self.max_height.is_nan()
            || self.min_height >= self.max_height
        {
            return Err("[fusion] need min_height < max_height".into());
        }
        if !(0..3).all(|k| self.body_box[0][k] <= self.body_box[1][k]) {
            return Err("[fusion] body_box is [min corner, max corner]".into());
        }
        if !(self.noise.base >= 0.0
            && self.noise.per_m >= 0.0
            && self.noise.base + self.noise.per_m > 0.0)
        {
            return Err("[fusion] noise base and per_m must be ≥ 0, not both 0".into());
        }
        if !(positive(self.mahalanobis_threshold)
            && self.multi_height_noise >= 0.0
            && positive(self.min_variance))
        {
            return Err(
                "[fusion] mahalanobis_threshold and min_variance must be positive, \
                 multi_height_noise ≥ 0"
                    .into(),
            );
        }
        if self.image_tolerance.is_nan() || self.image_tolerance < 0.0 {
            return Err("[fusion] image_tolerance must be ≥ 0".into());
        }
        for c in &self.cameras {
            if !c.time_offset.is_finite() {
                return Err(format!(
                    "[fusion] camera `{}` time_offset must be finite",
                    c.name
                ));
            }
        }
        Ok(())
    }
}
