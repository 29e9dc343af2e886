//! Distances between latent vectors, computed one fixed way everywhere, so that an
//! incremental update and a full recompute agree to the bit.
//!
//! The one definition: `Σ_d (a_d − b_d)²` summed in dimension order from 0. The
//! search against every subcluster computes the same sums sixty-four subclusters at
//! a time (one vector lane each, centres stored dimension-major), so each lane does
//! exactly the scalar operations of [`dist2`] and gives its bits.

/// Centres per step of the batched search: four AVX-512 registers of `f32`, so four
/// independent sums are in flight (one would wait on its own additions).
const LANES: usize = 64;

/// Squared Euclidean distance, summed in dimension order.
#[inline]
pub fn dist2(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = 0.0f32;
    for (x, y) in a.iter().zip(b) {
        let d = x - y;
        acc += d * d;
    }
    acc
}

/// The subcluster centres a layer was computed against (f32), row-major for single
/// lookups and dimension-major in groups of [`LANES`] for the full search.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Centres {
    pub dim: usize,
    pub data: Vec<f32>,
    /// `[group][d][lane]`: centre `group · LANES + lane`, dimension `d`; lanes past
    /// the last centre hold 0 and are never read back.
    by_dim: Vec<f32>,
}

impl Centres {
    pub fn from_f64(dim: usize, centres: &[f64]) -> Self {
        let data: Vec<f32> = centres.iter().map(|&v| v as f32).collect();
        let n = data.len().checked_div(dim).unwrap_or(0);
        let groups = n.div_ceil(LANES);
        let mut by_dim = vec![0.0f32; groups * dim * LANES];
        for i in 0..n {
            let (g, lane) = (i / LANES, i % LANES);
            for d in 0..dim {
                by_dim[(g * dim + d) * LANES + lane] = data[i * dim + d];
            }
        }
        Centres { dim, data, by_dim }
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

    /// The nearest of every centre: `nearest_among(v, 0..len())`, same bits, sixty-four
    /// centres per step.
    pub fn nearest(&self, v: &[f32]) -> Option<(f32, usize)> {
        #[cfg(target_arch = "x86_64")]
        {
            if avx512() {
                // SAFETY: the CPU reported AVX-512 F.
                return unsafe { self.nearest_avx512(v) };
            }
        }
        self.nearest_body(v)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn nearest_avx512(&self, v: &[f32]) -> Option<(f32, usize)> {
        self.nearest_body(v)
    }

    #[inline(always)]
    fn nearest_body(&self, v: &[f32]) -> Option<(f32, usize)> {
        let (n, dim) = (self.len(), self.dim);
        let mut best: Option<(f32, usize)> = None;
        for (g, group) in self.by_dim.chunks_exact(dim * LANES).enumerate() {
            let mut acc = [0.0f32; LANES];
            for (d, centre_d) in group.chunks_exact(LANES).enumerate() {
                let x = v[d];
                for (a, &c) in acc.iter_mut().zip(centre_d) {
                    let t = x - c;
                    *a += t * t;
                }
            }
            for (lane, &d) in acc.iter().enumerate().take(n - g * LANES) {
                if best.is_none_or(|(b, _)| d < b) {
                    best = Some((d, g * LANES + lane));
                }
            }
        }
        best
    }
}

#[cfg(target_arch = "x86_64")]
fn avx512() -> bool {
    static YES: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *YES.get_or_init(|| std::arch::is_x86_feature_detected!("avx512f"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The batched search gives the scalar search's distance bits and index, ties
    /// included, for counts around the lane width.
    #[test]
    fn batched_search_equals_the_scalar_definition() {
        let mut seed = 1u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            ((seed >> 40) as f64 / (1u64 << 24) as f64) * 4.0 - 2.0
        };
        for n in [0usize, 1, 15, 16, 17, 40] {
            let dim = 32;
            let mut raw: Vec<f64> = (0..n * dim).map(|_| next()).collect();
            if n > 3 {
                let (a, b) = raw.split_at_mut(3 * dim);
                b[..dim].copy_from_slice(&a[..dim]); // centre 3 duplicates centre 0
            }
            let c = Centres::from_f64(dim, &raw);
            for _ in 0..50 {
                let v: Vec<f32> = (0..dim).map(|_| next() as f32).collect();
                let want = c.nearest_among(&v, 0..n);
                let got = c.nearest(&v);
                assert_eq!(
                    want.map(|w| (w.0.to_bits(), w.1)),
                    got.map(|g| (g.0.to_bits(), g.1))
                );
            }
        }
    }
}
