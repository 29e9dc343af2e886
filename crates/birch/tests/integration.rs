//! The integration tests of this crate, one binary: each file a module.

mod common;
mod kernels;
mod properties;
mod sklearn_equivalence;
