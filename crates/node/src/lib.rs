//! trav as a live ROS 2 node, talking DDS directly (RustDDS): no ROS installation, no
//! build against ROS. Subscriptions use ROS 2's wire names (`rt/…`,
//! `pkg::msg::dds_::Type_`) and QoS profiles; messages cross as CDR bytes that
//! `trav-rosbag`'s codecs read and write, so a bag and the wire share one decoder
//! ([`trav_runtime::route`]). The same [`trav_traversability::Pipeline`] as `trav run`
//! does the work, built from the same configuration by [`trav_runtime`].
#![forbid(unsafe_code)]

pub mod discovery;
pub mod grid_map_sender;
pub mod inbox;
pub mod latency;
pub mod node;
pub mod player;
pub mod qos;
pub mod raw;

pub use node::{join, run, NodeError, NodeSummary, TopicCounts};
