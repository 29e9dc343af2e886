//! The paper's evaluation in map space (docs/architecture.md step 6): a ground truth of labelled
//! LiDAR pillars whose traversable classes are those the robot has driven so far,
//! precision / recall / f0.5 / f1 / IoU over the cells both maps observe, at every
//! change of the driven set and over time, and the time a new class takes to be learned.
#![forbid(unsafe_code)]

pub mod bag_truth;
pub mod coverage;
pub mod errors;
pub mod evaluator;
pub mod metrics;
pub mod report;
pub mod truth;

pub use bag_truth::{ground_truth_from_bag, DrivenGate, TruthOptions};
pub use coverage::coverage_near_drive;
pub use errors::{error_places, CellTruth, ErrorPlaces, PlaceCounts};
pub use evaluator::{
    Adaptation, Checkpoint, ClassConfusion, Evaluator, MethodResult, Sample, RECALL_ONLY_BELOW,
};
pub use metrics::{Confusion, Scores};
pub use truth::{DrivenTimeline, DrivenTracker, GroundTruth, Legend, PillarMap};

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("ground truth: {0}")]
    Truth(String),
    #[error("maps: {0}")]
    Maps(String),
    #[error(transparent)]
    Bag(#[from] trav_rosbag::BagError),
}
