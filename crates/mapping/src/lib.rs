//! LiDAR + camera fusion into trav's multi-layer grid map (docs/architecture.md, step 1), the way
//! elevation_mapping users expect it, fast on a CPU.
//!
//! * [`transform`]: rigid transforms and a TF buffer (static and dynamic, interpolated).
//! * [`camera`]: the pinhole model of `sensor_msgs/CameraInfo` (K, D with `plumb_bob` and
//!   `rational_polynomial`, binning, ROI); [`image`]: the pixel layouts read.
//! * [`fusion::Fuser`]: filters a cloud (non-finite points, the robot's body box, range,
//!   height band), colours it from its own field or the camera image nearest in time,
//!   transforms it with the TF at its stamp and updates each cell's elevation (Kalman,
//!   mean or max, with a range-dependent noise model and Mahalanobis outlier
//!   rejection), colour, counts and time; the map follows the robot or stays fixed.
//! * [`footprint`]: the robot's footprint swept into the `traversed` layer and the
//!   learner's windows under the robot every so many metres.
//! * [`diagnostics`]: skipped input is counted and reported at a limited rate.
//!
//! No ROS types and no I/O: adapters (bags, the simulator, a live node) convert their
//! messages into the plain types here.
#![forbid(unsafe_code)]

#[doc(hidden)]
pub mod bench_support;
pub mod camera;
pub mod config;
pub mod diagnostics;
pub mod elevation;
pub mod footprint;
pub mod fusion;
pub mod image;
pub mod transform;

pub use camera::{CameraError, CameraIntrinsics, CameraModel, Distortion, Roi};
pub use config::{CameraConfig, Estimator, FusionConfig, MapSpec, NoiseModel};
pub use diagnostics::Diagnostics;
pub use footprint::{FootprintConfig, FootprintTracker};
pub use fusion::{CloudReport, Fuser, Points};
pub use image::{Image, ImageError, PixelFormat};
pub use transform::{Isometry, TfBuffer, TfError};
