//! Exact nearest-subcluster search: the hot loop of the traversability layer.
//!
//! Two ideas make it fast:
//! 1. **The CF-tree's leaves are a spatial index.** Each leaf holds up to
//!    `branching_factor` subclusters that BIRCH placed together; a ball (centre,
//!    radius) around each leaf bounds the distance from a query to every subcluster in
//!    it. A query scans the leaf with the nearest ball first, then only the leaves
//!    whose ball could still hold something nearer (branch and bound). On clustered
//!    data, as latent vectors of terrain are, most leaves are never opened.
//! 2. **A block kernel without horizontal sums.** Centres are stored in blocks of 16,
//!    dimension-major (`block[k][lane]`), so one broadcast-multiply-add per dimension
//!    scores 16 centres at once as `‖c‖² − 2·q·c` in f32. It is compiled for AVX-512,
//!    AVX2+FMA and plain x86-64/other targets and picked at run time.
//!
//! f32 scores only select candidates: every centre whose score is within a rigorous
//! rounding margin of the best is re-scored exactly in f64, and ties go to the lowest
//! index, so the answer equals an exhaustive f64 search.

use crate::cf::ClusteringFeature;

const LANES: usize = 16;

/// One block of up to 16 centres of one leaf.
#[derive(Debug, Clone)]
struct Block {
    /// Global index of lane 0; lanes past `len` are padding.
    first: usize,
    len: usize,
}

#[derive(Debug, Clone)]
struct Leaf {
    /// Range of blocks of this leaf.
    blocks: std::ops::Range<usize>,
    /// Ball around the leaf's centres (f32 copy for the bound).
    radius: f32,
}

/// The search structure over a model's subcluster centres, built once per model state.
#[derive(Debug, Clone)]
pub struct NearestIndex {
    dim: usize,
    len: usize,
    /// Per block: `dim × LANES` values, dimension-major.
    block_data: Vec<f32>,
    /// Per block: `‖c‖²` of each lane (+∞ for padding).
    block_norms: Vec<f32>,
    blocks: Vec<Block>,
    leaves: Vec<Leaf>,
    /// Leaf ball centres, in blocks of 16 leaves like the centres.
    ball_data: Vec<f32>,
    ball_norms: Vec<f32>,
    /// Ball radii, padded to whole blocks (+∞ for padding).
    ball_radii: Vec<f32>,
    /// Exact centres, row-major, for the f64 re-scoring.
    centers64: Vec<f64>,
    /// Largest ‖c‖² (sets the f32 rounding margin).
    max_sq_norm: f32,
}

/// Fills `data`/`norms` with one block of up to 16 vectors, dimension-major.
fn push_block<'a>(
    data: &mut Vec<f32>,
    norms: &mut Vec<f32>,
    dim: usize,
    vectors: impl Iterator<Item = &'a [f64]>,
) {
    let base = data.len();
    data.resize(base + dim * LANES, 0.0);
    let mut lane_norms = [f32::INFINITY; LANES];
    for (lane, v) in vectors.enumerate().take(LANES) {
        let mut sq = 0.0f32;
        for (k, &x) in v.iter().enumerate() {
            let x = x as f32;
            data[base + k * LANES + lane] = x;
            sq += x * x;
        }
        lane_norms[lane] = sq;
    }
    norms.extend_from_slice(&lane_norms);
}

impl NearestIndex {
    /// Builds the index from leaves given as lists of subclusters, in the model's order.
    pub(crate) fn build<'a>(
        dim: usize,
        leaves: impl Iterator<Item = Vec<&'a ClusteringFeature>>,
    ) -> Self {
        let mut index = NearestIndex {
            dim,
            len: 0,
            block_data: Vec::new(),
            block_norms: Vec::new(),
            blocks: Vec::new(),
            leaves: Vec::new(),
            ball_data: Vec::new(),
            ball_norms: Vec::new(),
            ball_radii: Vec::new(),
            centers64: Vec::new(),
            max_sq_norm: 0.0,
        };
        let mut ball_centers: Vec<Vec<f64>> = Vec::new();
        for leaf in leaves {
            if leaf.is_empty() {
                continue;
            }
            let first_block = index.blocks.len();
            for chunk in leaf.chunks(LANES) {
                index.blocks.push(Block {
                    first: index.len,
                    len: chunk.len(),
                });
                push_block(
                    &mut index.block_data,
                    &mut index.block_norms,
                    dim,
                    chunk.iter().map(|cf| cf.centroid.as_slice()),
                );
                for cf in chunk {
                    index.centers64.extend_from_slice(&cf.centroid);
                    index.max_sq_norm = index.max_sq_norm.max(cf.sq_norm as f32);
                }
                index.len += chunk.len();
            }
            // Ball: mean of the centres, radius = farthest centre (in f64, rounded up).
            let mut center = vec![0.0f64; dim];
            for cf in &leaf {
                for (c, x) in center.iter_mut().zip(&cf.centroid) {
                    *c += x;
                }
            }
            let inv = 1.0 / leaf.len() as f64;
            center.iter_mut().for_each(|c| *c *= inv);
            let radius = leaf
                .iter()
                .map(|cf| {
                    cf.centroid
                        .iter()
                        .zip(&center)
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum::<f64>()
                        .sqrt()
                })
                .fold(0.0f64, f64::max);
            index.leaves.push(Leaf {
                blocks: first_block..index.blocks.len(),
                radius: (radius * (1.0 + 1e-6)) as f32 + f32::MIN_POSITIVE,
            });
            ball_centers.push(center);
        }
        index.ball_radii = index.leaves.iter().map(|l| l.radius).collect();
        index
            .ball_radii
            .resize(index.leaves.len().div_ceil(LANES) * LANES, f32::INFINITY);
        for chunk in ball_centers.chunks(LANES) {
            push_block(
                &mut index.ball_data,
                &mut index.ball_norms,
                dim,
                chunk.iter().map(Vec::as_slice),
            );
        }
        index
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Number of leaves (groups the search can skip).
    pub fn leaves(&self) -> usize {
        self.leaves.len()
    }

    /// Nearest centre to `query` (length = dim, finite): index and Euclidean distance.
    pub(crate) fn nearest(&self, query: &[f32], scratch: &mut Scratch) -> Option<(usize, f64)> {
        if self.len == 0 {
            return None;
        }
        kernels::dispatch(self, query, scratch)
    }

    /// Scores every centre of one leaf, keeping those within `margin` of the best.
    /// A function, not a closure: closures are compiled without the caller's target
    /// features, which turned every `mul_add` into a libm call.
    #[inline(always)]
    fn scan_leaf<K: kernels::Kernel>(
        &self,
        leaf: usize,
        q2: &[f32],
        margin: f32,
        best: &mut f32,
        candidates: &mut Vec<(f32, usize)>,
    ) {
        let dim = self.dim;
        let blocks = self.leaves[leaf].blocks.clone();
        let mut scores = [0.0f32; 4 * LANES];
        // A leaf spans ⌈branching_factor / 16⌉ blocks; score them four at a time.
        for group in (blocks.start..blocks.end).step_by(4) {
            let end = (group + 4).min(blocks.end);
            let data = &self.block_data[group * dim * LANES..end * dim * LANES];
            let norms = &self.block_norms[group * LANES..end * LANES];
            // SAFETY: `dispatch` picked K for this CPU; blocks hold dim × 16 values.
            unsafe { K::score_blocks(q2, data, norms, &mut scores[..(end - group) * LANES]) };
            for (b, block) in (group..end).enumerate() {
                let info = &self.blocks[block];
                for (lane, &s) in scores[b * LANES..(b + 1) * LANES]
                    .iter()
                    .enumerate()
                    .take(info.len)
                {
                    if s <= *best + margin {
                        candidates.push((s, info.first + lane));
                        if s < *best {
                            *best = s;
                        }
                    }
                }
            }
        }
    }

    /// The generic search, inlined into one function per instruction set.
    #[inline(always)]
    fn search<K: kernels::Kernel>(
        &self,
        query: &[f32],
        scratch: &mut Scratch,
    ) -> Option<(usize, f64)> {
        let dim = self.dim;
        scratch.q2.clear();
        scratch.q2.extend(query.iter().map(|x| -2.0 * x));
        let qn: f32 = query.iter().map(|x| x * x).sum();
        // Rounding of ‖c‖² − 2q·c in f32 is below (dim + 2)·u·(‖q‖² + ‖c‖²) with the
        // unit roundoff u = 2⁻²⁴; take 4× that and one extra ulp of the norms.
        let margin =
            4.0 * (dim as f32 + 4.0) * f32::EPSILON * (qn + self.max_sq_norm) + f32::MIN_POSITIVE;

        // Lower bound of the squared distance to each leaf: (‖q − m‖ − r)², computed
        // from a rounding-safe underestimate of ‖q − m‖², 16 leaves at a time.
        let n_leaves = self.leaves.len();
        scratch.leaf_bound.clear();
        let mut scores = [0.0f32; LANES];
        for b in 0..n_leaves.div_ceil(LANES) {
            let data = &self.ball_data[b * dim * LANES..(b + 1) * dim * LANES];
            // SAFETY: `dispatch` picked K for this CPU; blocks hold dim × 16 values.
            unsafe {
                K::score(
                    &scratch.q2,
                    data,
                    &self.ball_norms[b * LANES..(b + 1) * LANES],
                    &mut scores,
                )
            };
            let radii = &self.ball_radii[b * LANES..(b + 1) * LANES];
            let mut bound = [0.0f32; LANES];
            for lane in 0..LANES {
                let ball_sq = (scores[lane] + qn - margin).max(0.0);
                let gap = (ball_sq.sqrt() - radii[lane]).max(0.0);
                bound[lane] = gap * gap * (1.0 - 1e-6);
            }
            let live = (n_leaves - b * LANES).min(LANES);
            scratch.leaf_bound.extend_from_slice(&bound[..live]);
        }
        let first = scratch
            .leaf_bound
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, _)| i)?;

        let mut best = f32::INFINITY; // best score ‖c‖² − 2q·c
        scratch.candidates.clear();
        self.scan_leaf::<K>(
            first,
            &scratch.q2,
            margin,
            &mut best,
            &mut scratch.candidates,
        );
        for leaf in 0..n_leaves {
            if leaf != first && scratch.leaf_bound[leaf] <= best + qn + margin {
                self.scan_leaf::<K>(
                    leaf,
                    &scratch.q2,
                    margin,
                    &mut best,
                    &mut scratch.candidates,
                );
            }
        }

        // Exact re-scoring of the candidates that may still be the nearest.
        let mut answer: Option<(usize, f64)> = None;
        for &(s, idx) in &scratch.candidates {
            if s > best + margin {
                continue;
            }
            let c = &self.centers64[idx * dim..(idx + 1) * dim];
            let d: f64 = c
                .iter()
                .zip(query)
                .map(|(a, &b)| {
                    let t = a - f64::from(b);
                    t * t
                })
                .sum();
            answer = match answer {
                Some((bi, bd)) if bd < d || (bd == d && bi < idx) => Some((bi, bd)),
                _ => Some((idx, d)),
            };
        }
        answer.map(|(i, d)| (i, d.sqrt()))
    }
}

/// Per-thread buffers, so a query allocates nothing.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    q2: Vec<f32>,
    leaf_bound: Vec<f32>,
    candidates: Vec<(f32, usize)>,
}

mod kernels {
    use super::{NearestIndex, Scratch, LANES};

    /// One block score: `out[lane] = norms[lane] + Σ_k q2[k] · data[k·16 + lane]`.
    pub(super) trait Kernel {
        /// # Safety
        /// The CPU must support the kernel's instruction set; `data` must hold at
        /// least `q2.len() · 16` values and `norms` at least 16.
        unsafe fn score(q2: &[f32], data: &[f32], norms: &[f32], out: &mut [f32; LANES]);

        /// Scores consecutive blocks (`norms.len() / 16` of them) into `out`.
        ///
        /// # Safety
        /// As [`score`](Self::score), for every block.
        #[inline(always)]
        unsafe fn score_blocks(q2: &[f32], data: &[f32], norms: &[f32], out: &mut [f32]) {
            let block = q2.len() * LANES;
            for (b, o) in out.chunks_exact_mut(LANES).enumerate() {
                let o: &mut [f32; LANES] = o.try_into().unwrap_or_else(|_| unreachable!());
                // SAFETY: forwarded from the caller.
                unsafe {
                    Self::score(
                        q2,
                        &data[b * block..(b + 1) * block],
                        &norms[b * LANES..(b + 1) * LANES],
                        o,
                    )
                };
            }
        }
    }

    /// Portable code for any target.
    pub(super) struct Portable;

    impl Kernel for Portable {
        #[inline(always)]
        unsafe fn score(q2: &[f32], data: &[f32], norms: &[f32], out: &mut [f32; LANES]) {
            out.copy_from_slice(&norms[..LANES]);
            for (k, &q) in q2.iter().enumerate() {
                for (o, &x) in out.iter_mut().zip(&data[k * LANES..(k + 1) * LANES]) {
                    *o += q * x;
                }
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    pub(super) struct Avx512;

    #[cfg(target_arch = "x86_64")]
    impl Kernel for Avx512 {
        #[inline(always)]
        unsafe fn score(q2: &[f32], data: &[f32], norms: &[f32], out: &mut [f32; LANES]) {
            use std::arch::x86_64::*;
            assert!(data.len() >= q2.len() * LANES && norms.len() >= LANES);
            // SAFETY: lengths checked above; AVX-512F guaranteed by the caller. Four
            // accumulators hide the multiply-add latency.
            unsafe {
                let p = data.as_ptr();
                let mut acc = [
                    _mm512_loadu_ps(norms.as_ptr()),
                    _mm512_setzero_ps(),
                    _mm512_setzero_ps(),
                    _mm512_setzero_ps(),
                ];
                let mut k = 0;
                while k + 4 <= q2.len() {
                    for (a, acc) in acc.iter_mut().enumerate() {
                        *acc = _mm512_fmadd_ps(
                            _mm512_set1_ps(q2[k + a]),
                            _mm512_loadu_ps(p.add((k + a) * LANES)),
                            *acc,
                        );
                    }
                    k += 4;
                }
                while k < q2.len() {
                    acc[0] = _mm512_fmadd_ps(
                        _mm512_set1_ps(q2[k]),
                        _mm512_loadu_ps(p.add(k * LANES)),
                        acc[0],
                    );
                    k += 1;
                }
                let sum =
                    _mm512_add_ps(_mm512_add_ps(acc[0], acc[1]), _mm512_add_ps(acc[2], acc[3]));
                _mm512_storeu_ps(out.as_mut_ptr(), sum);
            }
        }

        #[inline(always)]
        unsafe fn score_blocks(q2: &[f32], data: &[f32], norms: &[f32], out: &mut [f32]) {
            let blocks = norms.len() / LANES;
            let block = q2.len() * LANES;
            assert!(data.len() >= blocks * block && out.len() >= blocks * LANES);
            let mut b = 0;
            // SAFETY: lengths checked above; AVX-512F guaranteed by the caller.
            unsafe {
                while b + 4 <= blocks {
                    blocks_avx512::<4>(
                        q2,
                        data.as_ptr().add(b * block),
                        norms.as_ptr().add(b * LANES),
                        out.as_mut_ptr().add(b * LANES),
                    );
                    b += 4;
                }
                match blocks - b {
                    3 => blocks_avx512::<3>(
                        q2,
                        data.as_ptr().add(b * block),
                        norms.as_ptr().add(b * LANES),
                        out.as_mut_ptr().add(b * LANES),
                    ),
                    2 => blocks_avx512::<2>(
                        q2,
                        data.as_ptr().add(b * block),
                        norms.as_ptr().add(b * LANES),
                        out.as_mut_ptr().add(b * LANES),
                    ),
                    1 => blocks_avx512::<1>(
                        q2,
                        data.as_ptr().add(b * block),
                        norms.as_ptr().add(b * LANES),
                        out.as_mut_ptr().add(b * LANES),
                    ),
                    _ => {}
                }
            }
        }
    }

    /// `G` blocks at once: each broadcast of a query component feeds `G` multiply-adds,
    /// and two chains per block (even and odd dimensions) hide their latency.
    ///
    /// # Safety
    /// AVX-512F; `data` holds `G` blocks of `q2.len() × 16` values, `norms` and `out`
    /// `G × 16` values.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn blocks_avx512<const G: usize>(
        q2: &[f32],
        data: *const f32,
        norms: *const f32,
        out: *mut f32,
    ) {
        use std::arch::x86_64::*;
        let dim = q2.len();
        let block = dim * LANES;
        // SAFETY: guaranteed by the caller.
        unsafe {
            let mut even = [_mm512_setzero_ps(); G];
            let mut odd = [_mm512_setzero_ps(); G];
            for (g, e) in even.iter_mut().enumerate() {
                *e = _mm512_loadu_ps(norms.add(g * LANES));
            }
            let q = q2.as_ptr();
            let mut k = 0;
            while k + 2 <= dim {
                let q0 = _mm512_set1_ps(*q.add(k));
                let q1 = _mm512_set1_ps(*q.add(k + 1));
                for g in 0..G {
                    let row = data.add(g * block + k * LANES);
                    even[g] = _mm512_fmadd_ps(q0, _mm512_loadu_ps(row), even[g]);
                    odd[g] = _mm512_fmadd_ps(q1, _mm512_loadu_ps(row.add(LANES)), odd[g]);
                }
                k += 2;
            }
            if k < dim {
                let q0 = _mm512_set1_ps(*q.add(k));
                for (g, e) in even.iter_mut().enumerate() {
                    *e = _mm512_fmadd_ps(q0, _mm512_loadu_ps(data.add(g * block + k * LANES)), *e);
                }
            }
            for (g, (e, o)) in even.iter().zip(&odd).enumerate() {
                _mm512_storeu_ps(out.add(g * LANES), _mm512_add_ps(*e, *o));
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    pub(super) struct Avx2;

    #[cfg(target_arch = "x86_64")]
    impl Kernel for Avx2 {
        #[inline(always)]
        unsafe fn score(q2: &[f32], data: &[f32], norms: &[f32], out: &mut [f32; LANES]) {
            use std::arch::x86_64::*;
            assert!(data.len() >= q2.len() * LANES && norms.len() >= LANES);
            // SAFETY: lengths checked above; AVX2 and FMA guaranteed by the caller.
            unsafe {
                let p = data.as_ptr();
                let z = _mm256_setzero_ps();
                let mut lo = [_mm256_loadu_ps(norms.as_ptr()), z];
                let mut hi = [_mm256_loadu_ps(norms.as_ptr().add(8)), z];
                let mut k = 0;
                while k + 2 <= q2.len() {
                    for a in 0..2 {
                        let q = _mm256_set1_ps(q2[k + a]);
                        let row = p.add((k + a) * LANES);
                        lo[a] = _mm256_fmadd_ps(q, _mm256_loadu_ps(row), lo[a]);
                        hi[a] = _mm256_fmadd_ps(q, _mm256_loadu_ps(row.add(8)), hi[a]);
                    }
                    k += 2;
                }
                if k < q2.len() {
                    let q = _mm256_set1_ps(q2[k]);
                    let row = p.add(k * LANES);
                    lo[0] = _mm256_fmadd_ps(q, _mm256_loadu_ps(row), lo[0]);
                    hi[0] = _mm256_fmadd_ps(q, _mm256_loadu_ps(row.add(8)), hi[0]);
                }
                _mm256_storeu_ps(out.as_mut_ptr(), _mm256_add_ps(lo[0], lo[1]));
                _mm256_storeu_ps(out.as_mut_ptr().add(8), _mm256_add_ps(hi[0], hi[1]));
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn search_avx512(index: &NearestIndex, q: &[f32], s: &mut Scratch) -> Option<(usize, f64)> {
        index.search::<Avx512>(q, s)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn search_avx2(index: &NearestIndex, q: &[f32], s: &mut Scratch) -> Option<(usize, f64)> {
        index.search::<Avx2>(q, s)
    }

    pub(super) fn dispatch(
        index: &NearestIndex,
        q: &[f32],
        s: &mut Scratch,
    ) -> Option<(usize, f64)> {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU supports AVX-512F, checked just above.
                return unsafe { search_avx512(index, q, s) };
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                // SAFETY: the CPU supports AVX2 and FMA, checked just above.
                return unsafe { search_avx2(index, q, s) };
            }
        }
        index.search::<Portable>(q, s)
    }
}
