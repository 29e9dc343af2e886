//! trav as a live ROS 2 node, talking DDS directly (RustDDS): no ROS installation, no
//! build against ROS. Subscriptions use ROS 2's wire names (`rt/…`,
//! `pkg::msg::dds_::Type_`) and QoS profiles; messages cross as CDR bytes that
//! `trav-rosbag`'s codecs read and write, so a bag and the wire share one decoder
//! ([`route`]). The same [`trav_traversability::Pipeline`] as `trav run` does the work.
#![forbid(unsafe_code)]

pub mod config;
pub mod discovery;
pub mod grid_map_sender;
pub mod inbox;
pub mod latency;
pub mod names;
pub mod node;
pub mod player;
pub mod qos;
pub mod raw;
pub mod route;

pub use config::{NodeConfig, SensorQueue};
pub use node::{join, run, NodeError, NodeSummary, TopicCounts};
pub use qos::InputReliability;
pub use route::{CameraTopics, Message, RouteError, Routes};
