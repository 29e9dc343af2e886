//! The integration tests of this crate, one binary: each file a module.

mod golden;
mod int8;
mod training;
mod vae;
mod weights;
