//! Procedural outdoor worlds with perfect ground truth (issue #6, in progress).
//!
//! So far: the world description file ([`WorldSpec`], TOML, validated with errors that
//! name the field) and its 2-D shapes ([`Area`]: polygons, bands along polylines,
//! discs). The terrain, obstacles, sensors and the bag recorder build on these.

pub mod shapes;
pub mod world;

pub use shapes::{Area, P2};
pub use world::{WorldError, WorldSpec};
