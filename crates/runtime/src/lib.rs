#![forbid(unsafe_code)]
#![doc = include_str!("../README.md")]

pub mod build;
pub mod config;
pub mod frames;
pub mod names;
pub mod node_config;
pub mod replay;
pub mod route;

pub use build::{build_pipeline, encoder, fill_open_inputs, info_topic, resolve_topics, Inputs};
pub use config::TravConfig;
pub use node_config::{InputReliability, NodeConfig, SensorQueue};
pub use replay::{replay, ReplayEnd, ReplayHooks};
pub use route::{CameraTopics, Message, RouteError, Routes};
