//! Experience-based traversability (DESIGN.md, steps 3–4): the [`Learner`] puts the
//! encoded patches under the robot into a BIRCH model, and the
//! [`TraversabilityLayer`] scores every window of the map against it — the paper's
//! Algorithm 1 — updating incrementally with results equal to a full recompute.
//!
//! Score of a window: `max(0, 1 − d / ε)` for the latent distance d to the nearest
//! learned subcluster; spread over the window with a Gaussian kernel that is 1 at its
//! centre; each cell keeps the maximum over the windows covering it. Windows with more
//! than `max_unknown` unknown cells are not scored; fewer unknown cells are filled with
//! the window's mean, channel by channel (learner and layer alike).

pub mod changes;
pub mod config;
pub mod counts;
pub mod distance;
pub mod fill;
pub mod geometry;
pub mod kernel;
pub mod lattice;
pub mod layer;
pub mod learner;
pub mod merge;
pub mod nav2;
pub mod patches;
pub mod pipeline;
pub mod reuse;

pub use config::LayerConfig;
pub use geometry::{
    apply_veto, geometric_traversability, geometric_verdict, GeometricLimits, Geometry,
};
pub use layer::{LayerError, TraversabilityLayer, UpdateStats, TRAVERSABILITY};
pub use learner::{LearnStats, Learner};
pub use pipeline::{
    check_learning_spans, Frame, LearningGate, Pipeline, PipelineConfig, PipelineError,
    PipelineStats,
};
