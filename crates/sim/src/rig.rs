//! The sensors a simulated robot carries and where they sit: which LiDAR, the camera,
//! the odometry stream (rate and drift), the teleop flag's rate, and the frames of the
//! TF tree every recording uses.

use serde::{Deserialize, Serialize};

use crate::camera::CameraSpec;
use crate::lidar::{LidarSpec, Pose};
use crate::trajectory::RobotSpec;

/// Frame names of the recorded TF tree (REP 105): `map → odom → base_link →
/// {lidar_link, camera_optical_frame, camera_k_optical_frame…}`.
pub const MAP_FRAME: &str = "map";
pub const ODOM_FRAME: &str = "odom";
pub const BASE_FRAME: &str = "base_link";
pub const LIDAR_FRAME: &str = "lidar_link";

/// A LiDAR preset by name (`"os1_64"`, `"vlp_16"`) or a full description (fields not
/// given take the OS1-64's values).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum LidarChoice {
    Preset(String),
    Custom(LidarSpec),
}

impl LidarChoice {
    pub fn resolve(&self) -> Result<LidarSpec, String> {
        let spec = match self {
            LidarChoice::Preset(name) => match name.as_str() {
                "os1_64" | "os1-64" => LidarSpec::os1_64(),
                "vlp_16" | "vlp-16" => LidarSpec::vlp_16(),
                other => {
                    return Err(format!(
                        "sensors.lidar: unknown preset `{other}` (os1_64, vlp_16, or a table)"
                    ))
                }
            },
            LidarChoice::Custom(spec) => spec.clone(),
        };
        spec.validate()?;
        Ok(spec)
    }
}

/// Wheel odometry: its rate and how it drifts. Drift is a random walk per metre
/// driven; `map → odom` is recorded as the correction a perfect localiser would
/// publish, so `map → base_link` stays exact (as NEGS-UGV's ground-truth poses are)
/// while `odom → base_link` drifts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometrySpec {
    pub rate_hz: f64,
    /// Standard deviation of the distance error, as a fraction of the distance.
    pub distance_noise: f64,
    /// Standard deviation of the heading error per metre driven, degrees.
    pub yaw_noise_per_m: f64,
}

impl Default for OdometrySpec {
    fn default() -> Self {
        OdometrySpec {
            rate_hz: 50.0,
            distance_noise: 0.0,
            yaw_noise_per_m: 0.0,
        }
    }
}

/// Everything the robot records.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsSpec {
    pub lidar: LidarChoice,
    pub camera: CameraSpec,
    pub odometry: OdometrySpec,
    /// How often the `std_msgs/Bool` teleop flag is published.
    pub teleop_rate_hz: f64,
}

impl Default for SensorsSpec {
    fn default() -> Self {
        SensorsSpec {
            lidar: LidarChoice::Preset("os1_64".into()),
            camera: CameraSpec::default(),
            odometry: OdometrySpec::default(),
            teleop_rate_hz: 10.0,
        }
    }
}

impl SensorsSpec {
    pub fn validate(&self) -> Result<(), String> {
        self.lidar.resolve()?;
        self.camera.validate()?;
        let o = &self.odometry;
        if !(o.rate_hz > 0.0 && o.rate_hz <= 1000.0) {
            return Err("sensors.odometry: rate_hz must be in (0, 1000]".into());
        }
        if !(o.distance_noise >= 0.0 && o.distance_noise < 1.0 && o.yaw_noise_per_m >= 0.0) {
            return Err(
                "sensors.odometry: distance_noise in [0, 1) and yaw_noise_per_m ≥ 0".into(),
            );
        }
        if !(self.teleop_rate_hz > 0.0 && self.teleop_rate_hz <= 1000.0) {
            return Err("sensors.teleop_rate_hz must be in (0, 1000]".into());
        }
        Ok(())
    }
}

/// `lidar_link` in `base_link`: at its mount, axes parallel to the base's.
pub fn lidar_mount(robot: &RobotSpec) -> Pose {
    Pose::from_ypr(robot.lidar_mount, 0.0, 0.0, 0.0)
}

/// `camera_optical_frame` in `base_link`: at its mount, looking forward tilted down by
/// `camera_tilt`, with the optical axes (z forward, x right, y down).
pub fn camera_mount(robot: &RobotSpec) -> Pose {
    camera_mount_at(robot, 0.0)
}

/// One camera of the rig: where it records and where it sits.
#[derive(Clone, Debug)]
pub struct CameraPlace {
    pub image_topic: String,
    pub info_topic: String,
    pub frame: String,
    /// The optical frame in `base_link`.
    pub in_base: Pose,
}

/// Every camera of `robot.camera_headings`: the first on `/camera/…` in
/// `camera_optical_frame`, the k-th on `/camera_k/…` in `camera_k_optical_frame`.
pub fn camera_places(robot: &RobotSpec) -> Vec<CameraPlace> {
    robot
        .camera_headings
        .iter()
        .enumerate()
        .map(|(k, &heading)| {
            let name = if k == 0 {
                "camera".to_owned()
            } else {
                format!("camera_{k}")
            };
            CameraPlace {
                image_topic: format!("/{name}/image_raw"),
                info_topic: format!("/{name}/camera_info"),
                frame: format!("{name}_optical_frame"),
                in_base: camera_mount_at(robot, heading),
            }
        })
        .collect()
}

/// Refuses headings that are not finite, repeat one another, or are more than eight.
pub fn check_camera_headings(robot: &RobotSpec) -> Result<(), String> {
    let h = &robot.camera_headings;
    if h.is_empty() || h.len() > 8 || h.iter().any(|v| !v.is_finite()) {
        return Err("robot.camera_headings: 1 to 8 finite headings (degrees)".into());
    }
    for (i, a) in h.iter().enumerate() {
        // Apart by a multiple of 360° (either side of it: 0 and 359.9999999 repeat).
        let same = |b: &f64| {
            let d = (a - b).rem_euclid(360.0);
            d.min(360.0 - d) < 1e-6
        };
        if h[i + 1..].iter().any(same) {
            return Err(format!("robot.camera_headings: {a}° is there twice"));
        }
    }
    Ok(())
}

/// The camera at `heading` degrees from forward, tilted down by `camera_tilt`.
fn camera_mount_at(robot: &RobotSpec, heading: f64) -> Pose {
    let tilt = Pose::from_ypr(
        robot.camera_mount,
        heading.to_radians(),
        robot.camera_tilt.to_radians(),
        0.0,
    );
    // Columns: optical x = −y_link, optical y = −z_link, optical z = x_link.
    let optical = Pose {
        position: [0.0; 3],
        rotation: [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]],
    };
    tilt.compose(&optical)
}

/// A rotation matrix as a unit quaternion (x, y, z, w), w ≥ 0.
pub fn quaternion(r: &[[f64; 3]; 3]) -> [f64; 4] {
    let trace = r[0][0] + r[1][1] + r[2][2];
    let q = if trace > 0.0 {
        let s = (trace + 1.0).sqrt() * 2.0;
        [
            (r[2][1] - r[1][2]) / s,
            (r[0][2] - r[2][0]) / s,
            (r[1][0] - r[0][1]) / s,
            0.25 * s,
        ]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let s = (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt() * 2.0;
        [
            0.25 * s,
            (r[0][1] + r[1][0]) / s,
            (r[0][2] + r[2][0]) / s,
            (r[2][1] - r[1][2]) / s,
        ]
    } else if r[1][1] > r[2][2] {
        let s = (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt() * 2.0;
        [
            (r[0][1] + r[1][0]) / s,
            0.25 * s,
            (r[1][2] + r[2][1]) / s,
            (r[0][2] - r[2][0]) / s,
        ]
    } else {
        let s = (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt() * 2.0;
        [
            (r[0][2] + r[2][0]) / s,
            (r[1][2] + r[2][1]) / s,
            0.25 * s,
            (r[1][0] - r[0][1]) / s,
        ]
    };
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let sign = if q[3] < 0.0 { -1.0 } else { 1.0 };
    [
        q[0] * sign / n,
        q[1] * sign / n,
        q[2] * sign / n,
        q[3] * sign / n,
    ]
}
