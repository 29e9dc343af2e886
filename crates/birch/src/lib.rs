//! BIRCH clustering (Zhang, Ramakrishnan & Livny, 1996) that makes the same decisions
//! as scikit-learn's `sklearn.cluster.Birch` (with `n_clusters=None`), far faster.
//!
//! * [`Birch::insert`] / [`Birch::insert_batch`]: incremental clustering into a CF-tree
//!   with scikit-learn's `threshold` and `branching_factor`; clustering features kept
//!   in f64.
//! * [`Birch::nearest`] / [`Birch::nearest_batch`] / [`Birch::predict`]: the exact
//!   nearest subcluster, multi-threaded, through [`search::Centres`], the one search the
//!   traversability layer uses too; see [`search`] for why it is exact.
//! * [`Birch::merge`]: CF additivity, so two robots' (or sessions') experience combine.
//! * [`Birch::save`] / [`Birch::load`]: a versioned, checksummed file written
//!   atomically; see [`persist`] for the layout.
//! * `max_subclusters`: a memory bound, kept by rebuilding with a larger threshold.

mod birch;
mod cf;
mod closest;
mod error;
pub mod persist;
pub mod search;
pub mod simd;
pub mod synthetic;
mod tree;

pub use birch::{Birch, BirchParams, MAX_BRANCHING_FACTOR};
pub use cf::ClusteringFeature;
pub use error::BirchError;
pub use search::Centres;
