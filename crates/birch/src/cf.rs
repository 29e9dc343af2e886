//! Clustering features (n, linear sum, squared sum) and their arithmetic.
//!
//! The operations follow scikit-learn's `_CFSubcluster` step by step, including the
//! order of floating-point operations (a merge multiplies by `1/n`, an update divides
//! by `n`), so that decisions on the threshold fall the same way.

use serde::{Deserialize, Serialize};

/// `Σ term(aₖ, bₖ)` over the shorter slice's length, summed in four interleaved
/// lanes (`k ≡ 0, 1, 2, 3 mod 4`, then `(l₀ + l₁) + (l₂ + l₃)`, then the remainder in
/// order): fast, and the same rounding for a given length however the terms are
/// produced. Over chunks of the slices rather than indices, so that it compiles to
/// vector additions: indexed, [`try_merge`](ClusteringFeature::try_merge)'s sum
/// checked two bounds per value, one value at a time (≈ 8 % of an insertion where
/// most samples merge).
#[inline(always)]
pub(crate) fn sum4(a: &[f64], b: &[f64], term: impl Fn(f64, f64) -> f64) -> f64 {
    let len = a.len().min(b.len());
    let (a, b) = (a[..len].chunks_exact(4), b[..len].chunks_exact(4));
    let (rest_a, rest_b) = (a.remainder(), b.remainder());
    let mut acc = [0.0f64; 4];
    for (x, y) in a.zip(b) {
        for lane in 0..4 {
            acc[lane] += term(x[lane], y[lane]);
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (&x, &y) in rest_a.iter().zip(rest_b) {
        s += term(x, y);
    }
    s
}

#[inline(always)]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    sum4(a, b, |x, y| x * y)
}

/// A clustering feature: what BIRCH keeps of the samples of a subcluster.
///
/// Serialised as the five fields `n, linear_sum, squared_sum, centroid, sq_norm`
/// (the centroid always written out in full, whatever it is held as).
#[derive(Clone, Deserialize)]
#[serde(from = "Wire<Vec<f64>, Vec<f64>>")]
pub struct ClusteringFeature {
    /// Number of samples.
    pub n: u64,
    /// Sum of the samples.
    pub linear_sum: Vec<f64>,
    /// Sum of the samples' squared norms.
    pub squared_sum: f64,
    /// `linear_sum / n`, as last computed (kept, not derived, to stay bit-exact) —
    /// or empty where that is `linear_sum` bit for bit (one sample: `x / 1 = x`).
    /// At small thresholds most subclusters hold one sample: not holding a copy
    /// spares each an allocation and `8·dim` bytes of a tree that no longer fits
    /// in cache. Read it through [`centroid`](Self::centroid).
    pub(crate) centroid: Vec<f64>,
    /// `‖centroid‖²`.
    pub sq_norm: f64,
}

/// The serialised form: every field in full.
#[derive(Serialize, Deserialize)]
struct Wire<L, C> {
    n: u64,
    linear_sum: L,
    squared_sum: f64,
    centroid: C,
    sq_norm: f64,
}

impl Serialize for ClusteringFeature {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        Wire {
            n: self.n,
            linear_sum: self.linear_sum.as_slice(),
            squared_sum: self.squared_sum,
            centroid: self.centroid(),
            sq_norm: self.sq_norm,
        }
        .serialize(serializer)
    }
}

impl From<Wire<Vec<f64>, Vec<f64>>> for ClusteringFeature {
    fn from(w: Wire<Vec<f64>, Vec<f64>>) -> Self {
        let mut cf = Self {
            n: w.n,
            linear_sum: w.linear_sum,
            squared_sum: w.squared_sum,
            centroid: w.centroid,
            sq_norm: w.sq_norm,
        };
        let same = |a: &[f64], b: &[f64]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
        };
        if same(&cf.centroid, &cf.linear_sum) {
            cf.centroid = Vec::new();
        }
        cf
    }
}

/// The centroid shown in full, however it is held.
impl std::fmt::Debug for ClusteringFeature {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClusteringFeature")
            .field("n", &self.n)
            .field("linear_sum", &self.linear_sum)
            .field("squared_sum", &self.squared_sum)
            .field("centroid", &self.centroid())
            .field("sq_norm", &self.sq_norm)
            .finish()
    }
}

/// Equal features have the same fields bit for bit, however their centroids are held.
impl PartialEq for ClusteringFeature {
    fn eq(&self, other: &Self) -> bool {
        self.n == other.n
            && self.linear_sum == other.linear_sum
            && self.squared_sum == other.squared_sum
            && self.centroid() == other.centroid()
            && self.sq_norm == other.sq_norm
    }
}

impl ClusteringFeature {
    pub(crate) fn empty(dim: usize) -> Self {
        Self {
            n: 0,
            linear_sum: vec![0.0; dim],
            squared_sum: 0.0,
            centroid: Vec::new(),
            sq_norm: 0.0,
        }
    }

    /// `linear_sum / n`, as last computed.
    #[inline(always)]
    pub fn centroid(&self) -> &[f64] {
        match self.centroid.is_empty() {
            true => &self.linear_sum,
            false => &self.centroid,
        }
    }

    /// Adds another feature unconditionally (CF additivity).
    #[inline(always)]
    pub(crate) fn update(&mut self, other: &ClusteringFeature) {
        self.accumulate(other);
        self.refresh_centroid();
    }

    /// Adds another feature's count and sums, leaving the centroid stale until
    /// [`refresh_centroid`](Self::refresh_centroid): a run of updates whose
    /// intermediate centroids nobody reads ends with the same bits as updating each time.
    #[inline(always)]
    pub(crate) fn accumulate(&mut self, other: &ClusteringFeature) {
        self.n += other.n;
        for (a, b) in self.linear_sum.iter_mut().zip(&other.linear_sum) {
            *a += b;
        }
        self.squared_sum += other.squared_sum;
    }

    /// `centroid = linear_sum / n` and its squared norm, as scikit-learn's `update`.
    #[inline(always)]
    pub(crate) fn refresh_centroid(&mut self) {
        let n = self.n as f64;
        self.centroid.resize(self.linear_sum.len(), 0.0);
        for (c, l) in self.centroid.iter_mut().zip(&self.linear_sum) {
            *c = l / n;
        }
        self.sq_norm = dot(&self.centroid, &self.centroid);
    }

    /// Absorbs `other` if the merged subcluster's radius stays within `threshold`.
    ///
    /// The candidate centroid `(1/n)·(ls₁ + ls₂)` and its squared norm are computed
    /// on the fly, with the same rounding as materialising them would give, so a
    /// refused merge allocates nothing.
    #[inline(always)]
    pub(crate) fn try_merge(&mut self, other: &ClusteringFeature, threshold: f64) -> bool {
        let new_ss = self.squared_sum + other.squared_sum;
        let new_n = self.n + other.n;
        let inv = 1.0 / new_n as f64;
        let (a, b) = (&self.linear_sum, &other.linear_sum);
        let new_sq_norm = sum4(a, b, |x, y| {
            let c = inv * (x + y);
            c * c
        });
        let sq_radius = new_ss / new_n as f64 - new_sq_norm;
        if sq_radius > threshold * threshold {
            return false;
        }
        // Zipped slices, not indices: the indexed loop reloaded both vectors' pointers
        // and checked bounds at every dimension (the stores might have moved them, for
        // all the compiler knew), one dimension at a time.
        self.centroid.resize(a.len(), 0.0);
        let sums = self.linear_sum.iter_mut().zip(&other.linear_sum);
        for ((l, &o), c) in sums.zip(self.centroid.iter_mut()) {
            *l += o;
            *c = inv * *l;
        }
        self.n = new_n;
        self.squared_sum = new_ss;
        self.sq_norm = new_sq_norm;
        true
    }

    /// A copy of this feature whose linear sum is copied into `sums` (a buffer of the
    /// caller's, whatever it held).
    #[inline(always)]
    pub(crate) fn copy_into(&self, mut sums: Vec<f64>) -> Self {
        sums.clear();
        sums.extend_from_slice(&self.linear_sum);
        Self {
            n: self.n,
            linear_sum: sums,
            squared_sum: self.squared_sum,
            centroid: self.centroid.clone(),
            sq_norm: self.sq_norm,
        }
    }

    /// Makes this feature the one of a single sample, reusing its buffers.
    #[inline(always)]
    pub(crate) fn set_sample(&mut self, sample: &[f32]) {
        self.linear_sum.clear();
        self.linear_sum.extend(sample.iter().map(|&v| f64::from(v)));
        self.centroid.clear();
        self.n = 1;
        self.squared_sum = dot(&self.linear_sum, &self.linear_sum);
        self.sq_norm = self.squared_sum;
    }

    /// Root-mean-square distance of the samples to the centroid.
    pub fn radius(&self) -> f64 {
        (self.squared_sum / self.n as f64 - self.sq_norm)
            .max(0.0)
            .sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_singleton_reads_its_sums_as_its_centroid_and_is_saved_in_full() {
        let mut a = ClusteringFeature::empty(3);
        a.set_sample(&[1.0, 2.0, 3.0]);
        assert!(a.centroid.is_empty(), "no copy held");
        assert_eq!(a.centroid(), &[1.0, 2.0, 3.0]);
        let mut b = ClusteringFeature::empty(3);
        b.set_sample(&[3.0, 2.0, 1.0]);
        let bytes = postcard::to_stdvec(&b).unwrap();
        let full = Wire {
            n: 1,
            linear_sum: b.linear_sum.clone(),
            squared_sum: b.squared_sum,
            centroid: b.linear_sum.clone(),
            sq_norm: b.sq_norm,
        };
        assert_eq!(bytes, postcard::to_stdvec(&full).unwrap());
        let back: ClusteringFeature = postcard::from_bytes(&bytes).unwrap();
        assert_eq!(back, b);
        assert!(back.centroid.is_empty(), "loaded as held before");
        assert!(format!("{b:?}").contains("centroid: [3.0, 2.0, 1.0]"));
        assert!(a.try_merge(&b, 10.0));
        assert_eq!((a.n, a.centroid()), (2, &[2.0, 2.0, 2.0][..]));
        assert_eq!(
            a.centroid.len(),
            3,
            "a merged subcluster holds its centroid"
        );
    }
}
