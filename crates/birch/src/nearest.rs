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
    pub(crate) fn build<'a>(dim: usize, leaves: impl Iterator<Item = Vec<&'a ClusteringFeature>>) -> Self {
        let mut index = NearestIndex {
            dim,
            len: 0,
            block_data: Vec::new(),
            block_norms: Vec::new(),
            blocks: Vec::new(),
            leaves: Vec::new(),
            ball_data: Vec::new(),
            ball_norms: Vec::new(),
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

    /// The generic search; `score_block` is the only part compiled per instruction set.
    #[inline(always)]
    fn search(
        &self,
        query: &[f32],
        scratch: &mut Scratch,
        score_block: impl Fn(&[f32], &[f32], &[f32], &mut [f32; LANES]),
    ) -> Option<(usize, f64)> {
        let dim = self.dim;
        scratch.q2.clear();
        scratch.q2.extend(query.iter().map(|x| -2.0 * x));
        let qn: f32 = query.iter().map(|x| x * x).sum();
        // Rounding of ‖c‖² − 2q·c in f32 is below (dim + 2)·u·(‖q‖² + ‖c‖²) with the
        // unit roundoff u = 2⁻²⁴; take 4× that and one extra ulp of the norms.
        let margin = 4.0 * (dim as f32 + 4.0) * f32::EPSILON * (qn + self.max_sq_norm) + f32::MIN_POSITIVE;

        // Lower bound of the squared distance to each leaf.
        let n_leaves = self.leaves.len();
        scratch.leaf_bound.clear();
        let mut scores = [0.0f32; LANES];
        for b in 0..n_leaves.div_ceil(LANES) {
            let data = &self.ball_data[b * dim * LANES..(b + 1) * dim * LANES];
            score_block(&scratch.q2, data, &self.ball_norms[b * LANES..(b + 1) * LANES], &mut scores);
            for (lane, s) in scores.iter().enumerate().take((n_leaves - b * LANES).min(LANES)) {
                let ball_sq = (s + qn - margin).max(0.0);
                let gap = (ball_sq.sqrt() - self.leaves[b * LANES + lane].radius).max(0.0);
                scratch.leaf_bound.push(gap * gap * (1.0 - 1e-6));
            }
        }
        let first = scratch
            .leaf_bound
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, _)| i)?;

        let mut best = f32::INFINITY; // best score ‖c‖² − 2q·c
        scratch.candidates.clear();
        let mut scan = |leaf: usize, best: &mut f32, candidates: &mut Vec<(f32, usize)>| {
            for block in self.leaves[leaf].blocks.clone() {
                let data = &self.block_data[block * dim * LANES..(block + 1) * dim * LANES];
                score_block(&scratch.q2, data, &self.block_norms[block * LANES..(block + 1) * LANES], &mut scores);
                let info = &self.blocks[block];
                for (lane, &s) in scores.iter().enumerate().take(info.len) {
                    if s <= *best + margin {
                        candidates.push((s, info.first + lane));
                        if s < *best {
                            *best = s;
                        }
                    }
                }
            }
        };
        scan(first, &mut best, &mut scratch.candidates);
        for leaf in 0..n_leaves {
            if leaf != first && scratch.leaf_bound[leaf] <= best + qn + margin {
                scan(leaf, &mut best, &mut scratch.candidates);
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

    /// `out[lane] = norms[lane] + Σ_k q2[k] · data[k][lane]`.
    #[inline(always)]
    fn score_block(q2: &[f32], data: &[f32], norms: &[f32], out: &mut [f32; LANES]) {
        let mut acc = [0.0f32; LANES];
        acc.copy_from_slice(&norms[..LANES]);
        for (k, &q) in q2.iter().enumerate() {
            let row = &data[k * LANES..(k + 1) * LANES];
            for lane in 0..LANES {
                acc[lane] = q.mul_add(row[lane], acc[lane]);
            }
        }
        *out = acc;
    }

    /// Plain arithmetic for targets without FMA (`mul_add` would be a libm call there).
    #[inline(always)]
    fn score_block_nofma(q2: &[f32], data: &[f32], norms: &[f32], out: &mut [f32; LANES]) {
        let mut acc = [0.0f32; LANES];
        acc.copy_from_slice(&norms[..LANES]);
        for (k, &q) in q2.iter().enumerate() {
            let row = &data[k * LANES..(k + 1) * LANES];
            for lane in 0..LANES {
                acc[lane] += q * row[lane];
            }
        }
        *out = acc;
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn search_avx512(index: &NearestIndex, q: &[f32], s: &mut Scratch) -> Option<(usize, f64)> {
        index.search(q, s, score_block)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn search_avx2(index: &NearestIndex, q: &[f32], s: &mut Scratch) -> Option<(usize, f64)> {
        index.search(q, s, score_block)
    }

    pub(super) fn dispatch(index: &NearestIndex, q: &[f32], s: &mut Scratch) -> Option<(usize, f64)> {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU supports AVX-512F, checked just above.
                return unsafe { search_avx512(index, q, s) };
            }
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU supports AVX2 and FMA, checked just above.
                return unsafe { search_avx2(index, q, s) };
            }
        }
        if cfg!(target_feature = "fma") {
            index.search(q, s, score_block)
        } else {
            index.search(q, s, score_block_nofma)
        }
    }
}
