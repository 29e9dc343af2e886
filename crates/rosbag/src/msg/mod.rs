//! ROS 2 message types used by trav, with CDR codecs and their `ros2msg` definitions.
//!
//! Field names and order follow the ROS 2 interface definitions (Humble and later);
//! type names are `pkg/msg/Type` as rosbag2 records them.

mod defs;
mod diagnostics;
mod geometry;
mod grid_map;
mod nav;
mod sensor;
mod std_msgs;
mod tf;
mod visualization;

pub use defs::TypeDef;
pub use diagnostics::{DiagnosticArray, DiagnosticStatus, Experience, KeyValue};
pub use geometry::{
    Point, Pose, PoseStamped, PoseWithCovariance, PoseWithCovarianceStamped, Quaternion, Transform,
    TransformStamped, Twist, TwistWithCovariance, Vector3,
};
pub use grid_map::{
    Float32MultiArray, GridMapInfo, GridMapMsg, MultiArrayDimension, MultiArrayLayout,
};
pub use nav::{MapMetaData, OccupancyGrid, Odometry, Path};
pub use sensor::{
    CameraInfo, CompressedImage, Image, Joy, PointCloud2, PointField, RegionOfInterest,
};
pub use std_msgs::{Bool, Header, StringMsg, Time};
pub use tf::TfMessage;
pub use visualization::{ColorRgba, Marker, MarkerArray, MeshFile, UvCoordinate};

use crate::cdr::{CdrReader, CdrWriter};
use crate::error::CdrError;

/// A message type with a CDR codec.
pub trait RosMessage: Sized {
    /// The interface definition (name, fields, dependencies).
    const DEF: &'static TypeDef;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError>;
    fn write(&self, w: &mut CdrWriter);

    /// `pkg/msg/Type`, as rosbag2 and DDS type names use it.
    fn type_name() -> String {
        Self::DEF.ros2_name()
    }

    /// The full `ros2msg` text, dependencies appended (MCAP schema data).
    fn definition() -> String {
        Self::DEF.full_definition()
    }

    /// Decodes one serialized message (encapsulation header included). Trailing bytes
    /// are allowed: DDS pads messages to a multiple of 4.
    fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        Self::read(&mut CdrReader::new(bytes)?)
    }

    fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        self.write(&mut w);
        w.finish()
    }
}
