//! rosbag2 recordings in and out without a ROS installation.
//!
//! * [`cdr`]: the CDR wire format of ROS 2 messages (both endiannesses in, little-endian
//!   out), every length checked before anything is allocated.
//! * [`msg`]: the message types trav uses, with codecs and `ros2msg` definitions.
//! * [`mcap_bag`]: rosbag2 bags in MCAP storage, written and read.
//! * [`pointcloud`]: PointCloud2 fields by name, zero-copy.
//!
//! The messages become the fusion's sensor types in `trav-runtime::frames`: this
//! crate knows nothing of the pipeline.

pub mod cdr;
mod error;
pub mod mcap_bag;
mod mcap_read;
mod metadata;
pub mod msg;
pub mod pointcloud;
mod sqlite_bag;

pub use error::{BagError, CdrError};
pub use msg::RosMessage;
