//! Scoring every centre, for indexes whose balls prune little.
//!
//! On unclustered data (uniform in 32-d, 11 000–14 000 subclusters) the leaf balls
//! overlap so much that the branch and bound opens almost every leaf after bounding
//! them all, and took about twice as long as scoring every centre at the kernels'
//! rate. Whether an index is such is estimated once, when it is built, from probes at
//! leaf centres; its queries that no cell takes are then scored against every block,
//! in slabs that stay in cache, and the candidates within the rounding margin of the
//! best are re-scored in f64 as everywhere else.

use super::kernels::Kernel;
use super::{dist2_f64, group_rows, Ball, NearestIndex, Scratch, LANES};
use crate::nearest::cells::CELL_ROWS;

/// Blocks scored against every query of a tile before the next ones: 64 KB of centres
/// and 32 KB of scores, in the core's 1 MB of L2.
const SLAB: usize = 32;

/// Scan when the probes would open more than this share of the blocks.
const SCAN_SHARE: f64 = 0.6;

/// Leaves probed.
const PROBES: usize = 64;

/// Whether scoring every block would beat the branch and bound: for a query at each of
/// up to 64 leaf centres, the share of blocks in leaves whose lower bound is within its
/// smallest upper bound (what the branch and bound opens at least), on average.
pub(super) fn scan_pays(index: &NearestIndex, balls: &[Ball]) -> bool {
    let total = index.blocks.len();
    if total < 4 * SLAB || balls.is_empty() {
        return false;
    }
    let step = balls.len().div_ceil(PROBES);
    let mut opened = 0usize;
    let mut probes = 0usize;
    for (leaf, (m, _)) in balls.iter().enumerate().step_by(step) {
        let gaps: Vec<(f64, f64)> = balls
            .iter()
            .map(|(c, r)| (dist2_f64(m, c).sqrt(), *r))
            .collect();
        // The probe's nearest centre is at most as far as its leaf's nearest one: the
        // bound the branch and bound works with once it has found that.
        let near = index
            .leaf_centres(leaf)
            .map(|c| dist2_f64(m, c).sqrt())
            .fold(f64::INFINITY, f64::min);
        let upper = gaps.iter().fold(near, |u, &(d, r)| u.min(d + r));
        opened += gaps
            .iter()
            .zip(&index.leaves)
            .filter(|((d, r), _)| d - r <= upper)
            .map(|(_, leaf)| leaf.blocks.len())
            .sum::<usize>();
        probes += 1;
    }
    opened as f64 > SCAN_SHARE * (probes * total) as f64
}

impl NearestIndex {
    /// Nearest centres to a tile of queries by scoring every block (`s.qn` and
    /// `s.margin` must hold the tile's): `out[t]` = (index, Euclidean distance).
    #[inline(always)]
    pub(super) fn scan<K: Kernel>(
        &self,
        queries: &[f32],
        out: &mut [(usize, f64)],
        s: &mut Scratch,
    ) {
        let dim = self.dim;
        let n_queries = queries.len() / dim;
        s.leaf_scores.resize(SLAB * CELL_ROWS, [0.0; LANES]);
        s.best.clear();
        s.best.resize(n_queries, f32::INFINITY);
        s.candidates.clear();
        // Slab by slab (its blocks stay in cache while every query of the tile is
        // scored against them: query by query, every block came from memory again).
        for slab in self.every_block.chunks(SLAB) {
            for first in (0..n_queries).step_by(CELL_ROWS) {
                let n = CELL_ROWS.min(n_queries - first);
                let rows = group_rows::<CELL_ROWS>(queries, dim, first as u32..(first + n) as u32);
                let mins = self.score_rows::<K>(&rows[..n], slab, &mut s.leaf_scores);
                for (j, &min) in mins[..n].iter().enumerate() {
                    let t = first + j;
                    if min > s.best[t] + s.margin[t] {
                        continue;
                    }
                    s.best[t] = s.best[t].min(min);
                    let limit = [s.best[t] + s.margin[t]; LANES];
                    for (i, &block) in slab.iter().enumerate() {
                        let block = block as usize;
                        let sc = &s.leaf_scores[i * CELL_ROWS + j];
                        let mut near = self.near_lanes::<K>(block, sc, &limit);
                        while near != 0 {
                            let lane = near.trailing_zeros() as usize;
                            near &= near - 1;
                            s.candidates
                                .push((t as u32, (block * LANES + lane) as u32, sc[lane]));
                        }
                    }
                }
            }
        }
        for o in out.iter_mut() {
            *o = (usize::MAX, f64::INFINITY);
        }
        // A later slab can only have lowered a best score.
        self.rescore::<K>(queries, &s.candidates, (&s.best, &s.margin), out);
        for o in out.iter_mut() {
            o.1 = o.1.sqrt();
        }
    }
}
