//! The integration tests of this crate, one binary: each file a module.

mod camera;
mod common;
mod ground;
mod horizon;
mod lidar;
mod obstacles;
mod raycast;
mod record;
mod trajectory;
mod world_file;
