//! Exact nearest-subcluster search: the hot loop of the traversability layer.
//!
//! Six ideas make it fast:
//! 1. **The CF-tree's leaves are a spatial index.** Each leaf holds up to
//!    `branching_factor` subclusters that BIRCH placed together; a ball (centre,
//!    radius) around each leaf bounds the distance from a query to every subcluster in
//!    it from below and above. A query opens only the leaves whose lower bound is
//!    within the smallest upper bound and, as the search goes, within the best found
//!    (branch and bound). On clustered data, as latent vectors of terrain are, most
//!    leaves are never opened. Two refinements: leaves are put in groups of
//!    neighbours under balls of their own, so a query bounds only the leaf balls of
//!    the groups near it; and a leaf that holds separate clusters is split in the
//!    index, so that its ball does not cover the space between them.
//! 2. **A block kernel without horizontal sums.** Centres are stored in blocks of 16,
//!    dimension-major (`block[k][lane]`), so one broadcast-multiply-add per dimension
//!    scores 16 centres at once as `‖c‖² − 2·q·c` in f32.
//! 3. **Queries in tiles.** A tile of queries is scored leaf by leaf, up to 8 queries
//!    per pass over a block, so each load of centre data feeds 8 multiply-adds (the
//!    register blocking of a matrix product; 6 per pass with AVX2's fewer registers).
//!    The kernels are written for AVX-512 and AVX2+FMA, with a portable loop for any
//!    other target, and picked at run time.
//! 4. **Cells.** For each leaf, the blocks that can hold the nearest centre of any
//!    query near the leaf's centre are listed when the index is built; a query that
//!    lies near a leaf's centre (almost every query on clustered data) scores that
//!    list with the other queries of the same leaf and bounds nothing (`cells.rs`).
//!    The rest take the branch and bound of 1.
//! 5. **8-bit cells.** Where the CPU has AVX-512 VNNI, each cell's centres are also
//!    held as bytes relative to the cell's centre, and one `vpdpbusd` scores four
//!    dimensions of 16 centres (`quantized.rs`). A query's code also tells whether it
//!    lies within the cell's reach, so its leaf may be chosen from bf16 scores, two
//!    dimensions per instruction, where the CPU has AVX-512 BF16 (`bf16.rs`).
//! 6. **A first guess at the leaf.** Before any score, an axis-aligned tree over the
//!    leaf ball centres guesses each query's leaf from a few of its coordinates; the
//!    guess stands where the query's code puts it within the leaf's reach, and only
//!    the queries it fails are scored against the leaf balls (`route.rs`).
//!
//! f32 (and 8-bit) scores only select candidates: every centre whose score is within
//! a rigorous bound of the best is re-scored exactly in f64, and ties go to the lowest
//! index, so the answer equals an exhaustive f64 search.

use std::sync::atomic::{AtomicBool, Ordering};

use crate::cf::{sum4, ClusteringFeature};

static CELLS_ON: AtomicBool = AtomicBool::new(true);
static SCAN_ON: AtomicBool = AtomicBool::new(true);
static INT8_ON: AtomicBool = AtomicBool::new(true);
static BF16_ON: AtomicBool = AtomicBool::new(true);
static ROUTE_ON: AtomicBool = AtomicBool::new(true);

/// Switches the cell search off (`false`) or back on for the whole process, so that
/// tests and benchmarks can compare it with the general search alone.
#[doc(hidden)]
pub fn use_cells(on: bool) {
    CELLS_ON.store(on, Ordering::Relaxed);
}

/// Switches the 8-bit cell scores (`quantized.rs`) off or back on for the whole process.
#[doc(hidden)]
pub fn use_int8(on: bool) {
    INT8_ON.store(on, Ordering::Relaxed);
}

/// Whether this CPU has the 8-bit cell scores (AVX-512 VNNI); indexes built elsewhere
/// hold no 8-bit codes.
#[doc(hidden)]
pub fn int8_supported() -> bool {
    kernels::cpu_has_int8()
}

fn int8_on() -> bool {
    INT8_ON.load(Ordering::Relaxed)
}

/// Switches the bf16 leaf choice of the 8-bit cells (`bf16.rs`) off or back on for the
/// whole process (the f32 leaf choice then serves them).
#[doc(hidden)]
pub fn use_bf16(on: bool) {
    BF16_ON.store(on, Ordering::Relaxed);
}

fn bf16_on() -> bool {
    BF16_ON.load(Ordering::Relaxed)
}

/// Switches the first guess at a query's leaf (`route.rs`) off or back on for the
/// whole process (every query then takes the bf16 or f32 leaf choice).
#[doc(hidden)]
pub fn use_route(on: bool) {
    ROUTE_ON.store(on, Ordering::Relaxed);
}

fn route_on() -> bool {
    ROUTE_ON.load(Ordering::Relaxed)
}

/// Switches the scan of every block (`scan.rs`) off or back on for the whole process.
#[doc(hidden)]
pub fn use_scan(on: bool) {
    SCAN_ON.store(on, Ordering::Relaxed);
}

const LANES: usize = 16;

/// One block of up to 16 centres of one leaf (their numbers: [`NearestIndex::ids`]).
#[derive(Debug, Clone)]
struct Block {
    /// Live lanes; lanes past `len` are padding.
    len: usize,
}

#[derive(Debug, Clone)]
struct Leaf {
    /// Range of blocks of this leaf.
    blocks: std::ops::Range<usize>,
}

/// Neighbouring leaves under one ball, so that a query far from all of them bounds
/// none of their balls: at 10 000 subclusters in 324 leaves, bounding every leaf ball
/// was 38 % of a search.
#[derive(Debug, Clone)]
struct Group {
    /// Leaves of this group (contiguous in [`NearestIndex::leaves`]).
    leaves: std::ops::Range<usize>,
    /// Blocks of the leaves' balls: local leaf `i` is lane `i % 16` of block
    /// `balls.start + i / 16`; lanes past the group's last leaf are padding.
    balls: std::ops::Range<usize>,
}

/// The search structure over a model's subcluster centres, built once per model state.
#[derive(Debug, Clone)]
pub struct NearestIndex {
    dim: usize,
    len: usize,
    /// Per block: `dim × LANES` values `−2·c`, dimension-major ([`push_block`]).
    block_data: Vec<f32>,
    /// Per block: `‖c‖²` of each lane (+∞ for padding).
    block_norms: Vec<f32>,
    blocks: Vec<Block>,
    /// Per block, 16 lanes: the model's number of the centre in each lane.
    ids: Vec<u32>,
    /// Leaves in group order (the centres keep the model's numbering through
    /// [`NearestIndex::ids`]).
    leaves: Vec<Leaf>,
    groups: Vec<Group>,
    /// Leaf balls in blocks of 16, each group's leaves in whole blocks of their own.
    ball_data: Vec<f32>,
    ball_norms: Vec<f32>,
    /// The leaf balls' blocks as bf16 pairs ([`bf16`]), where the cells are quantized
    /// and the CPU has AVX-512 BF16.
    ball_pairs: Vec<u32>,
    /// Ball radii, one per lane (+∞ for padding).
    ball_radii: Vec<f32>,
    /// Group balls (each holds its leaves' balls) in blocks of 16 groups.
    group_data: Vec<f32>,
    group_norms: Vec<f32>,
    group_radii: Vec<f32>,
    /// Exact centres for the f64 re-scoring, row-major, one row per lane of each block
    /// (zeros in padding lanes): the centres a query's candidates come from were
    /// scored together and lie together.
    centers64: Vec<f64>,
    /// Largest ‖c‖² (sets the f32 rounding margin).
    max_sq_norm: f32,
    /// Per leaf, the blocks that any query near its centre needs ([`cells`]).
    cells: cells::Cells,
    /// The cells' centres in 8-bit codes ([`quantized`]).
    quant: quantized::QuantCells,
    /// `0..blocks`: the list of a scan of every block.
    every_block: Vec<u32>,
    /// Whether the queries no cell takes score every block ([`scan`]) rather than go
    /// through the branch and bound.
    scan_all: bool,
    /// A first guess at each query's leaf ([`route`]), where the 8-bit cells check it.
    router: Option<route::Router>,
}

/// Fills `data`/`norms` with one block of up to 16 vectors, dimension-major, stored as
/// `−2·v` (exact in floating point) so that the kernels score the query rows as they
/// are: `‖v‖² + q·(−2v)` rounds as `‖v‖² − 2q·v` did, without a scaled copy of every
/// query (writing one was ≈ 3 % of a search).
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
            data[base + k * LANES + lane] = -2.0 * x;
            sq += x * x;
        }
        lane_norms[lane] = sq;
    }
    norms.extend_from_slice(&lane_norms);
}

/// A radius computed in f64, rounded up so that f32 bounds built on it stay safe.
fn safe_radius(radius: f64) -> f32 {
    (radius * (1.0 + 1e-6)) as f32 + f32::MIN_POSITIVE
}

/// Squared Euclidean distance in f64, in four chains of sums (building the index
/// computes many: one chain waited on each addition). Only bounds rest on it, and the
/// radii's slack covers any order of summation.
fn dist2_f64(a: &[f64], b: &[f64]) -> f64 {
    sum4(a, b, |x, y| (x - y) * (x - y))
}

/// `‖q‖²` in f32, in eight chains of sums (one chain waited on each addition). The
/// margins cover any order of summation.
#[inline(always)]
fn sq_norm_f32(q: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let chunks = q.chunks_exact(8);
    for (lane, &x) in chunks.remainder().iter().enumerate() {
        acc[lane] += x * x;
    }
    for c in chunks {
        for lane in 0..8 {
            acc[lane] += c[lane] * c[lane];
        }
    }
    acc.iter().sum()
}

/// Squared distance from an exact centre to a query in f64, in eight chains of sums
/// (dimension `k` into chain `k mod 8`, then a fixed tree over the chains): the same
/// rounding on every kernel, and one vector of AVX-512 per eight dimensions (scalar
/// in four chains, this was 18 % of a search at 1 066 centres).
#[inline(always)]
fn dist2_query_f64(c: &[f64], q: &[f32]) -> f64 {
    let len = c.len().min(q.len());
    let (c, q) = (&c[..len], &q[..len]);
    let mut acc = [0.0f64; 8];
    let (cc, qc) = (c.chunks_exact(8), q.chunks_exact(8));
    for (lane, (&a, &b)) in cc.remainder().iter().zip(qc.remainder()).enumerate() {
        let d = a - f64::from(b);
        acc[lane] = d * d;
    }
    for (c8, q8) in cc.zip(qc) {
        for lane in 0..8 {
            let d = c8[lane] - f64::from(q8[lane]);
            acc[lane] += d * d;
        }
    }
    ((acc[0] + acc[4]) + (acc[2] + acc[6])) + ((acc[1] + acc[5]) + (acc[3] + acc[7]))
}

/// A ball around `points` (their mean; radius = the farthest, in f64).
fn ball_of<'a>(dim: usize, points: impl Iterator<Item = &'a [f64]> + Clone) -> (Vec<f64>, f64) {
    let mut center = vec![0.0f64; dim];
    let mut n = 0usize;
    for p in points.clone() {
        n += 1;
        for (c, x) in center.iter_mut().zip(p) {
            *c += x;
        }
    }
    let inv = 1.0 / n.max(1) as f64;
    center.iter_mut().for_each(|c| *c *= inv);
    let radius = points
        .map(|p| dist2_f64(p, &center).sqrt())
        .fold(0.0f64, f64::max);
    (center, radius)
}

/// Centres of one leaf of the index, each with its number in the model.
type Part<'a> = Vec<(u32, &'a ClusteringFeature)>;

/// A ball: centre and radius (f64, not yet rounded up).
type Ball = (Vec<f64>, f64);

/// Splits `leaf` in two around its farthest pair while the halves' balls are less than
/// half as wide as the whole, appending the parts to `out`. (A leaf inside one cluster
/// of latents is not split: in many dimensions its halves are nearly as wide.) A work
/// list, not recursion: a leaf of points at ever doubling distances splits once per
/// point.
fn split_loose<'a>(dim: usize, leaf: Part<'a>, out: &mut Vec<(Part<'a>, Ball)>) {
    let centroids = |part: &Part<'a>| part.iter().map(|(_, cf)| cf.centroid()).collect::<Vec<_>>();
    let mut pending = vec![leaf];
    while let Some(part) = pending.pop() {
        let points = centroids(&part);
        let (center, radius) = ball_of(dim, points.iter().copied());
        if part.len() < 4 {
            out.push((part, (center, radius)));
            continue;
        }
        let farthest = |from: &[f64]| {
            let d: Vec<f64> = points.iter().map(|p| dist2_f64(p, from)).collect();
            (0..d.len()).fold(0, |b, i| if d[i] > d[b] { i } else { b })
        };
        let a = points[farthest(&center)];
        let b = points[farthest(a)];
        let to_b: Vec<bool> = points
            .iter()
            .map(|p| dist2_f64(p, b) < dist2_f64(p, a))
            .collect();
        let (mut left, mut right) = (Vec::new(), Vec::new());
        for (entry, &to_b) in part.iter().zip(&to_b) {
            if to_b {
                right.push(*entry)
            } else {
                left.push(*entry)
            }
        }
        let width = |side: &[(u32, &'a ClusteringFeature)]| {
            ball_of(dim, side.iter().map(|(_, cf)| cf.centroid())).1
        };
        if right.is_empty() || width(&left).max(width(&right)) >= 0.5 * radius {
            out.push((part, (center, radius)));
        } else {
            pending.push(right);
            pending.push(left);
        }
    }
}

/// Leaves per group the grouping aims at: one block of balls each.
const LEAVES_PER_GROUP: usize = LANES;

/// Leaves grouped by one k-means (see [`NearestIndex::build`]).
const KMEANS_LEAVES: usize = 2048;

/// Up to this many leaves, one group: a group layer would bound about as many balls as
/// it saves.
const UNGROUPED_LEAVES: usize = 4 * LANES;

/// Splits the leaf balls into groups of neighbours by a few rounds of k-means seeded
/// with farthest-point picks (deterministic); returns each leaf's group, the groups
/// numbered densely from 0. (Groups of 16 leaves in the leaf chain's order, which
/// costs nothing, made a search at 9 940 centres 1.4× slower: siblings in the CF-tree
/// are not always neighbours.)
fn group_leaves(dim: usize, centers: &[Vec<f64>]) -> Vec<usize> {
    let n = centers.len();
    if n <= UNGROUPED_LEAVES {
        return vec![0; n];
    }
    let k = n.div_ceil(LEAVES_PER_GROUP);
    // Farthest-point seeds, starting from leaf 0.
    let mut seeds: Vec<Vec<f64>> = vec![centers[0].clone()];
    let mut gap: Vec<f64> = centers.iter().map(|c| dist2_f64(c, &seeds[0])).collect();
    while seeds.len() < k {
        let far = (0..n).fold(0, |b, i| if gap[i] > gap[b] { i } else { b });
        seeds.push(centers[far].clone());
        let s = seeds.last().map(Vec::as_slice).unwrap_or_default();
        for (g, c) in gap.iter_mut().zip(centers) {
            *g = g.min(dist2_f64(c, s));
        }
    }
    let mut of = vec![0usize; n];
    for round in 0..4 {
        for (o, c) in of.iter_mut().zip(centers) {
            let mut nearest = (0, f64::INFINITY);
            for (j, seed) in seeds.iter().enumerate() {
                let d = dist2_f64(c, seed);
                if d < nearest.1 {
                    nearest = (j, d);
                }
            }
            *o = nearest.0;
        }
        if round == 3 {
            break;
        }
        let mut sums = vec![vec![0.0f64; dim]; k];
        let mut counts = vec![0usize; k];
        for (&g, c) in of.iter().zip(centers) {
            counts[g] += 1;
            for (s, x) in sums[g].iter_mut().zip(c) {
                *s += x;
            }
        }
        for ((seed, sum), &count) in seeds.iter_mut().zip(sums).zip(&counts) {
            if count > 0 {
                *seed = sum.into_iter().map(|s| s / count as f64).collect();
            }
        }
    }
    // Number the groups that kept leaves densely.
    let mut renumber = vec![usize::MAX; k];
    let mut next = 0;
    for o in of.iter_mut() {
        if renumber[*o] == usize::MAX {
            renumber[*o] = next;
            next += 1;
        }
        *o = renumber[*o];
    }
    of
}

impl NearestIndex {
    /// Builds the index from leaves given as lists of subclusters, in the model's order.
    pub(crate) fn build<'a>(
        dim: usize,
        leaves: impl Iterator<Item = Vec<&'a ClusteringFeature>>,
    ) -> Self {
        let leaves: Vec<Vec<&ClusteringFeature>> = leaves.filter(|l| !l.is_empty()).collect();
        let mut index = NearestIndex {
            dim,
            len: 0,
            block_data: Vec::new(),
            block_norms: Vec::new(),
            blocks: Vec::new(),
            ids: Vec::new(),
            leaves: Vec::new(),
            groups: Vec::new(),
            ball_data: Vec::new(),
            ball_norms: Vec::new(),
            ball_pairs: Vec::new(),
            ball_radii: Vec::new(),
            group_data: Vec::new(),
            group_norms: Vec::new(),
            group_radii: Vec::new(),
            centers64: Vec::new(),
            max_sq_norm: 0.0,
            cells: cells::Cells::default(),
            quant: quantized::QuantCells::default(),
            every_block: Vec::new(),
            scan_all: false,
            router: None,
        };
        // The model's numbering: leaf by leaf in the given order.
        let mut numbered: Vec<Vec<(u32, &ClusteringFeature)>> = Vec::with_capacity(leaves.len());
        for leaf in &leaves {
            let first = index.len;
            for cf in leaf {
                index.max_sq_norm = index.max_sq_norm.max(cf.sq_norm as f32);
            }
            index.len += leaf.len();
            numbered.push(
                leaf.iter()
                    .enumerate()
                    .map(|(i, &cf)| ((first + i) as u32, cf))
                    .collect(),
            );
        }
        // A leaf holding centres of separate clusters (BIRCH's splits can leave one)
        // has a ball that every query near any of them must open: split it.
        let mut parts = Vec::with_capacity(numbered.len());
        for leaf in numbered {
            split_loose(dim, leaf, &mut parts);
        }
        let (leaves, balls): (Vec<Part>, Vec<Ball>) = parts.into_iter().unzip();
        let n_blocks: usize = leaves.iter().map(|l| l.len().div_ceil(LANES)).sum();
        index.blocks.reserve_exact(n_blocks);
        index.ids.reserve_exact(n_blocks * LANES);
        index.block_data.reserve_exact(n_blocks * LANES * dim);
        index.block_norms.reserve_exact(n_blocks * LANES);
        index.centers64.reserve_exact(n_blocks * LANES * dim);
        let centers: Vec<Vec<f64>> = balls.iter().map(|(c, _)| c.clone()).collect();
        // k-means costs leaves × groups; beyond a few thousand leaves it runs on runs
        // of consecutive leaves of the chain (near one another in the CF-tree), so
        // building stays linear in the model's size.
        let mut group_of = Vec::with_capacity(centers.len());
        for run in centers.chunks(KMEANS_LEAVES) {
            let offset = group_of.iter().map(|&g| g + 1).max().unwrap_or(0);
            group_of.extend(group_leaves(dim, run).into_iter().map(|g| g + offset));
        }
        let n_groups = group_of.iter().map(|&g| g + 1).max().unwrap_or(0);
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); n_groups];
        for (leaf, &g) in group_of.iter().enumerate() {
            members[g].push(leaf);
        }
        let mut group_balls: Vec<Vec<f64>> = Vec::with_capacity(n_groups);
        for group in &members {
            let first_leaf = index.leaves.len();
            let first_ball = index.ball_norms.len() / LANES;
            for &leaf in group {
                let first_block = index.blocks.len();
                for chunk in leaves[leaf].chunks(LANES) {
                    index.blocks.push(Block { len: chunk.len() });
                    let mut ids = [u32::MAX; LANES];
                    for (id, &(number, _)) in ids.iter_mut().zip(chunk) {
                        *id = number;
                    }
                    index.ids.extend_from_slice(&ids);
                    for (_, cf) in chunk {
                        index.centers64.extend_from_slice(cf.centroid());
                    }
                    let padded = index.blocks.len() * LANES * dim;
                    index.centers64.resize(padded, 0.0);
                    push_block(
                        &mut index.block_data,
                        &mut index.block_norms,
                        dim,
                        chunk.iter().map(|(_, cf)| cf.centroid()),
                    );
                }
                index.leaves.push(Leaf {
                    blocks: first_block..index.blocks.len(),
                });
            }
            for chunk in group.chunks(LANES) {
                push_block(
                    &mut index.ball_data,
                    &mut index.ball_norms,
                    dim,
                    chunk.iter().map(|&l| balls[l].0.as_slice()),
                );
                let mut radii = [f32::INFINITY; LANES];
                for (r, &l) in radii.iter_mut().zip(chunk) {
                    *r = safe_radius(balls[l].1);
                }
                index.ball_radii.extend_from_slice(&radii);
            }
            index.groups.push(Group {
                leaves: first_leaf..index.leaves.len(),
                balls: first_ball..index.ball_norms.len() / LANES,
            });
            // The group's ball holds every centre of its leaves (the farthest one sets
            // the radius: tighter than the leaf balls' farthest reach).
            let (center, radius) = ball_of(
                dim,
                group
                    .iter()
                    .flat_map(|&l| leaves[l].iter().map(|(_, cf)| cf.centroid())),
            );
            index.group_radii.push(safe_radius(radius));
            group_balls.push(center);
        }
        index
            .group_radii
            .resize(n_groups.div_ceil(LANES) * LANES, f32::INFINITY);
        for chunk in group_balls.chunks(LANES) {
            push_block(
                &mut index.group_data,
                &mut index.group_norms,
                dim,
                chunk.iter().map(Vec::as_slice),
            );
        }
        let (group_balls, leaf_balls) = cells::stored_balls(&index);
        let (cells, lanes) = cells::Cells::build(&index, &group_balls, &leaf_balls);
        index.cells = cells;
        index.quant = quantized::QuantCells::build(&index, &leaf_balls, &lanes);
        // As the 8-bit codes: built only where a kernel can read them.
        if index.quant.len() > 0 && kernels::cpu_has_bf16() {
            index.ball_pairs = bf16::pair_blocks(&index.ball_data, dim);
        }
        if index.quant.len() > 0 && kernels::cpu_has_int8() {
            index.router = index.build_router(&leaf_balls);
        }
        index.every_block = (0..index.blocks.len() as u32).collect();
        index.scan_all = scan::scan_pays(&index, &leaf_balls);
        index
    }

    pub fn len(&self) -> usize {
        self.len
    }

    /// The exact centres of leaf `leaf`, block by block, lane by lane.
    fn leaf_centres(&self, leaf: usize) -> impl Iterator<Item = &[f64]> + '_ {
        let dim = self.dim;
        self.leaves[leaf]
            .blocks
            .clone()
            .flat_map(move |b| (0..self.blocks[b].len).map(move |lane| b * LANES + lane))
            .map(move |at| &self.centers64[at * dim..(at + 1) * dim])
    }

    /// The [`route::Router`] of this index's 8-bit cells, trained on their centres.
    fn build_router(&self, balls: &[Ball]) -> Option<route::Router> {
        let reach2: Vec<f32> = (0..self.leaves.len())
            .map(|leaf| match self.quant.cell(leaf) {
                Some(_) => self.cells.reach2(leaf),
                None => f32::NEG_INFINITY,
            })
            .collect();
        let centres: Vec<Vec<&[f64]>> = (0..self.leaves.len())
            .map(|leaf| self.leaf_centres(leaf).collect())
            .collect();
        route::Router::build(balls, &reach2, &centres)
    }

    /// The depth of the tree that guesses leaves from coordinates ([`route`]); 0
    /// where the index has none.
    #[doc(hidden)]
    pub fn route_depth(&self) -> usize {
        self.router.as_ref().map_or(0, route::Router::depth)
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Number of leaves (groups the search can skip).
    pub fn leaves(&self) -> usize {
        self.leaves.len()
    }

    /// Number of leaves whose cell takes queries (`cells.rs`).
    #[doc(hidden)]
    pub fn leaves_taking_queries(&self) -> usize {
        self.cells.taking()
    }

    /// Whether the queries no cell takes score every block (`scan.rs`).
    #[doc(hidden)]
    pub fn scans_every_block(&self) -> bool {
        self.scan_all
    }

    /// The search of the queries no cell takes: the scan of every block where the
    /// balls prune little, the branch and bound elsewhere.
    #[inline(always)]
    fn search_rest<K: kernels::Kernel>(
        &self,
        queries: &[f32],
        out: &mut [(usize, f64)],
        s: &mut Scratch,
    ) {
        if self.scan_all && SCAN_ON.load(Ordering::Relaxed) {
            prepare(self, queries, s);
            self.scan::<K>(queries, out, s);
        } else {
            self.search_tile::<K>(queries, out, s);
        }
    }

    /// Whether the cell search checks a query's place from its 8-bit code, so that the
    /// tile's `‖q‖²` and margins are not computed up front (they were 7 % of a search
    /// at 1 066 centres).
    #[inline(always)]
    fn lazy_norms<K: kernels::Kernel>(&self) -> bool {
        K::INT8 && self.cells_on() && self.quant.len() > 0
    }

    /// Whether the cell search runs: some cell takes queries and it is not switched off.
    fn cells_on(&self) -> bool {
        self.cells.taking() > 0 && CELLS_ON.load(Ordering::Relaxed)
    }

    /// Number of cells whose centres are also held in 8-bit codes.
    pub fn quantized_cells(&self) -> usize {
        self.quant.len()
    }

    /// Number of groups of leaves (one when there are few leaves).
    pub fn groups(&self) -> usize {
        self.groups.len()
    }

    /// Queries per tile: enough to fill the kernel's groups of queries leaf by leaf,
    /// few enough that the bounds (queries × (groups + a group's leaves)) stay in cache.
    pub(crate) fn tile_size(&self) -> usize {
        if self.cells_on() {
            // Queries of one cell are scored together: the more a tile holds, the
            // fuller their groups. The 8-bit cells read a tile's rows only once
            // (while the leaf is chosen) and take larger tiles better.
            if self.quant.len() > 0 && kernels::int8_runs() {
                let per_cells = QUERIES_PER_CELL * self.quant.len();
                return per_cells.clamp(MIN_QUANT_TILE, QUANT_TILE);
            }
            return CELL_TILE;
        }
        self.general_tile_size()
    }

    /// [`NearestIndex::tile_size`] of the general search.
    fn general_tile_size(&self) -> usize {
        let per_query = self.groups.len() + self.leaves.len().div_ceil(self.groups.len().max(1));
        (40_000 / per_query.max(1)).clamp(8, 4096)
    }

    /// Nearest centres to a tile of queries (row-major, `dim` long): `out[t]` =
    /// (index, Euclidean distance). The index must not be empty. `false` when a query
    /// is not finite, and then `out` holds nothing to rely on (checked here, where the
    /// tile is read anyway: a separate pass over the batch was ≈ 5 % of a search).
    #[must_use]
    pub(crate) fn nearest_tile(
        &self,
        queries: &[f32],
        out: &mut [(usize, f64)],
        scratch: &mut Scratch,
    ) -> bool {
        kernels::dispatch(self, queries, out, scratch)
    }

    /// The search, inlined into one function per instruction set: the queries that
    /// lie in a cell there, the others by the general search, in tiles of its size.
    #[inline(always)]
    fn search<K: kernels::Kernel>(
        &self,
        queries: &[f32],
        out: &mut [(usize, f64)],
        s: &mut Scratch,
    ) -> bool {
        // The 8-bit cells check a query's place from its code (`lazy_norms`): `‖q‖²`
        // and the margin are then needed only where a query meets an f32 cell, and
        // the queries no cell takes (every query that is not finite among them) are
        // checked on their own.
        let lazy = self.lazy_norms::<K>();
        if !lazy && !prepare(self, queries, s) {
            return false;
        }
        if !self.cells_on() {
            self.search_rest::<K>(queries, out, s);
            return true;
        }
        let dim = self.dim;
        self.search_cells::<K>(queries, out, s, lazy);
        if s.rest.is_empty() {
            return true;
        }
        let rest = std::mem::take(&mut s.rest);
        let mut rows = std::mem::take(&mut s.rest_rows);
        let mut found = std::mem::take(&mut s.rest_out);
        rows.clear();
        for &t in &rest {
            rows.extend_from_slice(&queries[t as usize * dim..(t as usize + 1) * dim]);
        }
        if lazy && !rows.iter().all(|x| x.is_finite()) {
            (s.rest, s.rest_rows, s.rest_out) = (rest, rows, found);
            return false;
        }
        found.clear();
        found.resize(rest.len(), (0, 0.0));
        let tile = self.general_tile_size();
        for (qs, found) in rows.chunks(tile * dim).zip(found.chunks_mut(tile)) {
            self.search_rest::<K>(qs, found, s);
        }
        for (&t, &f) in rest.iter().zip(&found) {
            out[t as usize] = f;
        }
        s.rest = rest;
        s.rest_rows = rows;
        s.rest_out = found;
        true
    }

    /// Lanes of `block` whose scores are at most `limit`, as bits (padding lanes never).
    #[inline(always)]
    fn near_lanes<K: kernels::Kernel>(
        &self,
        block: usize,
        scores: &[f32; LANES],
        limit: &[f32; LANES],
    ) -> u32 {
        let len = self.blocks[block].len;
        let live = if len >= 32 {
            u32::MAX
        } else {
            (1u32 << len) - 1
        };
        // SAFETY: `dispatch` picked K for this CPU.
        unsafe { K::le_mask(scores, limit) & live }
    }

    /// Re-scores in f64 the candidates `(query, lane, f32 score)` still within the
    /// margin of their query's best f32 score, keeping in `out` each query's nearest
    /// (squared distance; the lowest index on ties).
    #[inline(always)]
    fn rescore<K: kernels::Kernel>(
        &self,
        queries: &[f32],
        candidates: &[(u32, u32, f32)],
        (best, margin): (&[f32], &[f32]),
        out: &mut [(usize, f64)],
    ) {
        let dim = self.dim;
        for &(t, at, score) in candidates {
            let t = t as usize;
            if score <= best[t] + margin[t] {
                self.keep_nearer::<K>(&queries[t * dim..(t + 1) * dim], at as usize, &mut out[t]);
            }
        }
    }

    /// Scores the centre in lane `at` (`block · 16 + lane`) against `q` in f64 and keeps
    /// it in `found` (model index, squared distance) if it is nearer, or as near with a
    /// lower index: the one exact decision of every path.
    #[inline(always)]
    fn keep_nearer<K: kernels::Kernel>(&self, q: &[f32], at: usize, found: &mut (usize, f64)) {
        let dim = self.dim;
        let c = &self.centers64[at * dim..(at + 1) * dim];
        // SAFETY: `dispatch` picked K for this CPU.
        let d = unsafe { K::dist2(c, q) };
        let idx = self.ids[at] as usize;
        if d < found.1 || (d == found.1 && idx < found.0) {
            *found = (idx, d);
        }
    }

    /// The general search: branch and bound over group and leaf balls.
    #[inline(always)]
    fn search_tile<K: kernels::Kernel>(
        &self,
        queries: &[f32],
        out: &mut [(usize, f64)],
        s: &mut Scratch,
    ) {
        let dim = self.dim;
        let n_queries = queries.len() / dim;
        let n_groups = self.groups.len();
        prepare(self, queries, s);
        s.upper.clear();
        s.upper.resize(n_queries, f32::INFINITY);
        s.all.clear();
        s.all.extend(0..n_queries as u32);
        let mut lower = [[0.0f32; LANES]; GROUP];

        // 1. With several groups, each (query, group) bound from the group balls,
        //    stored group-major, and each query's upper bound from them.
        if n_groups > 1 {
            s.group_bound.clear();
            s.group_bound.resize(n_groups * n_queries, 0.0);
            for b in 0..n_groups.div_ceil(LANES) {
                let data = &self.group_data[b * dim * LANES..(b + 1) * dim * LANES];
                let norms = &self.group_norms[b * LANES..(b + 1) * LANES];
                let radii = &self.group_radii[b * LANES..(b + 1) * LANES];
                let live = (n_groups - b * LANES).min(LANES);
                let all = std::mem::take(&mut s.all);
                for chunk in all.chunks(GROUP) {
                    let rows = group_rows::<GROUP>(queries, dim, chunk.iter().copied());
                    bound_block::<K>(
                        &rows[..chunk.len()],
                        chunk,
                        (data, norms, radii),
                        &s.qn,
                        &s.margin,
                        &mut s.upper,
                        &mut lower,
                    );
                    let at = b * LANES * n_queries + chunk[0] as usize;
                    store_by_lane(
                        &lower[..chunk.len()],
                        live,
                        &mut s.group_bound[at..],
                        n_queries,
                    );
                }
                s.all = all;
            }
        }

        // 2. Group by group, the queries that may have their nearest centre in it, and
        //    their bounds from its leaf balls, stored leaf-major per group.
        s.members.clear();
        s.leaf_bound.clear();
        s.spans.clear();
        for (g, group) in self.groups.iter().enumerate() {
            let first_member = s.members.len();
            if n_groups > 1 {
                let bounds = &s.group_bound[g * n_queries..(g + 1) * n_queries];
                for (c, (b16, u16)) in bounds.chunks(LANES).zip(s.upper.chunks(LANES)).enumerate() {
                    // SAFETY: `dispatch` picked K for this CPU.
                    let mut mask = unsafe { K::le_mask(b16, u16) };
                    while mask != 0 {
                        s.members.push((c * LANES) as u32 + mask.trailing_zeros());
                        mask &= mask - 1;
                    }
                }
            } else {
                s.members.extend(0..n_queries as u32);
            }
            let count = s.members.len() - first_member;
            let first_bound = s.leaf_bound.len();
            let n_leaves = group.leaves.len();
            s.leaf_bound.resize(first_bound + n_leaves * count, 0.0);
            s.spans.push((first_member, count, first_bound));
            let members = std::mem::take(&mut s.members);
            for (c, chunk) in members[first_member..].chunks(GROUP).enumerate() {
                let rows = group_rows::<GROUP>(queries, dim, chunk.iter().copied());
                for (i, b) in group.balls.clone().enumerate() {
                    let data = &self.ball_data[b * dim * LANES..(b + 1) * dim * LANES];
                    let norms = &self.ball_norms[b * LANES..(b + 1) * LANES];
                    let radii = &self.ball_radii[b * LANES..(b + 1) * LANES];
                    bound_block::<K>(
                        &rows[..chunk.len()],
                        chunk,
                        (data, norms, radii),
                        &s.qn,
                        &s.margin,
                        &mut s.upper,
                        &mut lower,
                    );
                    let live = (n_leaves - i * LANES).min(LANES);
                    let at = first_bound + i * LANES * count + c * GROUP;
                    store_by_lane(&lower[..chunk.len()], live, &mut s.leaf_bound[at..], count);
                }
            }
            s.members = members;
        }

        // 3. Leaf by leaf, score the members whose nearest centre it may still hold,
        //    12 at a time. A group's members' limits are gathered into one row first,
        //    so that picking the members a leaf needs is one vector comparison per 16.
        s.best.clear();
        s.best.resize(n_queries, f32::INFINITY);
        s.candidates.clear();
        s.limit.clear();
        s.limit.extend_from_slice(&s.upper);
        for o in out.iter_mut() {
            *o = (usize::MAX, f64::INFINITY);
        }
        let mut chosen = [0u32; GROUP];
        // Apart, so that the compiler knows no store to one moves another.
        let Scratch {
            qn,
            margin,
            members: all_members,
            spans,
            leaf_bound,
            best,
            limit: query_limit,
            member_limit,
            picked,
            leaf_scores,
            candidates,
            ..
        } = s;
        for (group, &(first_member, count, first_bound)) in self.groups.iter().zip(spans.iter()) {
            let members = &all_members[first_member..first_member + count];
            member_limit.clear();
            member_limit.extend(members.iter().map(|&t| query_limit[t as usize]));
            for (i, leaf) in group.leaves.clone().enumerate() {
                // The members that still need this leaf: bound ≤ min(upper, best found
                // + margin). Each member appears once per leaf, so its limit can only
                // change while it is being scored below.
                let bounds = &leaf_bound[first_bound + i * count..][..count];
                picked.clear();
                for (c, (b16, l16)) in bounds
                    .chunks(LANES)
                    .zip(member_limit.chunks(LANES))
                    .enumerate()
                {
                    // SAFETY: `dispatch` picked K for this CPU.
                    let mut mask = unsafe { K::le_mask(b16, l16) };
                    while mask != 0 {
                        picked.push((c * LANES) as u32 + mask.trailing_zeros());
                        mask &= mask - 1;
                    }
                }
                let blocks = self.leaves[leaf].blocks.clone();
                leaf_scores.resize(blocks.len() * GROUP, [0.0; LANES]);
                for chunk in picked.chunks(GROUP) {
                    let group = chunk.len();
                    chosen[..group].copy_from_slice(chunk);
                    let rows = group_rows::<GROUP>(
                        queries,
                        dim,
                        chosen[..group].iter().map(|&j| members[j as usize]),
                    );
                    // Every block of the leaf first, then one decision per query for
                    // the whole leaf (per block, the minimum and the test were ≈ a
                    // third of the scoring's time).
                    for (b, block) in blocks.clone().enumerate() {
                        let data = &self.block_data[block * dim * LANES..(block + 1) * dim * LANES];
                        let norms = &self.block_norms[block * LANES..(block + 1) * LANES];
                        let out = &mut leaf_scores[b * GROUP..b * GROUP + group];
                        // SAFETY: `dispatch` picked K for this CPU; blocks hold dim × 16 values.
                        unsafe { K::score(&rows[..group], data, norms, out) };
                    }
                    for (jj, &j) in chosen[..group].iter().enumerate() {
                        let t = members[j as usize] as usize;
                        let m = margin[t];
                        // Padding lanes score +∞, so the minimum needs no mask.
                        // SAFETY: `dispatch` picked K for this CPU.
                        let leaf_min = unsafe { K::min_strided(leaf_scores, jj, GROUP) };
                        if leaf_min > best[t] + m {
                            continue;
                        }
                        let now = best[t].min(leaf_min);
                        best[t] = now;
                        let limit = &mut member_limit[j as usize];
                        *limit = limit.min(now + qn[t] + m);
                        for (b, block) in blocks.clone().enumerate() {
                            let sc = &leaf_scores[b * GROUP + jj];
                            let mut near = self.near_lanes::<K>(block, sc, &[now + m; LANES]);
                            while near != 0 {
                                let lane = near.trailing_zeros() as usize;
                                near &= near - 1;
                                candidates.push((
                                    t as u32,
                                    (block * LANES + lane) as u32,
                                    sc[lane],
                                ));
                            }
                        }
                    }
                }
            }
            for (&t, &limit) in members.iter().zip(member_limit.iter()) {
                query_limit[t as usize] = limit;
            }
            // 4. Exact re-scoring of this group's candidates that may still be the
            //    nearest, while their centres are still in cache. (A later group can
            //    only lower a best score, so a candidate dropped here stays dropped.)
            self.rescore::<K>(queries, candidates, (best, margin), out);
            candidates.clear();
        }

        for o in out.iter_mut() {
            o.1 = o.1.sqrt();
        }
    }
}

/// Bounds from 16 balls for a group of queries: the squared lower bound of each
/// (query, ball) pair into `lower`, and each query's upper bound lowered.
#[inline(always)]
fn bound_block<K: kernels::Kernel>(
    rows: &[&[f32]],
    members: &[u32],
    (data, norms, radii): (&[f32], &[f32], &[f32]),
    qn: &[f32],
    margin: &[f32],
    upper: &mut [f32],
    lower: &mut [[f32; LANES]; GROUP],
) {
    let mut scores = [[0.0f32; LANES]; GROUP];
    let group = rows.len();
    // SAFETY: `dispatch` picked K for this CPU; blocks hold dim × 16 values.
    unsafe { K::score(rows, data, norms, &mut scores[..group]) };
    for (j, (sc, lower)) in scores[..group].iter().zip(lower.iter_mut()).enumerate() {
        let t = members[j] as usize;
        // SAFETY: `dispatch` picked K for this CPU.
        let reach = unsafe { K::ball_bounds(sc, qn[t], margin[t], radii, lower) };
        upper[t] = upper[t].min(reach);
    }
}

/// Writes lane `lane < live` of each query's bounds into row `lane` of `bounds` (rows
/// `stride` apart, one value per query): each ball's row gets neighbouring values, one
/// cache line, where writing query by query touched 16 lines per query.
#[inline(always)]
fn store_by_lane(lower: &[[f32; LANES]], live: usize, bounds: &mut [f32], stride: usize) {
    for lane in 0..live {
        let row = &mut bounds[lane * stride..][..lower.len()];
        for (dst, lower) in row.iter_mut().zip(lower) {
            *dst = lower[lane];
        }
    }
}

/// Queries scored together against one block (two passes of AVX2's 6; AVX-512 takes
/// 8 and 4).
const GROUP: usize = 12;

/// The most queries one call of a kernel scores.
const MAX_ROWS: usize = if GROUP > cells::CELL_ROWS {
    GROUP
} else {
    cells::CELL_ROWS
};

/// Queries per tile when cells take queries.
const CELL_TILE: usize = 2048;

/// Most queries per tile when 8-bit cells take queries: against 2 048 (both 8-bit,
/// alternating), 1.11× at 9 940 centres by min (1.27× by median), 1.7× at 19 999,
/// 1.0× at 1 066; 16 384 was 1.22× better by min at 19 999 but 0.85× by median at
/// 9 940.
const QUANT_TILE: usize = 8192;

/// Queries per 8-bit cell that a tile aims at (from [`MIN_QUANT_TILE`] to
/// [`QUANT_TILE`]): enough for full passes of the kernel, and no more, so that the
/// threads share many tiles evenly (one thread ran as fast with any of them). At
/// 1 066 centres in 35 cells, with two threads, per round: 2 240 queries against
/// 8 192 1.07×, 1 120 against 2 240 1.09×, 560 against 1 120 1.05× but spread
/// 0.88–1.09×; at 9 940 centres 4 096 against 8 192 0.91×.
const QUERIES_PER_CELL: usize = 32;
const MIN_QUANT_TILE: usize = 1024;

/// The `‖q‖²` and rounding margin of each query of a tile into `s`; `false` if a
/// query is not finite (then `‖q‖²` is not either, or overflowed).
#[inline(always)]
fn prepare(index: &NearestIndex, queries: &[f32], s: &mut Scratch) -> bool {
    let dim = index.dim;
    s.qn.clear();
    s.margin.clear();
    let mut finite = true;
    for q in queries.chunks_exact(dim) {
        let (qn, margin) = index.norm_and_margin(q);
        if !qn.is_finite() {
            finite &= q.iter().all(|x| x.is_finite());
        }
        s.qn.push(qn);
        s.margin.push(margin);
    }
    finite
}

impl NearestIndex {
    /// `‖q‖²` in f32 and the rounding margin of `q`'s f32 scores.
    #[inline(always)]
    fn norm_and_margin(&self, q: &[f32]) -> (f32, f32) {
        let qn = sq_norm_f32(q);
        // Rounding of ‖c‖² − 2q·c in f32 stays below (dim + 2)·u·(‖q‖² + ‖c‖²)
        // with the unit roundoff u = 2⁻²⁴; take 4× that. (It also covers rounding
        // the balls' centres, means of centres, to f32: < 1 % of it.)
        let dim = self.dim as f32;
        let margin = 4.0 * (dim + 4.0) * f32::EPSILON * (qn + self.max_sq_norm) + f32::MIN_POSITIVE;
        (qn, margin)
    }
}

/// The rows of the given queries of a tile (at most `N`).
#[inline(always)]
fn group_rows<const N: usize>(
    queries: &[f32],
    dim: usize,
    members: impl Iterator<Item = u32>,
) -> [&[f32]; N] {
    let mut rows: [&[f32]; N] = [&[]; N];
    for (row, t) in rows.iter_mut().zip(members) {
        let t = t as usize;
        *row = &queries[t * dim..(t + 1) * dim];
    }
    rows
}

/// Per-thread buffers, so a tile allocates nothing once warm.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// Whether only the answers' indices are wanted: where the 8-bit bounds leave one
    /// candidate, its distance is then not computed (left at 0).
    pub(crate) labels_only: bool,
    qn: Vec<f32>,
    margin: Vec<f32>,
    /// Every query of the tile, by number.
    all: Vec<u32>,
    /// `[group][query]`: lower bounds from the group balls.
    group_bound: Vec<f32>,
    upper: Vec<f32>,
    /// Per group, back to back: the queries that may need it.
    members: Vec<u32>,
    /// Per group: (first member, member count, first leaf bound).
    spans: Vec<(usize, usize, usize)>,
    /// Per group, `[leaf][member]`: lower bounds from the leaf balls.
    leaf_bound: Vec<f32>,
    best: Vec<f32>,
    /// Per query: the largest leaf bound that can still matter.
    limit: Vec<f32>,
    /// The limits of the group being searched, by member.
    member_limit: Vec<f32>,
    /// The members a leaf needs, by position among the group's members.
    picked: Vec<u32>,
    /// `[block of the leaf][query of the group]`: the scores of one leaf.
    leaf_scores: Vec<[f32; LANES]>,
    candidates: Vec<(u32, u32, f32)>,
    /// Per query: the group whose ball centre is nearest ([`cells`]).
    group_of: Vec<u32>,
    /// Per query: the leaf whose cell takes it (`u32::MAX`: none).
    cell_of: Vec<u32>,
    /// Queries sorted by group, then by cell, with each bucket's start.
    order: Vec<u32>,
    starts: Vec<u32>,
    next: Vec<u32>,
    /// A chunk of queries as bf16 pairs ([`bf16`]).
    pairs: Vec<u32>,
    /// Per query of the tile, its 8-bit code relative to its cell's centre, where the
    /// cell is quantized ([`quantized`]).
    codes: Vec<u8>,
    quantized: Vec<quantized::Quantized>,
    /// The queries whose leaf the router did not guess ([`route`]).
    pending: Vec<u32>,
    /// The queries no cell takes, their rows and their answers.
    rest: Vec<u32>,
    rest_rows: Vec<f32>,
    rest_out: Vec<(usize, f64)>,
}

mod bf16;
mod cells;
mod kernels;
mod quantized;
mod route;
mod scan;
