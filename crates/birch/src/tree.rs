//! The CF-tree: nodes of up to `branching_factor` entries, leaves chained in a list.
//!
//! Insertion and splitting follow scikit-learn's `_CFNode.insert_cf_subcluster` and
//! `_split_node` decision for decision, so the same samples in the same order give the
//! same subclusters in the same order. Nodes live in an arena (`Vec<Node>`); a split
//! reuses the split node's slot for its first half, so the leaf chain only needs the
//! second half linked in after it.

use serde::{Deserialize, Serialize};

use crate::cf::ClusteringFeature;
use crate::closest::Mirror;

/// How many entries ahead a split asks for linear sums: enough to overlap the misses,
/// few enough for the CPU's queue of outstanding ones.
const PREFETCH_AHEAD: usize = 6;

/// Subclusters from which a leaf's spreads are seldom in cache when a sample reaches
/// it, so that asking for them ahead of the leaf's search pays: at 20 000 (threshold
/// 0.5) it saved 3–10 % of an insertion, at 1 066 (threshold 1.67) it cost 3–5 %.
const COLD_TREE: usize = 4096;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Entry {
    pub cf: ClusteringFeature,
    pub child: Option<usize>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct Node {
    pub is_leaf: bool,
    pub entries: Vec<Entry>,
    pub prev_leaf: Option<usize>,
    pub next_leaf: Option<usize>,
    /// The entries' centroids laid out for the closest-entry search (derived data:
    /// not saved, rebuilt on load).
    #[serde(skip)]
    mirror: Mirror,
}

impl PartialEq for Node {
    fn eq(&self, other: &Self) -> bool {
        self.is_leaf == other.is_leaf
            && self.entries == other.entries
            && self.prev_leaf == other.prev_leaf
            && self.next_leaf == other.next_leaf
    }
}

impl Node {
    fn new(is_leaf: bool, dim: usize, capacity: usize) -> Self {
        Self {
            is_leaf,
            entries: Vec::with_capacity(capacity),
            prev_leaf: None,
            next_leaf: None,
            mirror: Mirror::with_capacity(dim, capacity),
        }
    }

    #[inline(always)]
    fn push(&mut self, entry: Entry) {
        self.mirror.set(self.entries.len(), &entry.cf);
        self.entries.push(entry);
    }

    #[inline(always)]
    fn refresh(&mut self, i: usize) {
        self.mirror.set(i, &self.entries[i].cf);
    }

    fn rebuild_mirror(&mut self, dim: usize) {
        self.mirror = Mirror::with_capacity(dim, self.entries.len());
        for i in 0..self.entries.len() {
            self.refresh(i);
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct CfTree {
    pub dim: usize,
    pub threshold: f64,
    pub branching_factor: usize,
    pub nodes: Vec<Node>,
    pub root: usize,
    pub first_leaf: usize,
    /// Number of leaf entries (the subclusters).
    pub subclusters: usize,
    /// Buffers of insertion and splits, kept between calls (a leaf split every few
    /// dozen inserts allocated, zeroed and freed ≈ 20 KB).
    #[serde(skip)]
    scratch: Scratch,
}

/// Buffers with no meaning between calls: equal whatever they hold.
#[derive(Debug, Clone, Default)]
struct Scratch {
    /// The insertion's path from the root: each node and the entry it descended by.
    path: Vec<(usize, usize)>,
    /// The split's f32 distance triangle.
    triangle: Vec<f32>,
    /// Which entries go to the first half.
    to_first: Vec<bool>,
    /// The split node's mirror while its rows are copied to the halves' (swapped with
    /// the node's, so that no split allocates one for the node it keeps).
    mirror: Mirror,
    /// The linear sum buffer of the next new subcluster ([`CfTree::fresh_copy`]).
    spare: Vec<f64>,
    /// The feature of the sample being inserted ([`CfTree::insert_sample`]).
    sample: Option<ClusteringFeature>,
}

/// What an insertion brings: a sample, or a clustering feature.
#[derive(Clone, Copy)]
enum Incoming<'a> {
    Feature(&'a ClusteringFeature),
    Sample(&'a [f32]),
}

impl PartialEq for Scratch {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl CfTree {
    pub fn new(dim: usize, threshold: f64, branching_factor: usize) -> Self {
        Self {
            dim,
            threshold,
            branching_factor,
            nodes: vec![Node::new(true, dim, branching_factor + 1)],
            root: 0,
            first_leaf: 0,
            subclusters: 0,
            scratch: Scratch::default(),
        }
    }

    /// Inserts a clustering feature (a whole subcluster of another tree, say).
    pub fn insert(&mut self, cf: &ClusteringFeature) {
        self.dispatch(Incoming::Feature(cf));
    }

    /// Inserts one sample, its clustering feature built in a buffer kept between
    /// calls (a sample that merges allocates nothing) and inside the copy compiled for
    /// the CPU (built outside, its conversion to f64 and squared norm were ≈ 5 % of an
    /// insertion where most samples merge).
    pub fn insert_sample(&mut self, sample: &[f32]) {
        self.dispatch(Incoming::Sample(sample));
    }

    /// On x86-64 CPUs with AVX2 and FMA the whole insertion runs in a copy compiled
    /// for them (with AVX-512 where the CPU has it): the f64 arithmetic of the
    /// clustering features (sums, the centroid's divisions, the mirror's f32 rows)
    /// otherwise compiles to two-lane SSE2. Measured per round against the build
    /// before (medians of 12-round runs): 1.05–1.07× at threshold 1.67 (most samples
    /// merge, so more of the work is that arithmetic), 1.02–1.07× at 1.35, 1.00–1.04×
    /// at 0.5. Rust neither contracts nor reorders floating-point operations for wider
    /// vectors, so every copy builds the same tree bit for bit (`tests/kernels.rs`).
    fn dispatch(&mut self, incoming: Incoming<'_>) {
        #[cfg(target_arch = "x86_64")]
        {
            use crate::simd::Kernel;
            let kernel = crate::simd::selected();
            let bits = std::arch::is_x86_feature_detected!("popcnt")
                && std::arch::is_x86_feature_detected!("bmi1");
            // `selected` returns AVX-512 only when the CPU has AVX-512F, AVX2 only when
            // it has AVX2 and FMA (AVX-512F implies both); the rest are checked here.
            if kernel == Kernel::Avx512
                && bits
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx512dq")
            {
                // SAFETY: AVX-512F/VL/DQ, POPCNT and BMI1 are present (checked above).
                return unsafe { self.insert_avx512(incoming) };
            }
            if kernel != Kernel::Portable && bits {
                // SAFETY: AVX2, FMA, POPCNT and BMI1 are present (checked above).
                return unsafe { self.insert_avx2(incoming) };
            }
        }
        self.insert_incoming(incoming);
    }

    /// [`dispatch`](Self::dispatch)'s copy compiled for AVX-512: everything it calls
    /// down to the clustering features' arithmetic is `#[inline(always)]` so that it
    /// compiles here, with these features, too — but for [`split`](Self::split), once
    /// every few dozen samples, kept out of line so as not to grow the hot loop.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma,popcnt,bmi1")]
    fn insert_avx512(&mut self, incoming: Incoming<'_>) {
        self.insert_incoming(incoming);
    }

    /// [`dispatch`](Self::dispatch)'s copy compiled for AVX2 and FMA, as
    /// [`insert_avx512`](Self::insert_avx512).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,popcnt,bmi1")]
    fn insert_avx2(&mut self, incoming: Incoming<'_>) {
        self.insert_incoming(incoming);
    }

    #[inline(always)]
    fn insert_incoming(&mut self, incoming: Incoming<'_>) {
        match incoming {
            Incoming::Feature(cf) => self.insert_inline(cf),
            Incoming::Sample(sample) => {
                let dim = self.dim;
                let mut cf = self
                    .scratch
                    .sample
                    .take()
                    .unwrap_or_else(|| ClusteringFeature::empty(dim));
                cf.set_sample(sample);
                self.insert_inline(&cf);
                self.scratch.sample = Some(cf);
            }
        }
    }

    /// Descends to the closest leaf entry, merges or appends there, and climbs back
    /// up, updating each entry on the way or splitting the nodes that overflow:
    /// scikit-learn's recursive `insert_cf_subcluster`, as a loop (a recursive
    /// function cannot be inlined into the feature-compiled copy).
    #[inline(always)]
    fn insert_inline(&mut self, cf: &ClusteringFeature) {
        let mut path = std::mem::take(&mut self.scratch.path);
        path.clear();
        let mut node = self.root;
        let mut overflows = loop {
            if self.nodes[node].entries.is_empty() {
                self.append(node, cf.clone(), None);
                break false;
            }
            if self.nodes[node].is_leaf && self.subclusters >= COLD_TREE {
                let this = &self.nodes[node];
                this.mirror.prefetch_spreads();
                // The slot a new entry would take (cold; a store there otherwise
                // waits for it, and holds up every store after it).
                let slot = this.entries.as_ptr().wrapping_add(this.entries.len());
                crate::simd::prefetch_for_write(slot, 1);
            }
            let (closest, sq_dist_low) = self.closest(node, cf);
            // A leaf's entries have no children: asking the node, not the entry, spares
            // a cache miss on the entry when the merge is refused below.
            let child = match self.nodes[node].is_leaf {
                true => None,
                false => self.nodes[node].entries[closest].child,
            };
            if let Some(child) = child {
                if self.subclusters >= COLD_TREE {
                    // Its sums are updated on the way back up (and seldom in cache
                    // below the root of a large tree).
                    let sums = &self.nodes[node].entries[closest].cf;
                    let (ls, c) = (&sums.linear_sum, &sums.centroid);
                    crate::simd::prefetch_for_write(ls.as_ptr(), ls.len());
                    crate::simd::prefetch_for_write(c.as_ptr(), c.len());
                }
                path.push((node, closest));
                node = child;
                continue;
            }
            break self.merge_or_append(node, closest, sq_dist_low, cf);
        };
        // `node` is the one below `parent`; `overflows`: whether it must split.
        while let Some((parent, closest)) = path.pop() {
            if overflows {
                let (s1, s2) = self.split(node);
                let this = &mut self.nodes[parent];
                this.entries[closest] = s1;
                this.refresh(closest);
                this.push(s2);
                overflows = this.entries.len() > self.branching_factor;
            } else {
                self.nodes[parent].entries[closest].cf.update(cf);
                self.nodes[parent].refresh(closest);
            }
            node = parent;
        }
        self.scratch.path = path;
        if overflows {
            let (s1, s2) = self.split(self.root);
            let mut root = Node::new(false, self.dim, self.branching_factor + 1);
            root.push(s1);
            root.push(s2);
            self.nodes.push(root);
            self.root = self.nodes.len() - 1;
        }
    }

    /// Index of the entry whose centroid is closest to `centroid`, ranking by
    /// `−2·c·x + ‖c‖²` as scikit-learn does (first minimum wins).
    /// Also a lower bound of its squared distance, where the search has one.
    fn closest(&self, node: usize, cf: &ClusteringFeature) -> (usize, Option<f64>) {
        let node = &self.nodes[node];
        node.mirror
            .closest(node.entries.len(), cf.centroid(), cf.sq_norm, |i| {
                node.entries[i].cf.centroid()
            })
    }

    /// At leaf `node`: `cf` joins entry `closest` if the merged radius stays within the
    /// threshold, else it becomes an entry of its own. Returns true when the leaf now
    /// holds more than `branching_factor` entries.
    #[inline(always)]
    fn merge_or_append(
        &mut self,
        node: usize,
        closest: usize,
        sq_dist_low: Option<f64>,
        cf: &ClusteringFeature,
    ) -> bool {
        let threshold = self.threshold;
        let this = &mut self.nodes[node];
        let surely_refused = sq_dist_low.is_some_and(|low| {
            this.mirror
                .merge_surely_exceeds(closest, cf, threshold, low)
        });
        if !surely_refused && this.entries[closest].cf.try_merge(cf, threshold) {
            this.refresh(closest);
            return false;
        }
        let copy = self.fresh_copy(cf);
        self.append(node, copy, None);
        self.nodes[node].entries.len() > self.branching_factor
    }

    /// `cf.clone()`, its sums written into a buffer allocated one insertion before and
    /// asked for then, for writing: a fresh allocation's lines are rarely in cache, and
    /// the copy's stores otherwise waited for them, and every store after them too.
    #[inline(always)]
    fn fresh_copy(&mut self, cf: &ClusteringFeature) -> ClusteringFeature {
        let dim = cf.linear_sum.len();
        let sums = std::mem::replace(&mut self.scratch.spare, Vec::with_capacity(dim));
        crate::simd::prefetch_for_write(self.scratch.spare.as_ptr(), dim);
        cf.copy_into(sums)
    }

    #[inline(always)]
    fn append(&mut self, node: usize, cf: ClusteringFeature, child: Option<usize>) {
        if self.nodes[node].is_leaf {
            self.subclusters += 1;
        }
        self.nodes[node].push(Entry { cf, child });
    }

    /// Splits `node` around its farthest pair of entries. The first half keeps the
    /// node's slot (and place in the leaf chain); the second half is a new node right
    /// after it. Returns the two parent entries.
    #[inline(never)]
    fn split(&mut self, node: usize) -> (Entry, Entry) {
        // Squared distances as sklearn's euclidean_distances(X, squared=True) computes
        // them, (−2·xᵢ·xⱼ + ‖xᵢ‖²) + ‖xⱼ‖² clamped at 0, but made exactly symmetric:
        // sklearn's matrix is symmetric up to BLAS rounding, so its first row-major
        // maximum is the pair with i < j, and mirroring the upper triangle makes that
        // choice independent of rounding. The full matrix's first row-major maximum is
        // the upper cell unless every distance is 0, when it is the diagonal's (0, 0).
        // `Mirror::split_halves` finds that pair and each entry's side.
        let n = self.nodes[node].entries.len();
        let mut triangle = std::mem::take(&mut self.scratch.triangle);
        let mut to_first = std::mem::take(&mut self.scratch.to_first);
        let mut mirror = std::mem::take(&mut self.scratch.mirror);
        {
            let this = &self.nodes[node];
            this.mirror.split_halves(
                n,
                |i| this.entries[i].cf.centroid(),
                &mut triangle,
                &mut to_first,
            );
        }
        let entries = std::mem::replace(
            &mut self.nodes[node].entries,
            Vec::with_capacity(self.branching_factor + 1),
        );
        if mirror.dim() != self.dim {
            // The first split (scratch is not saved, and starts empty).
            mirror = Mirror::with_capacity(self.dim, self.branching_factor + 1);
        }
        std::mem::swap(&mut self.nodes[node].mirror, &mut mirror);
        self.nodes[node].mirror.clear();
        let is_leaf = self.nodes[node].is_leaf;
        let second = self.nodes.len();
        let mut node2 = Node::new(is_leaf, self.dim, self.branching_factor + 1);
        if is_leaf {
            let next = self.nodes[node].next_leaf;
            node2.prev_leaf = Some(node);
            node2.next_leaf = next;
            if let Some(next) = next {
                self.nodes[next].prev_leaf = Some(second);
            }
            self.nodes[node].next_leaf = Some(second);
        }
        self.nodes.push(node2);
        let mut cf1 = ClusteringFeature::empty(self.dim);
        let mut cf2 = ClusteringFeature::empty(self.dim);
        // The halves' sums first, reading each entry's linear sum a few entries after
        // asking for it (they are seldom in cache); each half still adds its entries in
        // the node's order, as scikit-learn does.
        for e in entries.iter().take(PREFETCH_AHEAD) {
            crate::simd::prefetch_slice(&e.cf.linear_sum);
        }
        for (idx, e) in entries.iter().enumerate() {
            if let Some(ahead) = entries.get(idx + PREFETCH_AHEAD) {
                crate::simd::prefetch_slice(&ahead.cf.linear_sum);
            }
            let cf = if to_first[idx] { &mut cf1 } else { &mut cf2 };
            cf.accumulate(&e.cf);
        }
        for (idx, e) in entries.into_iter().enumerate() {
            let target = &mut self.nodes[if to_first[idx] { node } else { second }];
            target.mirror.push_from(&mirror, idx);
            target.entries.push(e);
        }
        // scikit-learn updates each half's centroid after every entry it absorbs; only
        // the last of those survives, and it is this one.
        cf1.refresh_centroid();
        cf2.refresh_centroid();
        self.scratch.triangle = triangle;
        self.scratch.to_first = to_first;
        self.scratch.mirror = mirror;
        (
            Entry {
                cf: cf1,
                child: Some(node),
            },
            Entry {
                cf: cf2,
                child: Some(second),
            },
        )
    }

    /// Rebuilds the derived search mirrors (after loading a file).
    pub fn rebuild_mirrors(&mut self) {
        let dim = self.dim;
        for node in &mut self.nodes {
            node.rebuild_mirror(dim);
        }
    }

    /// Leaves in chain order (scikit-learn's `_get_leaves`).
    pub fn leaves(&self) -> impl Iterator<Item = usize> + '_ {
        let mut next = Some(self.first_leaf);
        std::iter::from_fn(move || {
            let here = next?;
            next = self.nodes[here].next_leaf;
            Some(here)
        })
    }

    /// Leaf entries (the subclusters) in chain order.
    pub fn subclusters(&self) -> impl Iterator<Item = &ClusteringFeature> + '_ {
        self.leaves()
            .flat_map(move |l| self.nodes[l].entries.iter().map(|e| &e.cf))
    }

    /// Checks the invariants a loaded file must satisfy, so that a corrupted but
    /// checksum-valid file cannot make later operations index out of bounds.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.nodes.len();
        if self.root >= n || self.first_leaf >= n {
            return Err("root or first leaf outside the node table".into());
        }
        if self.dim == 0 {
            return Err("a model of dimension 0".into());
        }
        let factor_ok = (2..=crate::birch::MAX_BRANCHING_FACTOR).contains(&self.branching_factor);
        if !(self.threshold.is_finite() && self.threshold > 0.0 && factor_ok) {
            return Err("threshold or branching factor out of range".into());
        }
        let mut seen = vec![false; n];
        let mut stack = vec![self.root];
        let mut leaf_entries = 0;
        while let Some(id) = stack.pop() {
            if std::mem::replace(&mut seen[id], true) {
                return Err(format!("node {id} is reachable twice"));
            }
            let node = &self.nodes[id];
            if node.entries.len() > self.branching_factor {
                return Err(format!("node {id} has more than branching_factor entries"));
            }
            for e in &node.entries {
                let cf = &e.cf;
                if cf.linear_sum.len() != self.dim || cf.centroid().len() != self.dim || cf.n == 0 {
                    return Err(format!(
                        "node {id} holds an entry of the wrong dimension or no samples"
                    ));
                }
                cf_is_consistent(cf).map_err(|why| format!("node {id}: {why}"))?;
                match (node.is_leaf, e.child) {
                    (true, None) => leaf_entries += 1,
                    (false, Some(c)) if c < n => stack.push(c),
                    _ => return Err(format!("node {id} has an inconsistent child link")),
                }
            }
        }
        let mut chained = 0;
        let mut next = Some(self.first_leaf);
        let mut steps = 0;
        while let Some(leaf) = next {
            steps += 1;
            if leaf >= n || steps > n || !seen[leaf] || !self.nodes[leaf].is_leaf {
                return Err("leaf chain is broken".into());
            }
            chained += self.nodes[leaf].entries.len();
            next = self.nodes[leaf].next_leaf;
        }
        if chained != leaf_entries || leaf_entries != self.subclusters {
            return Err("leaf chain does not hold every subcluster".into());
        }
        Ok(())
    }
}

/// A clustering feature that a valid model can hold: finite sums, and a squared sum
/// no smaller than the linear sum allows (‖LS‖² / n ≤ SS, up to rounding), a centroid
/// equal to LS / n and its kept squared norm. A file whose checksum is right but whose
/// sums are NaN or ∞ (written by a buggy tool, or by a pipeline fed NaN) would answer
/// every query with NaN distances and zero the whole map.
fn cf_is_consistent(cf: &crate::cf::ClusteringFeature) -> Result<(), String> {
    let finite = cf
        .linear_sum
        .iter()
        .chain(cf.centroid())
        .all(|v| v.is_finite())
        && cf.squared_sum.is_finite()
        && cf.sq_norm.is_finite();
    if !finite {
        return Err("a subcluster holds a NaN or infinite sum".into());
    }
    let n = cf.n as f64;
    let ls2: f64 = cf.linear_sum.iter().map(|v| v * v).sum();
    let slack = |scale: f64| 1e-6 * scale.abs().max(1.0);
    if cf.squared_sum < ls2 / n - slack(cf.squared_sum) {
        return Err(format!(
            "a subcluster's squared sum {} is below ‖linear sum‖² / n = {}: its spread would be negative",
            cf.squared_sum,
            ls2 / n
        ));
    }
    let centre_off = cf
        .linear_sum
        .iter()
        .zip(cf.centroid())
        .any(|(l, c)| (l / n - c).abs() > slack(*c));
    let c2: f64 = cf.centroid().iter().map(|v| v * v).sum();
    if centre_off || (cf.sq_norm - c2).abs() > slack(c2) {
        return Err("a subcluster's centre disagrees with its linear sum".into());
    }
    Ok(())
}
