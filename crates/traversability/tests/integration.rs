//! The integration tests of this crate, one binary: each file a module.

mod gates;
mod geometry;
mod layer;
mod pipeline;
mod pipeline_sim;
