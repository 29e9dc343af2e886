//! The public model: parameters, insertion, the memory bound, merging, queries.

use std::sync::OnceLock;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::cf::ClusteringFeature;
use crate::error::BirchError;
use crate::search::Centres;
use crate::tree::CfTree;

/// BIRCH parameters, with scikit-learn's meaning and defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BirchParams {
    /// A sample joins its closest subcluster if the merged subcluster's radius stays
    /// within this (scikit-learn default 0.5).
    pub threshold: f64,
    /// Most entries per node; a node with more is split around its farthest pair
    /// (scikit-learn default 50).
    pub branching_factor: usize,
    /// Bound on the number of subclusters (`None`: unbounded). See [`Birch::insert`].
    pub max_subclusters: Option<usize>,
    /// Factor by which the threshold grows on each rebuild forced by `max_subclusters`.
    pub threshold_growth: f64,
}

impl Default for BirchParams {
    fn default() -> Self {
        Self {
            threshold: 0.5,
            branching_factor: 50,
            max_subclusters: None,
            threshold_growth: 1.25,
        }
    }
}

/// The largest branching factor accepted. Every node reserves room for this many
/// entries and their f32 rows, so a larger one (or a corrupt file's) would ask for
/// memory by the gigabyte per node; scikit-learn's default is 50.
pub const MAX_BRANCHING_FACTOR: usize = 65_536;

impl BirchParams {
    pub fn validate(&self) -> Result<(), BirchError> {
        let bad = |s: String| Err(BirchError::InvalidParameter(s));
        if !(self.threshold.is_finite() && self.threshold > 0.0) {
            return bad(format!(
                "threshold must be positive and finite, got {}",
                self.threshold
            ));
        }
        if !(2..=MAX_BRANCHING_FACTOR).contains(&self.branching_factor) {
            return bad(format!(
                "branching_factor must be between 2 and {MAX_BRANCHING_FACTOR}, got {}",
                self.branching_factor
            ));
        }
        if self.max_subclusters == Some(0) {
            return bad("max_subclusters must be at least 1".into());
        }
        if !(self.threshold_growth.is_finite() && self.threshold_growth > 1.0) {
            return bad(format!(
                "threshold_growth must be > 1, got {}",
                self.threshold_growth
            ));
        }
        Ok(())
    }
}

/// A BIRCH model over `dim`-dimensional vectors.
///
/// Subclusters are numbered in scikit-learn's `subcluster_centers_` order (leaves in
/// chain order); [`nearest`](Self::nearest) returns that number, as `predict` does with
/// `n_clusters=None`. Numbers change when the tree changes.
#[derive(Debug, Clone)]
pub struct Birch {
    pub(crate) tree: CfTree,
    pub(crate) params: BirchParams,
    pub(crate) samples_seen: u64,
    pub(crate) rebuilds: u32,
    search: OnceLock<Centres>,
}

impl PartialEq for Birch {
    fn eq(&self, other: &Self) -> bool {
        self.tree == other.tree
            && self.params == other.params
            && self.samples_seen == other.samples_seen
            && self.rebuilds == other.rebuilds
    }
}

fn check_vector(v: &[f32], dim: usize) -> Result<(), BirchError> {
    if v.len() != dim {
        return Err(BirchError::WrongDimension {
            expected: dim,
            got: v.len(),
        });
    }
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(BirchError::NonFinite {
            index,
            value: v[index],
        }),
        None => Ok(()),
    }
}

/// Whether every value is finite, in one vector pass (the first bad value's place is
/// found by [`check_vector`] only when there is one): checking 60 000 queries element
/// by element, with an early exit, took ≈ 8 % of a batched search at 1 000 centres.
/// Batches of samples and of queries are both checked this way.
fn all_finite(values: &[f32]) -> bool {
    // Finite ⇔ the exponent bits are not all ones ⇔ |bits| < bits of +∞.
    let largest = values
        .iter()
        .fold(0u32, |m, x| m.max(x.to_bits() & 0x7fff_ffff));
    largest < f32::INFINITY.to_bits()
}

impl Birch {
    pub fn new(dim: usize, params: BirchParams) -> Result<Self, BirchError> {
        params.validate()?;
        if dim == 0 {
            return Err(BirchError::InvalidParameter(
                "dimension must be at least 1".into(),
            ));
        }
        Ok(Self::from_parts(
            CfTree::new(dim, params.threshold, params.branching_factor),
            params,
            0,
            0,
        ))
    }

    pub(crate) fn from_parts(
        tree: CfTree,
        params: BirchParams,
        samples_seen: u64,
        rebuilds: u32,
    ) -> Self {
        Self {
            tree,
            params,
            samples_seen,
            rebuilds,
            search: OnceLock::new(),
        }
    }

    pub fn dim(&self) -> usize {
        self.tree.dim
    }

    pub fn params(&self) -> &BirchParams {
        &self.params
    }

    /// The threshold in force: the configured one, grown by each forced rebuild.
    pub fn threshold(&self) -> f64 {
        self.tree.threshold
    }

    /// Rebuilds forced by `max_subclusters` so far.
    pub fn rebuilds(&self) -> u32 {
        self.rebuilds
    }

    /// Number of subclusters.
    pub fn len(&self) -> usize {
        self.tree.subclusters
    }

    pub fn is_empty(&self) -> bool {
        self.tree.subclusters == 0
    }

    /// Samples inserted (directly or through merges).
    pub fn samples_seen(&self) -> u64 {
        self.samples_seen
    }

    /// The subclusters' clustering features, in subcluster order.
    pub fn subclusters(&self) -> impl Iterator<Item = &ClusteringFeature> + '_ {
        self.tree.subclusters()
    }

    /// Centres, row-major (`len() × dim()`), as scikit-learn's `subcluster_centers_`.
    pub fn centers(&self) -> Vec<f64> {
        self.subclusters()
            .flat_map(|cf| cf.centroid().iter().copied())
            .collect()
    }

    /// Samples per subcluster.
    pub fn sizes(&self) -> Vec<u64> {
        self.subclusters().map(|cf| cf.n).collect()
    }

    fn changed(&mut self) {
        self.search = OnceLock::new();
    }

    /// Inserts one sample.
    ///
    /// When `max_subclusters` is set and exceeded, the tree is rebuilt from its own
    /// subclusters (inserted as clustering features, so no sample is lost) with the
    /// threshold multiplied by `threshold_growth`, until the bound holds — the remedy
    /// of the BIRCH paper (Zhang et al., 1996, §5.1) for running out of memory.
    pub fn insert(&mut self, sample: &[f32]) -> Result<(), BirchError> {
        check_vector(sample, self.dim())?;
        self.insert_sample(sample);
        Ok(())
    }

    /// Inserts samples stored row-major (`n × dim`). All rows are checked before any is
    /// inserted, so a bad row leaves the model untouched.
    pub fn insert_batch(&mut self, samples: &[f32]) -> Result<(), BirchError> {
        let dim = self.dim();
        if !samples.len().is_multiple_of(dim) {
            return Err(BirchError::WrongDimension {
                expected: dim,
                got: samples.len() % dim,
            });
        }
        if !all_finite(samples) {
            for row in samples.chunks_exact(dim) {
                check_vector(row, dim)?;
            }
        }
        // The sample after next is asked for while this one is inserted: at threshold
        // 0.5 reading each sample cold was ≈ 4 % of an insertion.
        let rows = samples.chunks_exact(dim);
        for (row, ahead) in rows.clone().zip(rows.skip(2).map(Some).chain([None, None])) {
            if let Some(ahead) = ahead {
                crate::simd::prefetch_slice(ahead);
            }
            self.insert_sample(row);
        }
        Ok(())
    }

    fn insert_sample(&mut self, sample: &[f32]) {
        self.tree.insert_sample(sample);
        self.samples_seen += 1;
        self.changed();
        self.enforce_bound();
    }

    fn enforce_bound(&mut self) {
        let Some(max) = self.params.max_subclusters else {
            return;
        };
        while self.tree.subclusters > max {
            let old: Vec<ClusteringFeature> = self.tree.subclusters().cloned().collect();
            let threshold = self.tree.threshold * self.params.threshold_growth;
            self.tree = CfTree::new(self.dim(), threshold, self.params.branching_factor);
            for cf in &old {
                self.tree.insert(cf);
            }
            self.rebuilds += 1;
        }
    }

    /// Absorbs another model's subclusters as clustering features (CF additivity): the
    /// result holds every sample of both. Each of `other`'s subclusters joins its
    /// closest subcluster here if the merged radius stays within this model's threshold,
    /// and becomes a new subcluster otherwise.
    pub fn merge(&mut self, other: &Birch) -> Result<(), BirchError> {
        if other.dim() != self.dim() {
            return Err(BirchError::WrongDimension {
                expected: self.dim(),
                got: other.dim(),
            });
        }
        let incoming: Vec<ClusteringFeature> = other.subclusters().cloned().collect();
        for cf in &incoming {
            self.tree.insert(cf);
            self.samples_seen += cf.n;
        }
        self.changed();
        self.enforce_bound();
        Ok(())
    }

    /// The search over the current centres (built on first use after a change): the
    /// one the traversability layer uses too.
    pub fn centres(&self) -> &Centres {
        self.search
            .get_or_init(|| Centres::from_f64(self.dim(), &self.centers()))
    }

    /// The nearest subcluster to `query`: its number and Euclidean distance (exact, as
    /// an f64 search gives it, rounded to f32). `Ok(None)` when the model is empty.
    pub fn nearest(&self, query: &[f32]) -> Result<Option<(usize, f32)>, BirchError> {
        check_vector(query, self.dim())?;
        if self.is_empty() {
            return Ok(None);
        }
        let mut found = [(0.0, 0)];
        self.centres().nearest_exact_batch(query, &mut found);
        Ok(found.first().map(|&(d2, i)| (i, d2.sqrt() as f32)))
    }

    /// [`nearest`](Self::nearest) for many queries stored row-major, on all cores.
    /// Returns one `(subcluster, distance)` per query; empty model → `Ok(vec![])`
    /// only if there are no queries, otherwise an error.
    pub fn nearest_batch(&self, queries: &[f32]) -> Result<Vec<(u32, f32)>, BirchError> {
        self.search_batch(queries, |(d2, i)| (i as u32, d2.sqrt() as f32))
    }

    /// The nearest subcluster of each query (row-major), as scikit-learn's
    /// `Birch.predict` with `n_clusters=None` labels them: the indices of
    /// [`nearest_batch`](Self::nearest_batch).
    pub fn predict(&self, queries: &[f32]) -> Result<Vec<u32>, BirchError> {
        self.search_batch(queries, |(_, i)| i as u32)
    }

    /// The batched search of [`nearest_batch`](Self::nearest_batch) and
    /// [`predict`](Self::predict): each answer `(squared distance, index)` through
    /// `answer`.
    fn search_batch<T: Copy + Default + Send>(
        &self,
        queries: &[f32],
        answer: impl Fn((f64, usize)) -> T + Sync,
    ) -> Result<Vec<T>, BirchError> {
        let dim = self.dim();
        if !queries.len().is_multiple_of(dim) {
            return Err(BirchError::WrongDimension {
                expected: dim,
                got: queries.len() % dim,
            });
        }
        let n = queries.len() / dim;
        if n == 0 {
            return Ok(Vec::new());
        }
        if self.is_empty() {
            return Err(BirchError::InvalidParameter(
                "nearest search on a model with no subclusters".into(),
            ));
        }
        for q in queries.chunks_exact(dim) {
            check_vector(q, dim)?;
        }
        let centres = self.centres();
        let mut out = vec![T::default(); n];
        out.par_chunks_mut(256)
            .zip(queries.par_chunks(256 * dim))
            .for_each_init(Vec::new, |found, (out, qs)| {
                found.resize(out.len(), (0.0, 0));
                centres.nearest_exact_batch(qs, found);
                for (o, &f) in out.iter_mut().zip(found.iter()) {
                    *o = answer(f);
                }
            });
        Ok(out)
    }
}
