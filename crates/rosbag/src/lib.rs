//! rosbag2 recordings in and out without a ROS installation.
//!
//! * [`cdr`]: the CDR wire format of ROS 2 messages (both endiannesses in, little-endian
//!   out), every length checked before anything is allocated.
//! * [`msg`]: the message types trav uses, with codecs and `ros2msg` definitions.

pub mod cdr;
mod error;
pub mod mcap_bag;
pub mod msg;

pub use error::{BagError, CdrError};
pub use msg::RosMessage;
