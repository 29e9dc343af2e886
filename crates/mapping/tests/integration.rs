//! The integration tests of this crate, one binary: each file a module.

mod camera;
mod fusion;
mod sim_bag;
mod transform;
