#![forbid(unsafe_code)]
#![doc = include_str!("../README.md")]

pub mod changes;
pub mod config;
pub mod counts;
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
pub mod sparse_views;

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
