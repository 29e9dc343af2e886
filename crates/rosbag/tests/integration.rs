//! The integration tests of this crate, one binary: each file a module.

mod bag_interop;
mod cdr_interop;
mod common;
mod compressed_image;
mod damage_recovery;
mod early_stop;
mod pointcloud;
mod real_bags;
mod robustness;
