//! The one nearest-subcluster search: of the traversability layer (f32, bit-defined,
//! so that an incremental update and a full recompute agree to the bit) and of
//! [`Birch::predict`](crate::Birch::predict) (exact, as an exhaustive f64 search).
//!
//! The f32 definition: `Σ_d (a_d − b_d)²` summed in dimension order from 0. The
//! search against every centre computes the same sums sixty-four centres at a time
//! (one vector lane each, centres stored dimension-major), so each lane does exactly
//! the scalar operations of [`dist2`] and gives its bits. Why one flat scan: the
//! models a robot learns hold a few hundred subclusters, where any index costs more
//! to consult than the scan it saves.
//!
//! The exact search runs the f32 scan, then re-scores in f64 every centre whose f32
//! distance lies within a rigorous rounding bound of the best (see [`f32_error`]);
//! ties go to the lowest index. Its answer is the exhaustive f64 search's.

/// Centres per step of the batched search: four AVX-512 registers of `f32`, so four
/// independent sums are in flight (one would wait on its own additions).
use std::cell::Cell;

const LANES: usize = 64;

/// Queries per pass of the batched exact search.
pub const TILE: usize = 4;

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

/// Squared Euclidean distance of an f32 query to an f64 centre, in f64.
#[inline]
fn dist2_exact(q: &[f32], c: &[f64]) -> f64 {
    q.iter()
        .zip(c)
        .map(|(&x, &y)| {
            let d = x as f64 - y;
            d * d
        })
        .sum()
}

/// The subcluster centres (rounded to f32), row-major for single lookups and
/// dimension-major in groups of [`LANES`] for the full search, with the f64 centres
/// the exact search re-scores against.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Centres {
    pub dim: usize,
    pub data: Vec<f32>,
    /// `[group][d][lane]`: centre `group · LANES + lane`, dimension `d`; lanes past
    /// the last centre hold 0 and are never read back.
    by_dim: Vec<f32>,
    exact: Vec<f64>,
    /// The largest ‖centre‖ (f64), for the rounding bound.
    max_norm: f64,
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
        let max_norm = centres
            .chunks_exact(dim.max(1))
            .map(|c| c.iter().map(|v| v * v).sum::<f64>().sqrt())
            .fold(0.0, f64::max);
        Centres {
            dim,
            data,
            by_dim,
            exact: centres.to_vec(),
            max_norm,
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

    /// The nearest of every centre: `nearest_among(v, 0..len())`, same bits, sixty-four
    /// centres per step.
    pub fn nearest(&self, v: &[f32]) -> Option<(f32, usize)> {
        let mut best: Option<(f32, usize)> = None;
        self.scan(v, &mut |d, i| {
            if best.is_none_or(|(b, _)| d < b) {
                best = Some((d, i));
            }
        });
        best
    }

    /// The nearest centre to each query of `queries` (row-major) as an exhaustive f64
    /// search finds it: (squared distance in f64, index), the lowest index on ties;
    /// `out` holds one entry per query (left as it is when there are no centres).
    /// [`TILE`] queries at a time: each pass over the centres scores them all, so the
    /// centres are read from memory once per tile rather than once per query.
    pub fn nearest_exact_batch(&self, queries: &[f32], out: &mut [(f64, usize)]) {
        let dim = self.dim;
        let mut candidates: Vec<Vec<(f32, usize)>> = vec![Vec::new(); TILE];
        // A whole tile, missing queries as zeros (scored, never reported), so that the
        // scan's loops have constant counts and its sums stay in registers.
        let mut tile = vec![0.0f32; TILE * dim];
        for (qs, out) in queries.chunks(TILE * dim).zip(out.chunks_mut(TILE)) {
            tile[..qs.len()].copy_from_slice(qs);
            tile[qs.len()..].fill(0.0);
            self.tile_exact(&tile, out, &mut candidates);
        }
    }

    fn tile_exact(
        &self,
        qs: &[f32],
        out: &mut [(f64, usize)],
        candidates: &mut [Vec<(f32, usize)>],
    ) {
        let (dim, t, c_max) = (self.dim, out.len(), self.max_norm);
        let q_norms: Vec<f64> = qs
            .chunks_exact(dim)
            .map(|q| q.iter().map(|&x| (x as f64).powi(2)).sum::<f64>().sqrt())
            .collect();
        // A centre can be the nearest only within twice the widest rounding bound of
        // the running best; the final bound is applied after the scan.
        let margin = |q: usize, d: f32| -> f64 { f32_error(dim, d as f64, c_max, q_norms[q]) };
        let mut best = [f32::INFINITY; TILE];
        // best[q] + twice its margin, recomputed only when the best moves (rarely);
        // the scan skips groups whose nearest lies beyond it (rounded up to f32).
        let mut within = [f64::INFINITY; TILE];
        let skip_above: [Cell<f32>; TILE] = std::array::from_fn(|_| Cell::new(f32::INFINITY));
        for c in candidates.iter_mut() {
            c.clear();
        }
        self.scan_tile(qs, &skip_above, &mut |q, d, i| {
            if d < best[q] {
                best[q] = d;
                within[q] = d as f64 + 2.0 * margin(q, d);
                skip_above[q].set((within[q] as f32).next_up());
            }
            if (d as f64) <= within[q] {
                candidates[q].push((d, i));
            }
        });
        for (q, o) in out.iter_mut().enumerate().take(t) {
            let limit = best[q] as f64 + 2.0 * margin(q, best[q]);
            let v = &qs[q * dim..(q + 1) * dim];
            let mut found: Option<(f64, usize)> = None;
            for &(d, i) in &candidates[q] {
                if d as f64 > limit {
                    continue;
                }
                let exact = dist2_exact(v, &self.exact[i * dim..(i + 1) * dim]);
                // Candidates come in index order: the first of equals stays.
                if found.is_none_or(|(b, _)| exact < b) {
                    found = Some((exact, i));
                }
            }
            if let Some(f) = found {
                *o = f;
            }
        }
    }

    /// Calls `found(query, d, i)` with every centre's f32 distance to each query of
    /// the tile, in index order per query.
    fn scan_tile<F: FnMut(usize, f32, usize)>(
        &self,
        qs: &[f32],
        skip_above: &[Cell<f32>; TILE],
        found: &mut F,
    ) {
        #[cfg(target_arch = "x86_64")]
        {
            if avx512() {
                // SAFETY: the CPU reported AVX-512 F, the only feature the function
                // is compiled for.
                unsafe { self.scan_tile_avx512(qs, skip_above, found) };
                return;
            }
        }
        self.scan_tile_body(qs, skip_above, found)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn scan_tile_avx512<F: FnMut(usize, f32, usize)>(
        &self,
        qs: &[f32],
        skip_above: &[Cell<f32>; TILE],
        found: &mut F,
    ) {
        self.scan_tile_body(qs, skip_above, found)
    }

    /// [`scan_body`](Self::scan_body) for a whole tile of [`TILE`] queries at once,
    /// the same operations per lane (so the same bits).
    #[inline(always)]
    fn scan_tile_body<F: FnMut(usize, f32, usize)>(
        &self,
        qs: &[f32],
        skip_above: &[Cell<f32>; TILE],
        found: &mut F,
    ) {
        let (n, dim) = (self.len(), self.dim);
        if n == 0 || qs.len() != TILE * dim {
            return;
        }
        for (g, group) in self.by_dim.chunks_exact(dim * LANES).enumerate() {
            let mut acc = [[0.0f32; LANES]; TILE];
            for (d, centre_d) in group.chunks_exact(LANES).enumerate() {
                let centre_d: &[f32; LANES] = centre_d.try_into().unwrap_or(&[0.0; LANES]);
                for (q, acc) in acc.iter_mut().enumerate() {
                    let x = qs[q * dim + d];
                    for (a, &c) in acc.iter_mut().zip(centre_d) {
                        let diff = x - c;
                        *a += diff * diff;
                    }
                }
            }
            let valid = (n - g * LANES).min(LANES);
            for (q, acc) in acc.iter().enumerate() {
                // Most groups hold no centre near enough: one vector minimum says so.
                if lane_min(acc, valid) > skip_above[q].get() {
                    continue;
                }
                for (lane, &d) in acc.iter().enumerate().take(valid) {
                    found(q, d, g * LANES + lane);
                }
            }
        }
    }

    /// Calls `found(d, i)` with every centre's f32 distance, in index order.
    fn scan<F: FnMut(f32, usize)>(&self, v: &[f32], found: &mut F) {
        #[cfg(target_arch = "x86_64")]
        {
            if avx512() {
                // SAFETY: the CPU reported AVX-512 F, the only feature the function
                // is compiled for.
                unsafe { self.scan_avx512(v, found) };
                return;
            }
        }
        self.scan_body(v, found)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn scan_avx512<F: FnMut(f32, usize)>(&self, v: &[f32], found: &mut F) {
        self.scan_body(v, found)
    }

    #[inline(always)]
    fn scan_body<F: FnMut(f32, usize)>(&self, v: &[f32], found: &mut F) {
        let (n, dim) = (self.len(), self.dim);
        if n == 0 {
            return;
        }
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
                found(d, g * LANES + lane);
            }
        }
    }
}

/// The smallest of the first `valid` lanes, sixteen lanes at a time (so that it
/// compiles to vector minima).
#[inline(always)]
fn lane_min(acc: &[f32; LANES], valid: usize) -> f32 {
    if valid < LANES {
        return acc[..valid].iter().copied().fold(f32::INFINITY, f32::min);
    }
    let mut m = [f32::INFINITY; 16];
    for chunk in acc.chunks_exact(16) {
        for (m, &d) in m.iter_mut().zip(chunk) {
            *m = if d < *m { d } else { *m };
        }
    }
    m.iter().copied().fold(f32::INFINITY, f32::min)
}

/// A bound on |D̂ − D|, D̂ the f32 distance of [`dist2`] between an f32 query and a
/// centre rounded to f32, D the exact distance to the f64 centre; `d32` is D̂, `c` the
/// centre's norm, `q` the query's. Each difference d_k is off by at most
/// u·(|c_k| + |d_k|) (the centre's rounding, then the subtraction's; u = 2⁻²⁴), so its
/// square by 2u·(|c_k||d_k| + d_k²) and the n-term sum by n·u·D more: in all
/// u·((n + 3)·D + 2‖c‖·√D) to first order. √D is bounded from D̂ and the differences'
/// error (2u·√n·(‖c‖ + ‖q‖) at most), and the whole taken twice, so that second-order
/// terms and cancellation (a query almost on a far centre) cannot break it.
fn f32_error(dim: usize, d32: f64, c: f64, q: f64) -> f64 {
    const U: f64 = 1.0 / (1u64 << 24) as f64;
    let n = dim as f64;
    let root = d32.sqrt() * (1.0 + 1e-6) + 2.0 * U * n.sqrt() * (c + q);
    2.0 * U * ((n + 3.0) * root * root + 2.0 * (c + q) * root) + f64::MIN_POSITIVE
}

#[cfg(target_arch = "x86_64")]
fn avx512() -> bool {
    static YES: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *YES.get_or_init(|| std::arch::is_x86_feature_detected!("avx512f"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
        ((*seed >> 40) as f64 / (1u64 << 24) as f64) * 4.0 - 2.0
    }

    /// The batched search gives the scalar search's distance bits and index, ties
    /// included, for counts around the lane width.
    #[test]
    fn batched_search_equals_the_scalar_definition() {
        let mut seed = 1u64;
        for n in [0usize, 1, 15, 16, 17, 40, 64, 65, 130] {
            let dim = 32;
            let mut raw: Vec<f64> = (0..n * dim).map(|_| random(&mut seed)).collect();
            if n > 3 {
                let (a, b) = raw.split_at_mut(3 * dim);
                b[..dim].copy_from_slice(&a[..dim]); // centre 3 duplicates centre 0
            }
            let c = Centres::from_f64(dim, &raw);
            for _ in 0..50 {
                let v: Vec<f32> = (0..dim).map(|_| random(&mut seed) as f32).collect();
                let want = c.nearest_among(&v, 0..n);
                let got = c.nearest(&v);
                assert_eq!(
                    want.map(|w| (w.0.to_bits(), w.1)),
                    got.map(|g| (g.0.to_bits(), g.1))
                );
            }
        }
    }

    /// The exact search answers as the exhaustive f64 search, on near-ties that f32
    /// cannot tell apart too.
    #[test]
    fn exact_search_equals_the_exhaustive_f64_search() {
        let mut seed = 7u64;
        let dim = 16;
        let (mut batch, mut wanted) = (Vec::new(), Vec::new());
        for n in [1usize, 3, 64, 100] {
            let mut raw: Vec<f64> = (0..n * dim).map(|_| 100.0 + random(&mut seed)).collect();
            // Centres 1 and 2: centre 0 moved by less than f32 can hold.
            if n > 2 {
                for d in 0..dim {
                    raw[dim + d] = raw[d] + 1e-9;
                    raw[2 * dim + d] = raw[d] - 1e-9 * (d as f64);
                }
            }
            let c = Centres::from_f64(dim, &raw);
            for k in 0..200 {
                let v: Vec<f32> = if k % 2 == 0 {
                    (0..dim).map(|d| raw[d] as f32).collect()
                } else {
                    (0..dim)
                        .map(|_| (100.0 + random(&mut seed)) as f32)
                        .collect()
                };
                let want = (0..n)
                    .map(|i| (dist2_exact(&v, &raw[i * dim..(i + 1) * dim]), i))
                    .fold(None, |b: Option<(f64, usize)>, (d, i)| {
                        if b.is_none_or(|(bd, _)| d < bd) {
                            Some((d, i))
                        } else {
                            b
                        }
                    });
                // One query alone (a tile of one and three zeros).
                let mut one = [(f64::NAN, usize::MAX)];
                c.nearest_exact_batch(&v, &mut one);
                assert_eq!(Some(one[0]), want, "n {n}, query {k}");
                batch.extend_from_slice(&v);
                wanted.push(want.unwrap_or((0.0, 0)));
            }
            // In tiles, the batch of those queries and a remainder: the same answers.
            let mut got = vec![(0.0, 0); wanted.len() - 1];
            c.nearest_exact_batch(&batch[..(wanted.len() - 1) * dim], &mut got);
            assert_eq!(got, wanted[..wanted.len() - 1], "n {n}");
            batch.clear();
            wanted.clear();
        }
    }
}
