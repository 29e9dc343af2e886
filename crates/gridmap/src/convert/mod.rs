//! ROS-shaped data: plain structs with the fields of `nav_msgs/OccupancyGrid` and
//! `grid_map_msgs/GridMap`, so the `rosbag` crate can encode them without this crate
//! knowing CDR.

mod grid_map_msg;
mod occupancy;

pub use grid_map_msg::{GridMapMsgData, MultiArrayData, MultiArrayDim};
pub use occupancy::OccupancyGridData;

/// `geometry_msgs/Pose`: position and orientation quaternion (x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub position: [f64; 3],
    pub orientation: [f64; 4],
}

impl Pose {
    pub fn from_position(position: [f64; 3]) -> Self {
        Self {
            position,
            orientation: [0.0, 0.0, 0.0, 1.0],
        }
    }

    /// Identity orientation, or the all-zero quaternion that ROS 1 tools leave unset.
    pub(crate) fn is_axis_aligned(&self) -> bool {
        let [x, y, z, w] = self.orientation;
        let tol = 1e-6;
        let unset = self.orientation.iter().all(|v| v.abs() < tol);
        let identity =
            x.abs() < tol && y.abs() < tol && z.abs() < tol && (w.abs() - 1.0).abs() < tol;
        unset || identity
    }
}

/// Resolutions travel as `f32` in an OccupancyGrid: 0.1 becomes 0.100000001…; taking
/// the shortest decimal that round-trips the `f32` gives back the 0.1 that was meant.
pub(crate) fn f32_to_f64_decimal(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(v as f64)
}
