//! The robot and where it drives: a polyline of waypoints at constant speed, with the
//! time spans during which it is teleoperated (learning on).

use serde::{Deserialize, Serialize};

use crate::ground::Ground;
use crate::lidar::Pose;
use crate::shapes::P2;

/// The platform: a Husky-size footprint and its sensor mounts (in `base_link`); a
/// `[robot]` table sets what differs from the Husky.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSpec {
    /// Footprint rectangle: length (x) and width (y), metres, centred on `base_link`.
    pub length: f64,
    pub width: f64,
    /// Height of `base_link` over the ground.
    pub base_height: f64,
    /// LiDAR origin in `base_link` (x, y, z).
    pub lidar_mount: [f64; 3],
    /// Camera optical centre in `base_link` and its downward tilt (degrees).
    pub camera_mount: [f64; 3],
    pub camera_tilt: f64,
    /// One camera per heading (degrees, counter-clockwise from forward), all at the
    /// mount with the same intrinsics: `[0]` is the one forward camera; `[0, 90, 180,
    /// 270]` a surround rig. The first records on `/camera/…`, the k-th on `/camera_k/…`.
    pub camera_headings: Vec<f64>,
}

impl Default for RobotSpec {
    /// Clearpath Husky: 0.99 × 0.67 m; LiDAR 0.7 m up, camera 0.6 m up tilted 15° down.
    fn default() -> Self {
        RobotSpec {
            length: 0.99,
            width: 0.67,
            base_height: 0.13,
            lidar_mount: [0.1, 0.0, 0.7],
            camera_mount: [0.35, 0.0, 0.6],
            camera_tilt: 15.0,
            camera_headings: vec![0.0],
        }
    }
}

/// The drive: waypoints visited in order at `speed`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectorySpec {
    pub waypoints: Vec<P2>,
    /// m/s.
    #[serde(default = "default_speed")]
    pub speed: f64,
    /// Seconds (from the start) during which the robot is teleoperated; empty means
    /// the whole drive.
    #[serde(default)]
    pub teleop: Vec<[f64; 2]>,
}

fn default_speed() -> f64 {
    1.0
}

/// A trajectory ready to sample.
#[derive(Clone, Debug)]
pub struct Trajectory {
    spec: TrajectorySpec,
    /// Distance along the path at each waypoint.
    cumulative: Vec<f64>,
}

impl Trajectory {
    pub fn new(spec: &TrajectorySpec) -> Result<Self, String> {
        if spec.waypoints.len() < 2 {
            return Err("trajectory: at least two waypoints".into());
        }
        if spec.speed.is_nan() || spec.speed <= 0.0 || spec.speed > 20.0 {
            return Err("trajectory: speed must be in (0, 20] m/s".into());
        }
        let mut cumulative = vec![0.0];
        for w in spec.waypoints.windows(2) {
            let d = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
            if !d.is_finite() || d <= 0.0 {
                return Err("trajectory: consecutive waypoints must differ and be finite".into());
            }
            cumulative.push(cumulative.last().copied().unwrap_or(0.0) + d);
        }
        for s in &spec.teleop {
            if s[0].is_nan() || s[1].is_nan() || s[0] > s[1] {
                return Err(
                    "trajectory: teleop spans are [start, end] seconds with start ≤ end".into(),
                );
            }
        }
        Ok(Trajectory {
            spec: spec.clone(),
            cumulative,
        })
    }

    pub fn length(&self) -> f64 {
        self.cumulative.last().copied().unwrap_or(0.0)
    }

    pub fn duration(&self) -> f64 {
        self.length() / self.spec.speed
    }

    /// Whether learning is on at time `t`.
    pub fn teleoperated(&self, t: f64) -> bool {
        self.spec.teleop.is_empty() || self.spec.teleop.iter().any(|s| t >= s[0] && t <= s[1])
    }

    /// Position and heading (yaw, radians) at time `t` (clamped to the drive).
    pub fn planar(&self, t: f64) -> (P2, f64) {
        let s = (t * self.spec.speed).clamp(0.0, self.length());
        let k = self
            .cumulative
            .partition_point(|&c| c <= s)
            .clamp(1, self.cumulative.len() - 1);
        let (a, b) = (self.spec.waypoints[k - 1], self.spec.waypoints[k]);
        let f = (s - self.cumulative[k - 1]) / (self.cumulative[k] - self.cumulative[k - 1]);
        (
            [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])],
            (b[1] - a[1]).atan2(b[0] - a[0]),
        )
    }

    /// `base_link` in the world at time `t`: on the ground, pitched and rolled by the
    /// slope under the footprint (heights at its front, back, left and right edges).
    pub fn base_pose(&self, t: f64, ground: &Ground, robot: &RobotSpec) -> Pose {
        let (p, yaw) = self.planar(t);
        let (s, c) = yaw.sin_cos();
        let (hl, hw) = (robot.length / 2.0, robot.width / 2.0);
        let at = |dx: f64, dy: f64| {
            ground
                .surface([p[0] + c * dx - s * dy, p[1] + s * dx + c * dy])
                .height
        };
        let pitch = -((at(hl, 0.0) - at(-hl, 0.0)) / robot.length).atan();
        let roll = ((at(0.0, -hw) - at(0.0, hw)) / robot.width).atan();
        let z = ground.surface(p).height + robot.base_height;
        Pose::from_ypr([p[0], p[1], z], yaw, pitch, roll)
    }
}
