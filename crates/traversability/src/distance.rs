//! Distances between latent vectors, computed one fixed way everywhere, so that an
//! incremental update and a full recompute agree to the bit.

/// Squared Euclidean distance: eight partial sums in a fixed order, then a fixed
/// reduction (vectorises well and never depends on batch shapes).
#[inline]
pub fn dist2(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            let d = x[k] - y[k];
            acc[k] += d * d;
        }
    }
    for (k, (x, y)) in ra.iter().zip(rb).enumerate() {
        let d = x - y;
        acc[k] += d * d;
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
}

/// The subcluster centres a layer was computed against (f32, row-major).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Centres {
    pub dim: usize,
    pub data: Vec<f32>,
}

impl Centres {
    pub fn from_f64(dim: usize, centres: &[f64]) -> Self {
        Centres {
            dim,
            data: centres.iter().map(|&v| v as f32).collect(),
        }
    }

    pub fn len(&self) -> usize {
        self.data.len().checked_div(self.dim).unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn get(&self, i: usize) -> &[f32] {
        &self.data[i * self.dim..(i + 1) * self.dim]
    }

    /// The nearest of `candidates` (indices into self) to `v`: (squared distance,
    /// index), the first one on ties; `None` when there are no candidates.
    pub fn nearest_among(
        &self,
        v: &[f32],
        candidates: impl Iterator<Item = usize>,
    ) -> Option<(f32, usize)> {
        let mut best: Option<(f32, usize)> = None;
        for i in candidates {
            let d = dist2(v, self.get(i));
            if best.is_none_or(|(b, _)| d < b) {
                best = Some((d, i));
            }
        }
        best
    }
}
