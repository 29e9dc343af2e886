//! The integration tests of this crate, one binary: each file a module.

mod metrics;
mod truth;
