//! Clustering features (n, linear sum, squared sum) and their arithmetic.
//!
//! The operations follow scikit-learn's `_CFSubcluster` step by step, including the
//! order of floating-point operations (a merge multiplies by `1/n`, an update divides
//! by `n`), so that decisions on the threshold fall the same way.

use serde::{Deserialize, Serialize};

#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    // Four lanes: fast, and deterministic for a given length.
    let mut acc = [0.0f64; 4];
    let chunks = a.len() / 4 * 4;
    for (x, y) in a[..chunks].chunks_exact(4).zip(b[..chunks].chunks_exact(4)) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in a[chunks..].iter().zip(&b[chunks..]) {
        s += x * y;
    }
    s
}

/// A clustering feature: what BIRCH keeps of the samples of a subcluster.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClusteringFeature {
    /// Number of samples.
    pub n: u64,
    /// Sum of the samples.
    pub linear_sum: Vec<f64>,
    /// Sum of the samples' squared norms.
    pub squared_sum: f64,
    /// `linear_sum / n`, as last computed (kept, not derived, to stay bit-exact).
    pub centroid: Vec<f64>,
    /// `‖centroid‖²`.
    pub sq_norm: f64,
}

impl ClusteringFeature {
    /// The feature of one sample.
    pub fn from_sample(sample: &[f64]) -> Self {
        let sq = dot(sample, sample);
        Self {
            n: 1,
            linear_sum: sample.to_vec(),
            squared_sum: sq,
            centroid: sample.to_vec(),
            sq_norm: sq,
        }
    }

    pub(crate) fn empty(dim: usize) -> Self {
        Self {
            n: 0,
            linear_sum: vec![0.0; dim],
            squared_sum: 0.0,
            centroid: vec![0.0; dim],
            sq_norm: 0.0,
        }
    }

    /// Adds another feature unconditionally (CF additivity).
    pub(crate) fn update(&mut self, other: &ClusteringFeature) {
        self.n += other.n;
        for (a, b) in self.linear_sum.iter_mut().zip(&other.linear_sum) {
            *a += b;
        }
        self.squared_sum += other.squared_sum;
        let n = self.n as f64;
        for (c, l) in self.centroid.iter_mut().zip(&self.linear_sum) {
            *c = l / n;
        }
        self.sq_norm = dot(&self.centroid, &self.centroid);
    }

    /// Absorbs `other` if the merged subcluster's radius stays within `threshold`.
    pub(crate) fn try_merge(&mut self, other: &ClusteringFeature, threshold: f64) -> bool {
        let new_ss = self.squared_sum + other.squared_sum;
        let new_n = self.n + other.n;
        let inv = 1.0 / new_n as f64;
        let new_ls: Vec<f64> = self
            .linear_sum
            .iter()
            .zip(&other.linear_sum)
            .map(|(a, b)| a + b)
            .collect();
        let new_centroid: Vec<f64> = new_ls.iter().map(|l| inv * l).collect();
        let new_sq_norm = dot(&new_centroid, &new_centroid);
        let sq_radius = new_ss / new_n as f64 - new_sq_norm;
        if sq_radius <= threshold * threshold {
            self.n = new_n;
            self.linear_sum = new_ls;
            self.squared_sum = new_ss;
            self.centroid = new_centroid;
            self.sq_norm = new_sq_norm;
            true
        } else {
            false
        }
    }

    /// Root-mean-square distance of the samples to the centroid.
    pub fn radius(&self) -> f64 {
        (self.squared_sum / self.n as f64 - self.sq_norm)
            .max(0.0)
            .sqrt()
    }
}
