//! Queries that lie inside a cell, scored without per-query bounds.
//!
//! On clustered data the branch and bound of [`NearestIndex::search_tile`] spends about
//! as long bounding leaf balls, query by query, as scoring the leaves it then opens (at
//! 1 066 centres: 2.3 ms against 3.7 ms of 8). But which blocks can hold a query's
//! nearest centre depends on the query only through where it lies: for every query `q`
//! within `R` of a leaf's ball centre `m`, the leaf's centre nearest to `m` (at `d`) is
//! within `R + d` of `q`, so `q`'s nearest centre is too, and lies within `2R + d` of
//! `m`. Those blocks are listed once per leaf when the index is built (the leaf's
//! *cell*). A query then only finds the leaf whose ball centre is nearest (among the
//! leaves of the group whose centre is nearest), checks that it lies within that
//! leaf's `R`, and scores the cell's blocks with no bound at all, with the queries of
//! the same cell together. The others take the general search.
//!
//! Exact as the general search is: the f32 check `‖q − m‖² ≤ R²` carries the scores'
//! rounding margin, the lists are built in f64 from the exact centres with slack, and
//! every centre within the margin of the best f32 score is re-scored in f64 (ties to
//! the lowest index). Where the leaf has 8-bit codes ([`super::quantized`]) the check
//! takes `‖q − m‖²` from the query's code instead, grown by its rounding; the leaf
//! need not then be the one whose ball centre is nearest, and is chosen from bf16
//! scores where the CPU has them ([`super::bf16`]).

use rayon::prelude::*;

use super::kernels::Kernel;
use super::{dist2_f64, group_rows, Ball, NearestIndex, Scratch, LANES};

/// A leaf takes the queries within this many times its centres' reach (from its ball
/// centre): the queries of its cluster, mostly, while its cell stays that cluster.
const REACH_FACTOR: f64 = 1.5;

/// Queries of a tile whose guessed leaves ([`super::route`]) decide whether the rest
/// of the tile takes guesses too: a failed guess costs its steps and its code, about
/// as much as the choice it was to spare.
const GUESS_TRIAL: usize = 4 * CELL_ROWS;

/// Queries scored together against a cell's blocks.
pub(super) const CELL_ROWS: usize = 16;

/// Per leaf of the index: the ball of queries it takes and the blocks they need.
#[derive(Debug, Clone, Default)]
pub(super) struct Cells {
    /// Per leaf: `R²` rounded down to f32, or −∞ where the leaf takes no queries (its
    /// cell would be too large to be worth it, or it holds one centre).
    reach2: Vec<f32>,
    /// Per leaf: its range in `blocks`.
    spans: Vec<(u32, u32)>,
    /// Numbers of blocks, cell after cell.
    blocks: Vec<u32>,
    /// Number of leaves that take queries.
    taking: usize,
}

/// The vector in lane `lane` of block `block` of a dimension-major block array (stored
/// as `−2·v`, see [`super::push_block`]), in f64 (exact).
fn lane_vector(data: &[f32], dim: usize, block: usize, lane: usize) -> Vec<f64> {
    (0..dim)
        .map(|k| -0.5 * f64::from(data[block * dim * LANES + k * LANES + lane]))
        .collect()
}

impl Cells {
    /// The cells of every leaf of `index` (built but for its cells), from its
    /// [`stored_balls`], and per leaf the lanes (`block · 16 + lane`) of its cell's
    /// centres that lie within its reach (the only ones that can be the nearest to a
    /// query it takes), for [`super::quantized`].
    pub(super) fn build(
        index: &NearestIndex,
        groups: &[Ball],
        balls: &[Ball],
    ) -> (Cells, Vec<Vec<u32>>) {
        // A cell larger than this is left to the general search, which bounds its
        // leaves query by query.
        let cap = (index.blocks.len() / 4).max(16);
        let mut cells = Cells {
            reach2: Vec::with_capacity(index.leaves.len()),
            spans: Vec::with_capacity(index.leaves.len()),
            blocks: Vec::new(),
            taking: 0,
        };
        // In parallel: at 300 000 subclusters in 9 476 leaves and 593 groups the cells
        // are half of building the index. First each leaf's reach, then the groups
        // that some leaf of each group can reach (so that a leaf looks at the balls of
        // those only), then each leaf's cell.
        let shapes: Vec<Shape> = (0..index.leaves.len())
            .into_par_iter()
            .map(|leaf| Shape::of(index, leaf, &balls[leaf].0))
            .collect();
        let near_groups: Vec<Vec<usize>> = index
            .groups
            .par_iter()
            .zip(groups)
            .map(|(group, (c, r))| {
                let most = shapes[group.leaves.clone()]
                    .iter()
                    .fold(0.0f64, |a, s| a.max(s.reach));
                (0..groups.len())
                    .filter(|&h| {
                        let (ch, rh) = &groups[h];
                        let d = dist2_f64(c, ch).sqrt();
                        d - r - rh <= most + 1e-5 * (d + r + rh + most)
                    })
                    .collect()
            })
            .collect();
        let mut group_of = vec![0usize; index.leaves.len()];
        for (g, group) in index.groups.iter().enumerate() {
            group_of[group.leaves.clone()].fill(g);
        }
        let lists: Vec<(f32, Vec<u32>, Vec<u32>)> = (0..index.leaves.len())
            .into_par_iter()
            .map(|leaf| {
                let near = &near_groups[group_of[leaf]];
                cell_of(index, leaf, shapes[leaf], near, groups, balls, cap)
            })
            .collect();
        let mut lanes = Vec::with_capacity(lists.len());
        for (reach2, list, within) in lists {
            let start = cells.blocks.len() as u32;
            cells.blocks.extend_from_slice(&list);
            cells.reach2.push(reach2);
            cells.spans.push((start, cells.blocks.len() as u32));
            lanes.push(within);
        }
        cells.taking = cells.reach2.iter().filter(|&&r| r > 0.0).count();
        (cells, lanes)
    }

    /// `R²` of leaf `leaf`'s cell, rounded down (−∞ where it takes no queries).
    pub(super) fn reach2(&self, leaf: usize) -> f32 {
        self.reach2[leaf]
    }

    /// Number of leaves that take queries.
    pub(super) fn taking(&self) -> usize {
        self.taking
    }
}

/// The group balls and leaf balls of `index` as it stores them (centres in f64, exact;
/// radii grown by the rounding of the centres, see [`stored_ball`]).
pub(super) fn stored_balls(index: &NearestIndex) -> (Vec<Ball>, Vec<Ball>) {
    let dim = index.dim;
    let groups: Vec<Ball> = (0..index.groups.len())
        .map(|g| {
            let ball = lane_vector(&index.group_data, dim, g / LANES, g % LANES);
            stored_ball(ball, index.group_radii[g])
        })
        .collect();
    let mut balls: Vec<Ball> = vec![(Vec::new(), 0.0); index.leaves.len()];
    for group in &index.groups {
        for (i, leaf) in group.leaves.clone().enumerate() {
            let (block, lane) = (group.balls.start + i / LANES, i % LANES);
            balls[leaf] = stored_ball(
                lane_vector(&index.ball_data, dim, block, lane),
                index.ball_radii[block * LANES + lane],
            );
        }
    }
    (groups, balls)
}

/// A ball as the index stores it (centre rounded to f32 after its radius was taken),
/// its radius grown by the rounding, so that it still holds every centre it held.
fn stored_ball(centre: Vec<f64>, radius: f32) -> Ball {
    let norm = dist2_f64(&centre, &vec![0.0; centre.len()]).sqrt();
    (centre, f64::from(radius) + norm * f64::from(f32::EPSILON))
}

/// Exact centre `lane` of block `block` of `index`.
fn centre(index: &NearestIndex, block: usize, lane: usize) -> &[f64] {
    let at = (block * LANES + lane) * index.dim;
    &index.centers64[at..at + index.dim]
}

/// A leaf's ball of queries `R` and how far from its ball centre the nearest centre of
/// any of them can lie.
#[derive(Debug, Clone, Copy)]
struct Shape {
    radius: f64,
    reach: f64,
}

impl Shape {
    /// `R` is [`REACH_FACTOR`] times the leaf's farthest centre from `m`; the reach is
    /// `2R + d`, `d` the nearest.
    fn of(index: &NearestIndex, leaf: usize, m: &[f64]) -> Shape {
        let (mut near, mut far) = (f64::INFINITY, 0.0f64);
        for c in index.leaf_centres(leaf) {
            let d = dist2_f64(m, c).sqrt();
            near = near.min(d);
            far = far.max(d);
        }
        let radius = REACH_FACTOR * far;
        Shape {
            radius,
            reach: (2.0 * radius + near) * (1.0 + 1e-9),
        }
    }
}

/// The cell of leaf `leaf`: `R²` (−∞ when it takes no queries), its blocks, and the
/// lanes of those blocks within reach, from the groups `near` (the only ones its
/// leaves can reach).
fn cell_of(
    index: &NearestIndex,
    leaf: usize,
    Shape { radius, reach }: Shape,
    near: &[usize],
    groups: &[Ball],
    balls: &[Ball],
    cap: usize,
) -> (f32, Vec<u32>, Vec<u32>) {
    let none = || (f32::NEG_INFINITY, Vec::new(), Vec::new());
    if radius <= 0.0 {
        return none();
    }
    let m = &balls[leaf].0;
    // Room for the rounding of the f64 distances.
    let slack = |d: f64, r: f64| 1e-5 * (d + r + reach);
    let out_of_reach = |(c, r): &Ball| {
        let d = dist2_f64(m, c).sqrt();
        d - r > reach + slack(d, *r)
    };
    let mut list = Vec::new();
    let mut lanes = Vec::new();
    for &g in near {
        if out_of_reach(&groups[g]) {
            continue;
        }
        for other in index.groups[g].leaves.clone() {
            let (c, r) = &balls[other];
            let d = dist2_f64(m, c).sqrt();
            if d - r > reach + slack(d, *r) {
                continue;
            }
            // A leaf wholly within reach needs no look at its centres.
            let whole = d + r + slack(d, *r) <= reach;
            for block in index.leaves[other].blocks.clone() {
                let before = lanes.len();
                for lane in 0..index.blocks[block].len {
                    if whole || dist2_f64(m, centre(index, block, lane)).sqrt() <= reach {
                        lanes.push((block * LANES + lane) as u32);
                    }
                }
                if lanes.len() > before {
                    list.push(block as u32);
                    if list.len() > cap {
                        return none();
                    }
                }
            }
        }
    }
    let r2 = radius * radius * (1.0 - 1e-6);
    (r2 as f32 * (1.0 - 1e-6), list, lanes)
}

impl NearestIndex {
    /// Answers the queries of a tile that lie in a cell into `out` (distances already
    /// square-rooted) and lists the others in `s.rest`. `s.qn` and `s.margin`
    /// must hold the tile's unless `lazy`: then they are filled only for the queries
    /// that meet a cell without 8-bit codes.
    #[inline(always)]
    pub(super) fn search_cells<K: Kernel>(
        &self,
        queries: &[f32],
        out: &mut [(usize, f64)],
        s: &mut Scratch,
        lazy: bool,
    ) {
        let dim = self.dim;
        let n_queries = queries.len() / dim;
        let cells = &self.cells;
        s.rest.clear();

        s.cell_of.clear();
        s.cell_of.resize(n_queries, u32::MAX);
        if K::INT8 {
            self.prepare_codes(n_queries, s);
        }
        if lazy {
            s.qn.resize(n_queries, 0.0);
            s.margin.resize(n_queries, 0.0);
        }

        // 0. Where the 8-bit cells check a query's place from its code, a first guess
        //    at its leaf from its coordinates ([`super::route`]); the queries it
        //    fails choose below.
        let mut pending = std::mem::take(&mut s.pending);
        pending.clear();
        match &self.router {
            Some(router) if lazy && super::route_on() => {
                for first in (0..n_queries).step_by(CELL_ROWS) {
                    let end = (first + CELL_ROWS).min(n_queries);
                    // Queries unlike the model's centres (the tree was trained on
                    // those): where the guess fails for most of the first ones, the
                    // rest of the tile does without it.
                    if first == GUESS_TRIAL && 2 * pending.len() > first {
                        pending.extend(first as u32..n_queries as u32);
                        break;
                    }
                    // The rows of the chunk after next (read in order, but each page
                    // of them was a wait).
                    let ahead = (first + 2 * CELL_ROWS).min(n_queries)
                        ..(end + 2 * CELL_ROWS).min(n_queries);
                    crate::simd::prefetch_slice(&queries[ahead.start * dim..ahead.end * dim]);
                    let mut leaves = [0u32; CELL_ROWS];
                    // SAFETY: `dispatch` picked K for this CPU.
                    unsafe { K::route(router, queries, (dim, first, end - first), &mut leaves) };
                    for (t, &leaf) in (first..end).zip(&leaves) {
                        let leaf = leaf as usize;
                        let into = (&mut s.codes[..], &mut s.quantized[..]);
                        match self.coded_within::<K>(leaf, queries, t, into) {
                            Some(true) => s.cell_of[t] = leaf as u32,
                            _ => pending.push(t as u32),
                        }
                    }
                }
            }
            _ => pending.extend(0..n_queries as u32),
        }

        // 1. Each query's group: the one whose ball centre is nearest.
        s.group_of.clear();
        if self.groups.len() > 1 {
            s.group_of.resize(n_queries, u32::MAX);
            for chunk in pending.chunks(CELL_ROWS) {
                let n = chunk.len();
                let rows = group_rows::<CELL_ROWS>(queries, dim, chunk.iter().copied());
                let mut best = [(f32::INFINITY, 0u32); CELL_ROWS];
                // SAFETY: `dispatch` picked K for this CPU; blocks hold dim × 16 values.
                unsafe {
                    K::arg_min_blocks(&rows[..n], &self.group_data, &self.group_norms, &mut best)
                };
                for (&t, &(_, g)) in chunk.iter().zip(&best[..n]) {
                    s.group_of[t as usize] = g;
                }
            }
            bucket(
                &s.group_of,
                self.groups.len(),
                &mut s.order,
                &mut s.starts,
                &mut s.next,
            );
        } else {
            s.order.clear();
            s.order.extend_from_slice(&pending);
            s.starts.clear();
            s.starts.extend([0, pending.len() as u32]);
        }
        s.pending = pending;

        // 2. Within its group, the leaf whose ball centre is nearest; the query stays
        //    in the leaf's cell if it lies within the leaf's reach.
        for (g, group) in self.groups.iter().enumerate() {
            let members = &s.order[s.starts[g] as usize..s.starts[g + 1] as usize];
            for (c, chunk) in members.chunks(CELL_ROWS).enumerate() {
                // The rows of the chunk after next: the first read of each row was
                // 8 % of a search (in tiles of 8 192 queries, from the L3 cache).
                let ahead = members.iter().skip((c + 2) * CELL_ROWS).take(CELL_ROWS);
                for &t in ahead {
                    let t = t as usize;
                    crate::simd::prefetch_slice(&queries[t * dim..(t + 1) * dim]);
                }
                let n = chunk.len();
                let rows = group_rows::<CELL_ROWS>(queries, dim, chunk.iter().copied());
                let mut best = [(f32::INFINITY, 0u32); CELL_ROWS];
                let balls = group.balls.clone();
                let norms = &self.ball_norms[balls.start * LANES..balls.end * LANES];
                // The bf16 scores pick a leaf only: each query's place is checked from
                // its code, or from its f32 score where the leaf has no 8-bit cell.
                let approximate = K::BF16 && lazy;
                if approximate {
                    self.choose_in_pairs::<K>(
                        &rows[..n],
                        balls.clone(),
                        norms,
                        &mut s.pairs,
                        &mut best,
                    );
                } else {
                    let data = &self.ball_data[balls.start * dim * LANES..balls.end * dim * LANES];
                    // SAFETY: `dispatch` picked K for this CPU; blocks hold dim × 16 values.
                    unsafe { K::arg_min_blocks(&rows[..n], data, norms, &mut best) };
                }
                for (&t, &(score, local)) in chunk.iter().zip(&best[..n]) {
                    let leaf = group.leaves.start + local as usize;
                    let t = t as usize;
                    let reach2 = cells.reach2[leaf];
                    if K::INT8 {
                        // While the query's row is in cache (read again later it was a
                        // cache miss per query); its code gives `‖q − m‖²` closely.
                        let into = (&mut s.codes[..], &mut s.quantized[..]);
                        if let Some(within) = self.coded_within::<K>(leaf, queries, t, into) {
                            if within {
                                s.cell_of[t] = leaf as u32;
                            }
                            continue;
                        }
                    }
                    let q = &queries[t * dim..(t + 1) * dim];
                    if lazy {
                        (s.qn[t], s.margin[t]) = self.norm_and_margin(q);
                    }
                    let score = if approximate {
                        self.ball_score(balls.start, local as usize, q)
                    } else {
                        score
                    };
                    if score + s.qn[t] + s.margin[t] <= reach2 {
                        s.cell_of[t] = leaf as u32;
                    }
                }
            }
        }
        for (t, &c) in s.cell_of.iter().enumerate() {
            if c == u32::MAX {
                s.rest.push(t as u32);
            }
        }
        bucket(
            &s.cell_of,
            self.leaves.len(),
            &mut s.order,
            &mut s.starts,
            &mut s.next,
        );

        // 3. Cell by cell, its queries against all its blocks; the f32 minimum of each
        //    query picks the candidates re-scored in f64.
        for leaf in 0..self.leaves.len() {
            let span = s.starts[leaf] as usize..s.starts[leaf + 1] as usize;
            if span.is_empty()
                || (K::INT8 && self.search_quantized::<K>(leaf, span.clone(), queries, out, s))
            {
                continue;
            }
            let members = &s.order[span];
            let (from, to) = cells.spans[leaf];
            let blocks = &cells.blocks[from as usize..to as usize];
            s.leaf_scores.resize(blocks.len() * CELL_ROWS, [0.0; LANES]);
            for chunk in members.chunks(CELL_ROWS) {
                let n = chunk.len();
                let rows = group_rows::<CELL_ROWS>(queries, dim, chunk.iter().copied());
                // Padding lanes score +∞, so the minima need no mask.
                let mins = self.score_rows::<K>(&rows[..n], blocks, &mut s.leaf_scores);
                for (j, &t) in chunk.iter().enumerate() {
                    let t = t as usize;
                    let limit = [mins[j] + s.margin[t]; LANES];
                    let q = &queries[t * dim..(t + 1) * dim];
                    let mut found = (usize::MAX, f64::INFINITY);
                    for (i, &block) in blocks.iter().enumerate() {
                        let block = block as usize;
                        let sc = &s.leaf_scores[i * CELL_ROWS + j];
                        let mut near = self.near_lanes::<K>(block, sc, &limit);
                        while near != 0 {
                            let lane = near.trailing_zeros() as usize;
                            near &= near - 1;
                            self.keep_nearer::<K>(q, block * LANES + lane, &mut found);
                        }
                    }
                    out[t] = (found.0, found.1.sqrt());
                }
            }
        }
    }
}

impl NearestIndex {
    /// Codes query `t` of the tile `queries` in leaf `leaf`'s 8-bit cell (into a
    /// scratch's `codes` and `quantized`) and tells whether the code puts it within the
    /// cell's `R`; `None` where the leaf has no 8-bit cell.
    #[inline(always)]
    fn coded_within<K: Kernel>(
        &self,
        leaf: usize,
        queries: &[f32],
        t: usize,
        into: (&mut [u8], &mut [super::quantized::Quantized]),
    ) -> Option<bool> {
        // `‖q − m‖²` from a code is within this factor of the exact one: the
        // subtractions round by `u` each, the sum of squares by `(dim + 2)·u`.
        let grow = 1.0 + (self.dim as f32 + 8.0) * f32::EPSILON;
        let p2 = self.quantize_query::<K>(leaf, queries, t, into)?;
        Some(p2 * grow <= self.cells.reach2(leaf))
    }

    /// For each of `rows`, the leaf of the group with ball blocks `balls` (their
    /// `norms`) whose bf16 score is smallest ([`super::bf16`]), into `best`.
    #[inline(always)]
    fn choose_in_pairs<K: Kernel>(
        &self,
        rows: &[&[f32]],
        balls: std::ops::Range<usize>,
        norms: &[f32],
        scratch: &mut Vec<u32>,
        best: &mut [(f32, u32)],
    ) {
        let pairs = super::bf16::pairs(self.dim);
        scratch.resize(rows.len() * pairs, 0);
        for (row, out) in rows.iter().zip(scratch.chunks_exact_mut(pairs)) {
            // SAFETY: `dispatch` picked K for this CPU; `out` holds `pairs` values.
            unsafe { K::query_pairs(row, out) };
        }
        let mut pair_rows: [&[u32]; CELL_ROWS] = [&[]; CELL_ROWS];
        for (r, p) in pair_rows.iter_mut().zip(scratch.chunks_exact(pairs)) {
            *r = p;
        }
        let data = &self.ball_pairs[balls.start * pairs * LANES..balls.end * pairs * LANES];
        // SAFETY: `dispatch` picked K for this CPU; rows hold `pairs` values, `data`
        // `pairs × 16` per ball block.
        unsafe { K::arg_min_pairs(&pair_rows[..rows.len()], pairs, (data, norms), best) };
    }

    /// The f32 score `‖m‖² − 2·q·m` of local leaf `local` of the group whose ball
    /// blocks start at `first`, as the f32 kernels compute it (up to the rounding of
    /// the products and the order of the sums, which the margins cover).
    fn ball_score(&self, first: usize, local: usize, q: &[f32]) -> f32 {
        let (dim, block, lane) = (self.dim, first + local / LANES, local % LANES);
        let data = &self.ball_data[block * dim * LANES..(block + 1) * dim * LANES];
        let mut score = self.ball_norms[block * LANES + lane];
        // Products and sums rounded apart (no `mul_add`, a call into libm where the
        // target has no FMA): the margin covers that rounding as well.
        for (k, &x) in q.iter().enumerate() {
            score += x * data[k * LANES + lane];
        }
        score
    }

    /// Scores up to [`CELL_ROWS`] query rows against the blocks numbered in `list`:
    /// row `j`'s scores of entry `i` of the list into `scores[i · CELL_ROWS + j]`
    /// (`scores` must hold `list.len() · CELL_ROWS` rows); returns each row's smallest
    /// score. The cells and the scan both score this way.
    #[inline(always)]
    pub(super) fn score_rows<K: Kernel>(
        &self,
        rows: &[&[f32]],
        list: &[u32],
        scores: &mut [[f32; LANES]],
    ) -> [f32; CELL_ROWS] {
        assert!(rows.len() <= CELL_ROWS && scores.len() >= list.len() * CELL_ROWS);
        let mut mins = [0.0f32; CELL_ROWS];
        // SAFETY: `dispatch` picked K for this CPU; blocks hold dim × 16 values, and
        // `scores` CELL_ROWS rows per listed block (asserted).
        unsafe {
            K::score_list(
                rows,
                list,
                (&self.block_data, &self.block_norms),
                scores,
                CELL_ROWS,
                &mut mins[..rows.len()],
            )
        };
        mins
    }
}

/// Counting sort: the numbers `t` with `key[t] < buckets`, bucket by bucket, into
/// `order`, with bucket `b` at `order[starts[b]..starts[b + 1]]`.
fn bucket(
    key: &[u32],
    buckets: usize,
    order: &mut Vec<u32>,
    starts: &mut Vec<u32>,
    next: &mut Vec<u32>,
) {
    starts.clear();
    starts.resize(buckets + 1, 0);
    for &k in key {
        if (k as usize) < buckets {
            starts[k as usize + 1] += 1;
        }
    }
    for b in 0..buckets {
        starts[b + 1] += starts[b];
    }
    order.clear();
    order.resize(starts[buckets] as usize, 0);
    next.clear();
    next.extend_from_slice(&starts[..buckets]);
    for (t, &k) in key.iter().enumerate() {
        if (k as usize) < buckets {
            order[next[k as usize] as usize] = t as u32;
            next[k as usize] += 1;
        }
    }
}
