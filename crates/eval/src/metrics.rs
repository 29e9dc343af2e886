//! Binary-classification scores over map cells, "traversable" being the positive class.
//!
//! Undefined ratios (a precision with nothing predicted traversable, a recall with
//! nothing truly traversable) are `None`, not 0 or 1: a report prints them as "–" rather
//! than inventing a score.

use serde::{Deserialize, Serialize};

/// Cell counts of one comparison.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Confusion {
    /// Predicted traversable, truly traversable.
    pub tp: u64,
    /// Predicted traversable, truly not: the error that wrecks robots.
    pub fp: u64,
    /// Predicted not, truly traversable.
    #[serde(rename = "fn")]
    pub fn_: u64,
    /// Predicted not, truly not.
    pub tn: u64,
}

impl Confusion {
    pub fn add(&mut self, predicted: bool, truth: bool) {
        match (predicted, truth) {
            (true, true) => self.tp += 1,
            (true, false) => self.fp += 1,
            (false, true) => self.fn_ += 1,
            (false, false) => self.tn += 1,
        }
    }

    pub fn total(&self) -> u64 {
        self.tp + self.fp + self.fn_ + self.tn
    }

    pub fn precision(&self) -> Option<f64> {
        ratio(self.tp, self.tp + self.fp)
    }

    pub fn recall(&self) -> Option<f64> {
        ratio(self.tp, self.tp + self.fn_)
    }

    /// F_β = (1 + β²)·P·R / (β²·P + R); β = 0.5 weighs precision more (the paper's
    /// metric). 0 when both P and R are 0.
    pub fn f_beta(&self, beta: f64) -> Option<f64> {
        let (p, r) = (self.precision()?, self.recall()?);
        let b2 = beta * beta;
        let den = b2 * p + r;
        Some(if den > 0.0 {
            (1.0 + b2) * p * r / den
        } else {
            0.0
        })
    }

    /// Intersection over union of the traversable class.
    pub fn iou(&self) -> Option<f64> {
        ratio(self.tp, self.tp + self.fp + self.fn_)
    }

    pub fn scores(&self) -> Scores {
        Scores {
            precision: self.precision(),
            recall: self.recall(),
            f05: self.f_beta(0.5),
            f1: self.f_beta(1.0),
            iou: self.iou(),
            cells: self.total(),
            confusion: *self,
        }
    }
}

fn ratio(num: u64, den: u64) -> Option<f64> {
    (den > 0).then(|| num as f64 / den as f64)
}

/// Every score of one comparison, with the counts it came from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    pub precision: Option<f64>,
    pub recall: Option<f64>,
    pub f05: Option<f64>,
    pub f1: Option<f64>,
    pub iou: Option<f64>,
    /// Cells observed in both the prediction and the ground truth.
    pub cells: u64,
    pub confusion: Confusion,
}
