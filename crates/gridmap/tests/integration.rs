//! The integration tests of this crate, one binary: each file a module.

mod convert;
mod geometry;
mod iterators;
mod map;
