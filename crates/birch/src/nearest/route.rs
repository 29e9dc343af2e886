//! A first guess at a query's leaf from a few comparisons of its coordinates.
//!
//! A query of an 8-bit cell only has to lie within the cell's reach of its leaf's ball
//! centre, which its code checks rigorously ([`super::cells`]); which leaf it tries
//! need not be the nearest. Scoring every leaf ball in bf16 was a quarter of a search
//! at 1 066 centres (38 leaves: 48 multiply-adds per query). On clustered data an
//! axis-aligned tree over the leaf ball centres finds a leaf that holds the query in a
//! handful of comparisons: each node splits its leaves at the threshold of one
//! coordinate that the fewest of their own centres cross. A query the guess fails
//! (its code puts it outside the leaf's reach) takes the bf16 choice as before, so
//! the guess costs the answers nothing; where it fails for too many of the model's
//! own centres, the index builds none.

use super::{dist2_f64, Ball};

/// Most centres per leaf that train the tree (evenly spread over the leaf), and most
/// in all (at least two per leaf): at 1 066 centres in 38 leaves, 4 per leaf left 7 %
/// of the queries unguessed, 16 left 2 %.
const TRAINING_PER_LEAF: usize = 16;
const MAX_TRAINING: usize = 2048;

/// Dimensions a node tries to split along: those its leaves' centres spread most in.
const DIMS_PER_NODE: usize = 8;

/// A tree is kept only if at least this share of its training centres land in a leaf
/// whose reach holds them.
const MIN_SUCCESS: f64 = 0.9;

/// Leaves up to which a tree is built. Beyond, groups of leaves already make the leaf
/// choice a small part of a search while the tree's training grows with the leaves:
/// at 9 940 centres in 324 leaves it took ≈ 30 ms of a ≈ 100 ms build.
const MAX_LEAVES: usize = 256;

/// Deepest tree kept: the tree is stepped in its complete form ([`Router`]), `2^depth`
/// slots; a balanced tree over [`MAX_LEAVES`] leaves is 8 or 9 deep.
const MAX_DEPTH: usize = 11;

/// Deepest tree whose every node's comparison fits a 64-bit mask ([`Router::route_avx512`]).
const VECTOR_DEPTH: usize = 6;

/// One node while the tree is built: it sends a query `q` to
/// `children[(q[dim] ≥ threshold)]`; a leaf's node holds its leaf.
#[derive(Debug, Clone, Copy)]
enum Node {
    Split {
        dim: u32,
        threshold: f32,
        children: [u32; 2],
    },
    Leaf(u32),
}

/// The tree in complete form, `depth` levels of splits, the root first: slot `i`'s
/// children are slots `2i + 1` (`q[dim] < threshold`, or not comparable) and `2i + 2`,
/// and after `depth` steps slot `2^depth − 1 + j` holds the leaf `leaves[j]`. A leaf
/// reached higher up fills every slot below it (threshold +∞), so that all queries
/// take the same steps with no table of children, and every node's comparison can be
/// made at once ([`Router::route_avx512`]; walking nodes by their pointers, each
/// query's steps a chain of loads, was a fifth of a search at 1 066 centres).
#[derive(Debug, Clone, Default)]
pub(super) struct Router {
    dims: Vec<u32>,
    thresholds: Vec<f32>,
    leaves: Vec<u32>,
    /// Steps from the root to the bottom.
    depth: usize,
    /// The largest dimension a node compares.
    max_dim: usize,
}

/// The tree as it is built, before [`Router::complete`].
#[derive(Debug, Default)]
struct Building {
    nodes: Vec<Node>,
    depth: usize,
    max_dim: usize,
}

/// One training centre: its coordinates (f64, exact) and its own leaf.
struct Sample<'a> {
    point: &'a [f64],
    leaf: usize,
}

impl Router {
    /// A tree over the leaves with balls `balls` that take queries within `reach2`
    /// (squared, −∞ for none) of their centres, trained on each leaf's `centres`;
    /// `None` where it would guess too badly or the leaves are too many.
    pub(super) fn build(balls: &[Ball], reach2: &[f32], centres: &[Vec<&[f64]>]) -> Option<Router> {
        let n = balls.len();
        if !(2..=MAX_LEAVES).contains(&n) {
            return None;
        }
        let per_leaf = (MAX_TRAINING / n).clamp(2, TRAINING_PER_LEAF);
        let mut samples = Vec::new();
        for (leaf, points) in centres.iter().enumerate() {
            let step = points.len().div_ceil(per_leaf).max(1);
            samples.extend(
                points
                    .iter()
                    .step_by(step)
                    .map(|&point| Sample { point, leaf }),
            );
        }
        let mut tree = Building::default();
        tree.split(balls, (0..n).collect(), samples.iter().collect(), 0);
        if tree.depth > MAX_DEPTH {
            return None;
        }
        let router = Router::complete(&tree);
        let takes = |leaf: usize, p: &[f64]| {
            let r2 = f64::from(reach2[leaf]);
            r2 > 0.0 && dist2_f64(p, &balls[leaf].0) <= r2
        };
        let landed = samples
            .iter()
            .filter(|s| takes(router.route_f64(s.point), s.point))
            .count();
        (landed as f64 >= MIN_SUCCESS * samples.len() as f64).then_some(router)
    }

    /// The complete form of `tree`.
    fn complete(tree: &Building) -> Router {
        let depth = tree.depth;
        let inner = (1usize << depth) - 1;
        // Padded for the vector walk's four registers of 16 nodes.
        let slots = if depth <= VECTOR_DEPTH { 64 } else { inner };
        let mut router = Router {
            dims: vec![0; slots],
            thresholds: vec![f32::INFINITY; slots],
            leaves: vec![0; inner + 1],
            depth,
            max_dim: tree.max_dim,
        };
        // (node, slot, level), from the root.
        let mut todo = vec![(0usize, 0usize, 0usize)];
        while let Some((node, slot, level)) = todo.pop() {
            // `depth` is the deepest leaf's: every node there is a leaf.
            if level == depth {
                if let Node::Leaf(leaf) = tree.nodes[node] {
                    router.leaves[slot - inner] = leaf;
                }
                continue;
            }
            let children = match tree.nodes[node] {
                Node::Split {
                    dim,
                    threshold,
                    children,
                } => {
                    router.dims[slot] = dim;
                    router.thresholds[slot] = threshold;
                    children
                }
                Node::Leaf(_) => [node as u32; 2],
            };
            todo.push((children[0] as usize, 2 * slot + 1, level + 1));
            todo.push((children[1] as usize, 2 * slot + 2, level + 1));
        }
        router
    }

    /// The leaf the tree sends a query to, its coordinates `x(k)` (a non-finite
    /// coordinate goes left).
    #[inline(always)]
    fn route_one(&self, x: impl Fn(usize) -> f32) -> usize {
        let mut slot = 0;
        for _ in 0..self.depth {
            let right = x(self.dims[slot] as usize) >= self.thresholds[slot];
            slot = 2 * slot + 1 + usize::from(right);
        }
        self.leaves[slot + 1 - self.leaves.len()] as usize
    }

    /// The leaf the tree sends `q` to, for the training centres (compared as the
    /// queries are, in f32).
    fn route_f64(&self, q: &[f64]) -> usize {
        self.route_one(|k| q[k] as f32)
    }

    /// The leaves the tree sends queries `first..first + n` (`n` ≤ 16) of the tile
    /// `queries` (rows of `dim`) to, into `out`, one query at a time.
    pub(super) fn route_portable(
        &self,
        queries: &[f32],
        dim: usize,
        first: usize,
        n: usize,
        out: &mut [u32; 16],
    ) {
        for (j, o) in out.iter_mut().enumerate().take(n) {
            let q = &queries[(first + j) * dim..(first + j + 1) * dim];
            *o = self.route_one(|k| q[k]) as u32;
        }
    }

    /// [`Router::route_portable`] with AVX-512, for trees of at most [`VECTOR_DEPTH`]
    /// levels over the first 32 coordinates (others one query at a time): a query's
    /// 32 coordinates in two registers give every node's comparison at once (a
    /// permutation of them by the nodes' dimensions against the thresholds, 16 nodes
    /// per instruction), and the walk down reads its bits. (Gathering one coordinate
    /// per level for 16 queries, each level waiting on the one above, was slower than
    /// the nodes' chains of loads.)
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    pub(super) unsafe fn route_avx512(
        &self,
        queries: &[f32],
        dim: usize,
        first: usize,
        n: usize,
        out: &mut [u32; 16],
    ) {
        use std::arch::x86_64::*;
        if self.depth > VECTOR_DEPTH || self.max_dim >= 32 {
            return self.route_portable(queries, dim, first, n, out);
        }
        let n = n.min(16);
        let inner = (1usize << self.depth) - 1;
        assert!(
            (first + n) * dim <= queries.len()
                && dim > self.max_dim
                && self.dims.len() >= 64
                && self.thresholds.len() >= 64
                && self.leaves.len() == inner + 1
        );
        // SAFETY: AVX-512F guaranteed by the caller; the tables hold 64 entries, the
        // loads are masked to the rows' `dim` values (asserted above), the walk ends
        // within `inner..2·inner + 1`.
        unsafe {
            let mut dims = [_mm512_setzero_si512(); 4];
            let mut thresholds = [_mm512_setzero_ps(); 4];
            for v in 0..4 {
                dims[v] = _mm512_loadu_si512(self.dims.as_ptr().add(16 * v).cast());
                thresholds[v] = _mm512_loadu_ps(self.thresholds.as_ptr().add(16 * v));
            }
            let low = super::quantized::tail_mask(0, dim);
            let high = super::quantized::tail_mask(16, dim);
            for (j, o) in out.iter_mut().enumerate().take(n) {
                let row = queries.as_ptr().add((first + j) * dim);
                // Past the row (`dim` < 17) only where the mask reads nothing.
                let lo = _mm512_maskz_loadu_ps(low, row);
                let hi = _mm512_maskz_loadu_ps(high, row.wrapping_add(16));
                let mut right = 0u64;
                for v in 0..4 {
                    let x = _mm512_permutex2var_ps(lo, dims[v], hi);
                    // Ordered: a NaN coordinate goes left, as `>=` sends it.
                    let k = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(x, thresholds[v]);
                    right |= u64::from(k) << (16 * v);
                }
                let mut slot = 0usize;
                for _ in 0..self.depth {
                    slot = 2 * slot + 1 + ((right >> slot) & 1) as usize;
                }
                *o = *self.leaves.get_unchecked(slot - inner);
            }
        }
    }

    /// Steps from the root to the bottom.
    pub(super) fn depth(&self) -> usize {
        self.depth
    }
}

impl Building {
    /// A node of `leaf`.
    fn push_leaf(&mut self, leaf: usize) -> u32 {
        self.nodes.push(Node::Leaf(leaf as u32));
        (self.nodes.len() - 1) as u32
    }

    /// Builds the subtree over `leaves` (at least one) from the training centres
    /// `samples` that reached it, `depth` steps below the root; returns its node.
    fn split(
        &mut self,
        balls: &[Ball],
        leaves: Vec<usize>,
        samples: Vec<&Sample>,
        depth: usize,
    ) -> u32 {
        self.depth = self.depth.max(depth);
        if leaves.len() == 1 {
            return self.push_leaf(leaves[0]);
        }
        // The dimensions along which the leaves' centres spread most: a split along
        // any other rarely does better, and each one tried sorts the node's spans.
        let dim = balls[leaves[0]].0.len();
        let spread = |k: usize| {
            let (lo, hi) = leaves
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &l| {
                    (lo.min(balls[l].0[k]), hi.max(balls[l].0[k]))
                });
            hi - lo
        };
        let mut dims: Vec<(f64, usize)> = (0..dim).map(|k| (spread(k), k)).collect();
        dims.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let best = dims
            .iter()
            .take(DIMS_PER_NODE)
            .filter_map(|&(_, k)| {
                best_cut(balls, &leaves, &samples, k).map(|(c, im, t)| (c, im, k, t))
            })
            .min_by(|a, b| (a.0, a.1, a.2).cmp(&(b.0, b.1, b.2)));
        let Some((_, _, k, threshold)) = best else {
            // Every leaf centre the same: any of them.
            return self.push_leaf(leaves[0]);
        };
        let threshold = threshold as f32;
        let high = |x: f64| x as f32 >= threshold;
        let node = self.nodes.len();
        self.max_dim = self.max_dim.max(k);
        self.nodes.push(Node::Leaf(0));
        let (right, left): (Vec<usize>, Vec<usize>) =
            leaves.into_iter().partition(|&l| high(balls[l].0[k]));
        let (right_s, left_s): (Vec<&Sample>, Vec<&Sample>) =
            samples.into_iter().partition(|s| high(s.point[k]));
        let l = self.split(balls, left, left_s, depth + 1);
        let r = self.split(balls, right, right_s, depth + 1);
        self.nodes[node] = Node::Split {
            dim: k as u32,
            threshold,
            children: [l, r],
        };
        node as u32
    }
}

/// The best threshold of dimension `k` between neighbouring ball centres of `leaves`:
/// the fewest of the node's training centres `samples` on the other side from their
/// own leaf's centre, then the most even split; `(crossing, imbalance, threshold)`.
/// Each side keeps at least a quarter of the leaves, so that the tree stays shallow
/// (every query takes as many steps as the deepest leaf: peeling one leaf off at a
/// time, a tree over 324 leaves was 27 deep).
fn best_cut(
    balls: &[Ball],
    leaves: &[usize],
    samples: &[&Sample],
    k: usize,
) -> Option<(usize, usize, f64)> {
    let mut centres: Vec<f64> = leaves.iter().map(|&l| balls[l].0[k]).collect();
    centres.sort_unstable_by(f64::total_cmp);
    // A centre crosses a threshold between its own coordinate and its leaf's: a sweep
    // counts them at every threshold between neighbouring leaves.
    let mut spans: Vec<(f64, i32)> = Vec::with_capacity(2 * samples.len());
    for s in samples {
        let (x, c) = (s.point[k], balls[s.leaf].0[k]);
        if x != c {
            spans.push((x.min(c), 1));
            spans.push((x.max(c), -1));
        }
    }
    spans.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let n = centres.len();
    let least = (n / 4).max(1);
    let (mut next, mut crossing) = (0, 0i64);
    let mut best: Option<(usize, usize, f64)> = None;
    for cut in least..=n - least {
        let (lo, hi) = (centres[cut - 1], centres[cut]);
        if lo == hi {
            continue;
        }
        let threshold = 0.5 * (lo + hi);
        while next < spans.len() && spans[next].0 < threshold {
            crossing += i64::from(spans[next].1);
            next += 1;
        }
        let candidate = (crossing.max(0) as usize, (2 * cut).abs_diff(n));
        if best.is_none_or(|(c, im, _)| candidate < (c, im)) {
            best = Some((candidate.0, candidate.1, threshold));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::Rng;

    /// `leaves` leaves of `per_leaf` centres each in `dim` dimensions, the leaves' own
    /// centres `apart` from each other: balls, `R²` (1.5× the farthest centre, as the
    /// cells take queries) and the centres.
    fn leaves(rng: &mut Rng, n: usize, per_leaf: usize, dim: usize, apart: f64) -> Training {
        let mut balls = Vec::new();
        let mut reach2 = Vec::new();
        let mut centres = Vec::new();
        for _ in 0..n {
            let m: Vec<f64> = (0..dim).map(|_| rng.normal() * apart).collect();
            let points: Vec<Vec<f64>> = (0..per_leaf)
                .map(|_| m.iter().map(|x| x + rng.normal() * 0.1).collect())
                .collect();
            let far = points
                .iter()
                .map(|p| dist2_f64(p, &m).sqrt())
                .fold(0.0, f64::max);
            reach2.push(((1.5 * far) * (1.5 * far)) as f32);
            balls.push((m, far));
            centres.push(points);
        }
        Training {
            balls,
            reach2,
            centres,
        }
    }

    struct Training {
        balls: Vec<Ball>,
        reach2: Vec<f32>,
        centres: Vec<Vec<Vec<f64>>>,
    }

    impl Training {
        fn router(&self) -> Option<Router> {
            let centres: Vec<Vec<&[f64]>> = self
                .centres
                .iter()
                .map(|l| l.iter().map(Vec::as_slice).collect())
                .collect();
            Router::build(&self.balls, &self.reach2, &centres)
        }
    }

    #[test]
    fn separate_leaves_are_found_in_few_steps() {
        let mut rng = Rng::new(5);
        let t = leaves(&mut rng, 40, 20, 16, 3.0);
        let router = t.router().expect("a tree over well separated leaves");
        // Balanced to a quarter at least: 40 leaves in at most log_{4/3}(40) < 13.
        assert!(
            router.depth() >= 6 && router.depth() < 13,
            "depth {}",
            router.depth()
        );
        // Queries near each leaf's centre (f32, as searched) land in a leaf that
        // takes them.
        let mut landed = 0;
        let mut total = 0;
        for (ball, &r2) in t.balls.iter().zip(&t.reach2) {
            let rows: Vec<Vec<f32>> = (0..16)
                .map(|_| {
                    ball.0
                        .iter()
                        .map(|x| (x + rng.normal() * 0.05) as f32)
                        .collect()
                })
                .collect();
            let out = routed(&router, &rows);
            for (row, &leaf) in rows.iter().zip(&out) {
                let q: Vec<f64> = row.iter().map(|&x| f64::from(x)).collect();
                total += 1;
                landed += usize::from(dist2_f64(&q, &t.balls[leaf].0) <= f64::from(r2));
            }
        }
        assert!(landed * 100 >= 99 * total, "{landed} of {total}");
    }

    #[test]
    fn no_tree_where_it_cannot_guess() {
        let mut rng = Rng::new(6);
        // One leaf: nothing to choose.
        assert!(leaves(&mut rng, 1, 10, 8, 3.0).router().is_none());
        // Leaves that take no queries: every guess fails.
        let mut none = leaves(&mut rng, 10, 10, 8, 3.0);
        none.reach2.fill(f32::NEG_INFINITY);
        assert!(none.router().is_none());
        // Leaves on top of each other, each reaching only its own centres: the
        // guesses fail too often.
        let mut tight = leaves(&mut rng, 30, 10, 8, 0.01);
        tight.reach2.fill(1e-6);
        assert!(tight.router().is_none());
        // Too many leaves to be worth a tree.
        assert!(leaves(&mut rng, MAX_LEAVES + 1, 2, 2, 3.0)
            .router()
            .is_none());
    }

    #[test]
    fn queries_that_are_not_finite_still_reach_a_leaf() {
        let mut rng = Rng::new(7);
        let t = leaves(&mut rng, 12, 10, 4, 3.0);
        let router = t.router().expect("a tree");
        let rows = vec![
            vec![f32::NAN; 4],
            vec![f32::INFINITY; 4],
            vec![f32::NEG_INFINITY; 4],
        ];
        let out = routed(&router, &rows);
        assert!(out.iter().all(|&leaf| leaf < 12), "{out:?}");
    }

    /// The leaves `router` sends `rows` to (at most 16), one query at a time and, where
    /// the CPU has AVX-512, 16 at once, which must agree; every leaf one of the tree's.
    fn routed(router: &Router, rows: &[Vec<f32>]) -> Vec<usize> {
        let dim = rows[0].len();
        let tile: Vec<f32> = rows.iter().flatten().copied().collect();
        let n = rows.len();
        // From every start within the tile, so that the gathers' row offsets vary.
        let mut first_out = None;
        for first in 0..n {
            let mut out = [u32::MAX; 16];
            router.route_portable(&tile, dim, first, n - first, &mut out);
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx512f") {
                let mut vector = [u32::MAX; 16];
                // SAFETY: the CPU has AVX-512F (checked).
                unsafe { router.route_avx512(&tile, dim, first, n - first, &mut vector) };
                assert_eq!(vector, out, "from {first}");
            }
            first_out.get_or_insert(out);
        }
        let out = first_out.expect("rows");
        out[..n].iter().map(|&l| l as usize).collect()
    }

    #[test]
    fn the_complete_form_routes_as_the_tree_it_was_built_from() {
        let mut rng = Rng::new(8);
        for (n, dim) in [(2, 3), (5, 8), (37, 16), (120, 32)] {
            let t = leaves(&mut rng, n, 12, dim, 3.0);
            let centres: Vec<Vec<&[f64]>> = t
                .centres
                .iter()
                .map(|l| l.iter().map(Vec::as_slice).collect())
                .collect();
            let samples: Vec<Sample> = centres
                .iter()
                .enumerate()
                .flat_map(|(leaf, ps)| ps.iter().map(move |&point| Sample { point, leaf }))
                .collect();
            let mut tree = Building::default();
            tree.split(&t.balls, (0..n).collect(), samples.iter().collect(), 0);
            let router = Router::complete(&tree);
            assert_eq!(router.depth(), tree.depth);
            // Walking the nodes as built against the complete form, on queries near
            // the leaves and far off.
            let walk = |q: &[f32]| {
                let mut at = 0;
                loop {
                    match tree.nodes[at] {
                        Node::Split {
                            dim,
                            threshold,
                            children,
                        } => at = children[usize::from(q[dim as usize] >= threshold)] as usize,
                        Node::Leaf(leaf) => return leaf as usize,
                    }
                }
            };
            for _ in 0..20 {
                let rows: Vec<Vec<f32>> = (0..16)
                    .map(|j| {
                        let ball = &t.balls[j % n].0;
                        let spread = if j % 3 == 0 { 5.0 } else { 0.2 };
                        ball.iter()
                            .map(|x| (x + rng.normal() * spread) as f32)
                            .collect()
                    })
                    .collect();
                let out = routed(&router, &rows);
                for (row, leaf) in rows.iter().zip(out) {
                    assert_eq!(leaf, walk(row), "{n} leaves in {dim} dimensions");
                }
            }
        }
    }
}
