//! The closest-entry search of insertion, the hot loop of [`crate::Birch::insert`], and
//! the dot products of a node split.
//!
//! Entries are ranked by `−2·c·x + ‖c‖²` in f64 like scikit-learn; the first minimum
//! wins. Every node keeps a mirror of its entries' centroids (as scikit-learn keeps
//! `init_centroids_`) in **f32**, one padded row per entry, in blocks of 16 entries: a
//! search ranks them all in f32 first (16 scores per block, 8 dimensions per
//! multiply-add), and only the entries the f32 ranking cannot tell apart from the best
//! are scored in f64 — usually just one, which then needs no f64 work at all. The
//! mirror is half the bytes of an f64 one and the search does half the multiply-adds;
//! on an insertion-bound workload the mirror's memory traffic is most of the search's
//! cost. A split decides its farthest pair and each entry's side the same way.
//!
//! The f64 scores are those of one fixed summation order per instruction set (four
//! fused chains for AVX2 and AVX-512, two unfused ones for the portable code) — the
//! orders of the f64 block kernels trav used before the f32 mirror — so a decision is
//! the same bit for bit whether f64 scanned every entry or only the prefilter's few.

use crate::cf::ClusteringFeature;
use crate::simd::Kernel;

/// Entries per block of the f32 mirror (two AVX2 registers, one AVX-512 register).
const WIDE: usize = 16;

/// Most entries the f32 prefilter ranks (its scores live on the stack); a node with
/// more (a branching factor above 255) is ranked by the f64 scan alone.
const PREFILTER_MAX: usize = 256;

/// Most dimensions the prefilter takes (the f32 copy of `x` lives on the stack).
const PREFILTER_MAX_DIM: usize = 256;

/// Above this `max ‖c‖² + ‖x‖²` an f32 product could overflow: the f64 scan decides.
const PREFILTER_NORM_LIMIT: f64 = 1e30;

/// The rounding margin of the f32 scores `‖c‖² − 2·c·x` (and distances) against their
/// f64 values, for vectors whose squared norms sum to at most `bound`; `None` when the
/// f32 ranking cannot be used (too many dimensions for its stack buffers, or magnitudes
/// where f32 could overflow). The rounding (centroid and sample rounded to f32
/// included) stays below (dim + 4)·u·bound with u = 2⁻²⁴ (for 32 dimensions, summed in
/// eight chains, about a third of that); the margin is 4× that (it was 16×: at
/// threshold 0.5, 8.7 % of the searches had two candidates or more to score in f64,
/// now 2.3 %). A
/// candidate more than twice the margin behind the best f32 value cannot be the f64
/// best: its f64 value is more than one margin behind, the best's at most one ahead.
#[inline(always)]
fn f32_margin(dim: usize, pad: usize, bound: f64) -> Option<f32> {
    (pad <= PREFILTER_MAX_DIM && bound <= PREFILTER_NORM_LIMIT)
        .then_some(2.0 * (dim as f32 + 4.0) * f32::EPSILON * bound as f32 + f32::MIN_POSITIVE)
}

/// An entry's count, squared sum and scatter, as [`Mirror::merge_surely_exceeds`]
/// reads them.
#[derive(Debug, Clone, Copy, Default)]
struct Spread {
    count: f64,
    sq_sum: f64,
    /// A lower bound of `n·R² = ss − ‖ls‖²/n`: `ss − n·‖c‖²` less its rounding (the
    /// centroid's and its norm's, `(dim + 4)·2⁻⁵²·n‖c‖²` at most, `n‖c‖² ≤ ss`), twice
    /// over.
    scatter_low: f64,
}

impl Spread {
    #[inline(always)]
    fn of(cf: &ClusteringFeature, dim: usize) -> Self {
        let (count, sq_sum) = (cf.n as f64, cf.squared_sum);
        let rounding = 2.0 * (dim as f64 + 4.0) * f64::EPSILON * sq_sum;
        Self {
            count,
            sq_sum,
            scatter_low: (sq_sum - count * cf.sq_norm - rounding).max(0.0),
        }
    }
}

/// A node's entries as the closest-entry search reads them.
#[derive(Debug, Clone, Default)]
pub(crate) struct Mirror {
    dim: usize,
    /// `dim` rounded up to 8, the length of a row.
    pad: usize,
    /// The centroids in f32, one row of `pad` values per entry (zeros past `dim`), in
    /// blocks of [`WIDE`] rows: an update writes two cache lines (dimension-major
    /// blocks took one line per dimension, 32 for 32-d).
    data32: Vec<f32>,
    /// `‖c‖²` in f32 per entry (padding: +∞).
    norms32: Vec<f32>,
    /// `‖c‖²` per entry, as the f64 ranking uses it.
    norms: Vec<f64>,
    /// Per entry, what a merge test needs besides the centroid: with the closest
    /// search's distance, enough to refuse most merges without reading the entry's
    /// linear sum (a cache miss per insertion where most samples start subclusters of
    /// their own).
    spreads: Vec<Spread>,
    /// At least every entry's `‖c‖²` (it only grows until [`clear`](Self::clear); a
    /// larger bound only widens the prefilter's margin).
    max_norm: f64,
}

impl Mirror {
    /// A mirror with room for `entries` entries, so that filling a node never moves
    /// its blocks.
    pub fn with_capacity(dim: usize, entries: usize) -> Self {
        let wide = entries.div_ceil(WIDE) * WIDE;
        let pad = dim.div_ceil(8) * 8;
        Self {
            dim,
            pad,
            data32: Vec::with_capacity(wide * pad),
            norms32: Vec::with_capacity(wide),
            norms: Vec::with_capacity(entries),
            spreads: Vec::with_capacity(entries),
            max_norm: 0.0,
        }
    }

    pub fn clear(&mut self) {
        self.data32.clear();
        self.norms32.clear();
        self.norms.clear();
        self.spreads.clear();
        self.max_norm = 0.0;
    }

    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Makes room for entry `i`'s row (`i` at most the number recorded).
    #[inline(always)]
    fn reserve_row(&mut self, i: usize) {
        let block = i / WIDE;
        if self.norms32.len() <= block * WIDE {
            self.data32.resize((block + 1) * self.pad * WIDE, 0.0);
            self.norms32.resize((block + 1) * WIDE, f32::INFINITY);
        }
    }

    /// Records entry `i`'s feature (`i` at most the number recorded).
    #[inline(always)]
    pub fn set(&mut self, i: usize, cf: &ClusteringFeature) {
        let (dim, pad) = (self.dim, self.pad);
        self.reserve_row(i);
        for (a, &c) in self.data32[i * pad..i * pad + dim]
            .iter_mut()
            .zip(&cf.centroid()[..dim])
        {
            *a = c as f32;
        }
        self.norms32[i] = cf.sq_norm as f32;
        let spread = Spread::of(cf, dim);
        if i == self.norms.len() {
            self.norms.push(cf.sq_norm);
            self.spreads.push(spread);
        } else {
            self.norms[i] = cf.sq_norm;
            self.spreads[i] = spread;
        }
        self.max_norm = self.max_norm.max(cf.sq_norm);
    }

    /// Appends `other`'s entry `j` as it records it: what [`set`](Self::set) from the
    /// same feature writes, without reading the feature (a split moves every entry of a
    /// node, and their centroids are rarely in cache).
    pub fn push_from(&mut self, other: &Mirror, j: usize) {
        let (i, pad) = (self.norms.len(), self.pad);
        debug_assert_eq!(pad, other.pad);
        self.reserve_row(i);
        self.data32[i * pad..(i + 1) * pad].copy_from_slice(&other.data32[j * pad..(j + 1) * pad]);
        self.norms32[i] = other.norms32[j];
        self.norms.push(other.norms[j]);
        self.spreads.push(other.spreads[j]);
        self.max_norm = self.max_norm.max(other.norms[j]);
    }

    /// Asks for the entries' spreads ahead of a leaf's search, whose result the merge
    /// test then reads from cache.
    pub fn prefetch_spreads(&self) {
        crate::simd::prefetch_slice(&self.spreads);
    }

    /// Whether merging `other` into entry `i` surely takes the radius past `threshold`
    /// ([`ClusteringFeature::try_merge`] would refuse), judged in a few operations from
    /// the entry's [`Spread`] and `sq_dist_low`, a lower bound of the squared distance
    /// between the two centroids (the closest search's, from its f32 scores). `false`
    /// means "perhaps": the exact test decides.
    ///
    /// The merged squared radius is `(s₁ + s₂)/N + (n₁n₂/N²)·D²` exactly (`sᵢ = nᵢRᵢ²`);
    /// each term is bounded below. The exact test computes `ss/N − ‖m‖²`, off the true
    /// value by less than `(dim + 6)·2⁻⁵²·ss/N` (`‖m‖² ≤ ss/N`); four times that, and
    /// eight roundings of the bound's own, are taken off.
    #[inline(always)]
    pub fn merge_surely_exceeds(
        &self,
        i: usize,
        other: &ClusteringFeature,
        threshold: f64,
        sq_dist_low: f64,
    ) -> bool {
        let (one, two) = (self.spreads[i], Spread::of(other, self.dim));
        let inv = 1.0 / (one.count + two.count);
        let spread = (one.scatter_low + two.scatter_low) * inv
            + (one.count * two.count * inv * inv) * sq_dist_low.max(0.0);
        let mean_sq = (one.sq_sum + two.sq_sum) * inv;
        let rounding = 4.0 * (self.dim as f64 + 6.0) * f64::EPSILON * mean_sq;
        // Non-finite values (magnitudes past f64) compare false: the exact test decides.
        spread * (1.0 - 8.0 * f64::EPSILON) - rounding > threshold * threshold
    }

    /// The closest of the first `n` entries to `x` (`x_sq_norm`: `‖x‖²`, which bounds
    /// the f32 rounding; `centroid(i)`: entry `i`'s f64 centroid, for the f64 scores),
    /// and, where the f32 ranking ran, a lower bound of its squared distance to `x`
    /// (for [`merge_surely_exceeds`](Self::merge_surely_exceeds)).
    pub fn closest<'a>(
        &self,
        n: usize,
        x: &[f64],
        x_sq_norm: f64,
        centroid: impl Fn(usize) -> &'a [f64],
    ) -> (usize, Option<f64>) {
        assert!(n <= self.norms.len() && x.len() == self.dim);
        match crate::simd::selected() {
            // SAFETY: `selected` returns a kernel only when the CPU supports it, and
            // AVX-512F implies AVX2 and FMA (in Rust's feature model and in every CPU).
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 | Kernel::Avx2 => unsafe {
                closest_avx2(self, n, x, x_sq_norm, &centroid)
            },
            _ => (
                first_minimum(self, 0..n, |i| dot_portable(x, centroid(i))),
                None,
            ),
        }
    }
}

/// The first `i` minimising `dot(i) · −2 + ‖cᵢ‖²` (the f64 ranking).
#[inline(always)]
fn first_minimum(
    m: &Mirror,
    entries: impl Iterator<Item = usize>,
    dot: impl Fn(usize) -> f64,
) -> usize {
    let mut best = (f64::INFINITY, 0);
    for i in entries {
        let d = dot(i) * -2.0 + m.norms[i];
        if d < best.0 {
            best = (d, i);
        }
    }
    best.1
}

/// `x·c` as the portable block kernel sums one lane: two unfused chains, even and odd
/// dimensions.
#[inline(always)]
fn dot_portable(x: &[f64], c: &[f64]) -> f64 {
    let mut chains = [0.0f64; 2];
    for (k, (&a, &b)) in x.iter().zip(c).enumerate() {
        chains[k & 1] += a * b;
    }
    chains[0] + chains[1]
}

/// `x·c` as the AVX2 and AVX-512 block kernels sum one lane: four fused chains over
/// dimensions `k ≡ 0, 1, 2, 3 (mod 4)`, a remainder into the first, `(c₀+c₁)+(c₂+c₃)`.
/// Inlined into a function with FMA enabled, `mul_add` is one instruction.
#[inline(always)]
fn dot_fused4(x: &[f64], c: &[f64]) -> f64 {
    let dim = x.len().min(c.len());
    let (x, c) = (&x[..dim], &c[..dim]);
    let mut chains = [0.0f64; 4];
    let mut k = 0;
    while k + 4 <= dim {
        for (j, chain) in chains.iter_mut().enumerate() {
            *chain = x[k + j].mul_add(c[k + j], *chain);
        }
        k += 4;
    }
    while k < dim {
        chains[0] = x[k].mul_add(c[k], chains[0]);
        k += 1;
    }
    (chains[0] + chains[1]) + (chains[2] + chains[3])
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn closest_avx2<'a>(
    m: &Mirror,
    n: usize,
    x: &[f64],
    x_sq_norm: f64,
    centroid: &impl Fn(usize) -> &'a [f64],
) -> (usize, Option<f64>) {
    let exact = |i: usize| dot_fused4(x, centroid(i));
    let unbounded = |i: usize| (i, None);
    // Uninitialised: filling 1 KB per search measured as 4 % of an insertion; only the
    // first `n` scores, all written, are read.
    let mut scores = [std::mem::MaybeUninit::<f32>::uninit(); PREFILTER_MAX];
    let margin = f32_margin(m.dim, m.pad, m.max_norm + x_sq_norm);
    let Some(margin) = margin.filter(|_| n <= PREFILTER_MAX) else {
        return unbounded(first_minimum(m, 0..n, exact));
    };
    // SAFETY: AVX2 and FMA are enabled here; `f32_margin` and the filter checked the
    // sizes.
    let best32 = unsafe {
        match m.pad {
            8 => scores_avx2::<8>(m, n, x, &mut scores),
            16 => scores_avx2::<16>(m, n, x, &mut scores),
            32 => scores_avx2::<32>(m, n, x, &mut scores),
            64 => scores_avx2::<64>(m, n, x, &mut scores),
            _ => scores_avx2::<0>(m, n, x, &mut scores),
        }
    };
    let limit = best32 + 2.0 * margin;
    if !limit.is_finite() {
        return unbounded(first_minimum(m, 0..n, exact));
    }
    // Every candidate's f64 score is at least `best32 − margin`, and its squared
    // distance that plus `‖x‖²`.
    let bound = Some(f64::from(best32) - f64::from(margin) + x_sq_norm);
    // The candidates as bits, 8 scores per comparison (a scalar filter was a quarter
    // of the search). Padding lanes score +∞ and never qualify.
    let words = n.div_ceil(WIDE) * WIDE / 64 + 1;
    let mut bits = [0u64; PREFILTER_MAX / 64 + 1];
    // SAFETY: `scores_avx2` wrote every block holding one of the `n`; AVX2 is enabled.
    unsafe {
        use std::arch::x86_64::*;
        let limit = _mm256_set1_ps(limit);
        let at = scores.as_ptr() as *const f32;
        // Each word built in a register: or-ed into memory chunk by chunk, every
        // chunk waited for the store of the one before (≈ 6 % of a search).
        let chunks = n.div_ceil(WIDE) * 2;
        for (w, word) in bits.iter_mut().enumerate().take(chunks.div_ceil(8)) {
            let mut acc = 0u64;
            for chunk in w * 8..chunks.min(w * 8 + 8) {
                let s = _mm256_loadu_ps(at.add(chunk * 8));
                let le = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(s, limit)) as u64;
                acc |= le << ((chunk % 8) * 8);
            }
            *word = acc;
        }
    }
    // The count and the first candidate by a pass over the words (most searches have
    // one, which is then the answer); an iterator over the bits only for two or more
    // (its closures, called per candidate, were 2 % of an insertion at threshold 0.5).
    let (mut count, mut first) = (0u32, 0usize);
    for (w, &word) in bits[..words].iter().enumerate() {
        if count == 0 && word != 0 {
            first = w * 64 + word.trailing_zeros() as usize;
        }
        count += word.count_ones();
    }
    match count {
        0 => unbounded(first_minimum(m, 0..n, exact)),
        1 => (first, bound),
        _ => {
            let candidates = bits[..words].iter().enumerate().flat_map(|(w, &word)| {
                let mut word = word;
                std::iter::from_fn(move || {
                    (word != 0).then(|| {
                        let bit = word.trailing_zeros() as usize;
                        word &= word - 1;
                        w * 64 + bit
                    })
                })
            });
            (first_minimum(m, candidates, exact), bound)
        }
    }
}

/// `PAD` when it is not 0, else `pad`: the kernels are instantiated for the common row
/// lengths, where the compiler unrolls the dimension loop (a runtime length left a
/// third of the search's instructions to address arithmetic), and once for any length.
#[inline(always)]
fn fixed_pad<const PAD: usize>(pad: usize) -> usize {
    debug_assert!(PAD == 0 || PAD == pad);
    if PAD == 0 {
        pad
    } else {
        PAD
    }
}

/// The f32 scores `‖c‖² − 2·c·x` of the first `n` entries into `scores`, and their
/// minimum.
///
/// # Safety
/// AVX2 and FMA; `n ≤ PREFILTER_MAX`, `m.pad ≤ PREFILTER_MAX_DIM`, `x` has `m.dim`
/// values and the mirror holds `n` entries.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn scores_avx2<const PAD: usize>(
    m: &Mirror,
    n: usize,
    x: &[f64],
    scores: &mut [std::mem::MaybeUninit<f32>; PREFILTER_MAX],
) -> f32 {
    use std::arch::x86_64::*;
    let dim = m.dim;
    let pad = fixed_pad::<PAD>(m.pad);
    let blocks = n.div_ceil(WIDE);
    assert!(
        m.data32.len() >= blocks * pad * WIDE
            && m.norms32.len() >= blocks * WIDE
            && x.len() >= dim
            && pad <= PREFILTER_MAX_DIM
            && blocks * WIDE <= PREFILTER_MAX
    );
    let mut x32 = [std::mem::MaybeUninit::<f32>::uninit(); PREFILTER_MAX_DIM];
    // Eight values per 256-bit store, as the kernel loads them: written 128 bits at a
    // time, each load waited for both stores to reach the cache (a store cannot be
    // forwarded to a wider load), ≈ 6 % of a search. The padding's zeros apart from
    // the values: written as one loop, the conversion compiled to a blend per
    // dimension. `_mm256_cvtpd_ps` rounds as `as f32` does (to nearest, even).
    let whole = dim / 8 * 8;
    // SAFETY: AVX is enabled; `whole ≤ dim ≤ x.len()` and `dim ≤ pad ≤ x32.len()`
    // (asserted above).
    unsafe {
        let out = x32.as_mut_ptr() as *mut f32;
        for k in (0..whole).step_by(8) {
            let lo = _mm256_cvtpd_ps(_mm256_loadu_pd(x.as_ptr().add(k)));
            let hi = _mm256_cvtpd_ps(_mm256_loadu_pd(x.as_ptr().add(k + 4)));
            _mm256_storeu_ps(out.add(k), _mm256_set_m128(hi, lo));
        }
    }
    for (a, &v) in x32[whole..dim].iter_mut().zip(&x[whole..dim]) {
        a.write(v as f32);
    }
    for a in &mut x32[dim..pad] {
        a.write(0.0);
    }
    let x32 = x32.as_ptr() as *const f32;
    let scores = scores.as_mut_ptr() as *mut f32;
    // SAFETY: blocks lie inside `data32` and `norms32`, the first `pad` values of `x32`
    // are written, `scores` has room for every block (all asserted above).
    unsafe {
        let mut low = _mm256_set1_ps(f32::INFINITY);
        let minus_two = _mm256_set1_ps(-2.0);
        for b in 0..blocks {
            let block = m.data32.as_ptr().add(b * pad * WIDE);
            for half in 0..2 {
                let at = b * WIDE + half * 8;
                // A half of padding rows scores +∞ without reading them (the last
                // block of a node is half empty about half the time).
                let score = if at < n {
                    let dot = rows_dot8(block.add(half * 8 * pad), x32, pad);
                    let norms = _mm256_loadu_ps(m.norms32.as_ptr().add(at));
                    _mm256_fmadd_ps(dot, minus_two, norms)
                } else {
                    _mm256_set1_ps(f32::INFINITY)
                };
                low = _mm256_min_ps(low, score);
                _mm256_storeu_ps(scores.add(at), score);
            }
        }
        let low = _mm_min_ps(_mm256_castps256_ps128(low), _mm256_extractf128_ps(low, 1));
        let low = _mm_min_ps(low, _mm_movehl_ps(low, low));
        let low = _mm_min_ss(low, _mm_shuffle_ps(low, low, 1));
        _mm_cvtss_f32(low)
    }
}

/// Dot products of `x32` with 8 consecutive rows of `pad` values at `p`: one
/// accumulator per row, 8 dimensions per multiply-add (8 independent chains), then the
/// 8 horizontal sums at once.
///
/// # Safety
/// AVX2 and FMA; `p` holds `8 × pad` values and `x32` `pad`, `pad` a multiple of 8.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn rows_dot8(p: *const f32, x32: *const f32, pad: usize) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    // SAFETY: guaranteed by the caller.
    unsafe {
        let mut acc = [_mm256_setzero_ps(); 8];
        for k in (0..pad).step_by(8) {
            let xv = _mm256_loadu_ps(x32.add(k));
            for (r, a) in acc.iter_mut().enumerate() {
                *a = _mm256_fmadd_ps(_mm256_loadu_ps(p.add(r * pad + k)), xv, *a);
            }
        }
        let t0 = _mm256_hadd_ps(acc[0], acc[1]);
        let t1 = _mm256_hadd_ps(acc[2], acc[3]);
        let t2 = _mm256_hadd_ps(acc[4], acc[5]);
        let t3 = _mm256_hadd_ps(acc[6], acc[7]);
        let u0 = _mm256_hadd_ps(t0, t1);
        let u1 = _mm256_hadd_ps(t2, t3);
        _mm256_add_ps(
            _mm256_permute2f128_ps::<0x20>(u0, u1),
            _mm256_permute2f128_ps::<0x31>(u0, u1),
        )
    }
}

impl Mirror {
    /// The f64 squared distance of entries `i` and `j` as a split ranks them:
    /// `(−2·cₗ·cₕ + ‖cₗ‖²) + ‖cₕ‖²` clamped at 0, with `l < h` the lower and higher of
    /// the two (sklearn's `euclidean_distances(squared=True)` of the upper triangle),
    /// 0 for `i == j`.
    pub fn distance<'a>(&self, i: usize, j: usize, centroid: impl Fn(usize) -> &'a [f64]) -> f64 {
        let (lo, hi) = (i.min(j), i.max(j));
        if lo == hi {
            return 0.0;
        }
        (-2.0 * exact_dot(centroid(lo), centroid(hi)) + self.norms[lo] + self.norms[hi]).max(0.0)
    }

    /// How a split divides the first `n` entries: the farthest pair `(a, b)`, `a < b`,
    /// by [`distance`](Self::distance) — the first maximum of the upper triangle in
    /// row-major order, or `(0, 0)` when every distance is 0 — and into `to_first`
    /// whether each entry goes with `a` (it is `a`, or nearer to `a` than to `b`):
    /// what f64 scans of the whole triangle decide. The triangle is computed in f32
    /// (`triangle` holds it between splits); a pair whose f32 distance is more than
    /// twice the rounding bound below the f32 maximum cannot be the farthest, and an
    /// entry whose two f32 distances differ by more than that goes where they say, so
    /// only the remaining, close cases are computed in f64.
    pub fn split_halves<'a>(
        &self,
        n: usize,
        centroid: impl Fn(usize) -> &'a [f64],
        triangle: &mut Vec<f32>,
        to_first: &mut Vec<bool>,
    ) -> (usize, usize) {
        assert!(n <= self.norms.len());
        let mut far = (0.0, 0, 0);
        let mut consider = |i: usize, j: usize| {
            let d = self.distance(i, j, &centroid);
            if d > far.0 {
                far = (d, i, j);
            }
        };
        // The f64 rule for an entry's side, given the pair.
        let nearer_a = |a: usize, b: usize, i: usize| {
            i == a || self.distance(a, i, &centroid) < self.distance(b, i, &centroid)
        };
        to_first.clear();
        // Both entries' squared norms are at most `max_norm`.
        let Some(margin) = f32_margin(self.dim, self.pad, 2.0 * self.max_norm) else {
            for i in 0..n {
                for j in i + 1..n {
                    consider(i, j);
                }
            }
            let (_, a, b) = far;
            to_first.extend((0..n).map(|i| nearer_a(a, b, i)));
            return (a, b);
        };
        let stride = n.div_ceil(WIDE) * WIDE;
        // Every value read below is written first: no need to clear.
        if triangle.len() < n * stride {
            triangle.resize(n * stride, 0.0);
        }
        let mut max32 = 0.0f32;
        for i in 0..n {
            let row = &mut triangle[i * stride..(i + 1) * stride];
            self.row_distances32(i, n, row);
            max32 = row[i + 1..n]
                .iter()
                .fold(max32, |a, &b| if b > a { b } else { a });
        }
        let limit = max32 - 2.0 * margin;
        for i in 0..n {
            let row = &triangle[i * stride..(i + 1) * stride];
            for (j, &d) in row.iter().enumerate().take(n).skip(i + 1) {
                if d >= limit {
                    consider(i, j);
                }
            }
        }
        let (_, a, b) = far;
        let d32 = |i: usize, j: usize| triangle[i.min(j) * stride + i.max(j)];
        to_first.extend((0..n).map(|i| {
            if i == a || i == b {
                return i == a;
            }
            let (da, db) = (d32(a, i), d32(b, i));
            if da + 2.0 * margin < db {
                true
            } else if da > db + 2.0 * margin {
                false
            } else {
                nearer_a(a, b, i)
            }
        }));
        (a, b)
    }

    /// f32 distances of entry `i` to the entries of the blocks from `i + 1`'s to `n`'s,
    /// into `out` at their indices (`out` has a whole number of blocks' room).
    fn row_distances32(&self, i: usize, n: usize, out: &mut [f32]) {
        let (pad, blocks) = (self.pad, n.div_ceil(WIDE));
        assert!(out.len() >= blocks * WIDE && pad <= PREFILTER_MAX_DIM && i < n);
        let x32 = &self.data32[i * pad..(i + 1) * pad];
        let ni = self.norms32[i];
        #[cfg(target_arch = "x86_64")]
        if crate::simd::selected() != Kernel::Portable {
            let first = i + 1;
            // SAFETY: `selected` returns AVX2 or AVX-512 only when the CPU supports
            // AVX2 and FMA (AVX-512F implies both); sizes asserted above.
            return unsafe {
                match pad {
                    8 => row_distances32_avx2::<8>(self, first, n, x32, ni, out),
                    16 => row_distances32_avx2::<16>(self, first, n, x32, ni, out),
                    32 => row_distances32_avx2::<32>(self, first, n, x32, ni, out),
                    64 => row_distances32_avx2::<64>(self, first, n, x32, ni, out),
                    _ => row_distances32_avx2::<0>(self, first, n, x32, ni, out),
                }
            };
        }
        let from = (i + 1) / WIDE * WIDE;
        let rows = self.data32[from * pad..blocks * WIDE * pad].chunks_exact(pad);
        for ((row, &nj), d) in rows.zip(&self.norms32[from..]).zip(&mut out[from..]) {
            let dot: f32 = x32.iter().zip(row).map(|(a, b)| a * b).sum();
            *d = (-2.0 * dot + ni + nj).max(0.0);
        }
    }
}

/// [`Mirror::row_distances32`] with AVX2 and FMA, for entries `first..n`, eight at a
/// time: the halves of blocks that hold none of them are skipped (their values in
/// `out` are left as they were).
///
/// # Safety
/// AVX2 and FMA; the blocks up to `n`'s lie inside the mirror, and `out` has room for
/// them.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn row_distances32_avx2<const PAD: usize>(
    m: &Mirror,
    first: usize,
    n: usize,
    x32: &[f32],
    ni: f32,
    out: &mut [f32],
) {
    use std::arch::x86_64::*;
    let pad = fixed_pad::<PAD>(m.pad);
    let to = n.div_ceil(WIDE);
    assert!(
        m.data32.len() >= to * pad * WIDE
            && m.norms32.len() >= to * WIDE
            && out.len() >= to * WIDE
            && x32.len() >= pad
    );
    // SAFETY: sizes asserted above; AVX2 and FMA are enabled here.
    unsafe {
        let (minus_two, ni, zero) = (
            _mm256_set1_ps(-2.0),
            _mm256_set1_ps(ni),
            _mm256_setzero_ps(),
        );
        for at in (first / 8 * 8..n).step_by(8) {
            let dot = rows_dot8(m.data32.as_ptr().add(at * pad), x32.as_ptr(), pad);
            let nj = _mm256_loadu_ps(m.norms32.as_ptr().add(at));
            let d = _mm256_add_ps(_mm256_fmadd_ps(dot, minus_two, ni), nj);
            _mm256_storeu_ps(out.as_mut_ptr().add(at), _mm256_max_ps(d, zero));
        }
    }
}

/// `x·c` in f64 as the selected kernel sums it ([`dot_fused4`] or [`dot_portable`]).
fn exact_dot(x: &[f64], c: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::selected() != Kernel::Portable {
        // SAFETY: as in `row_distances32`.
        return unsafe { dot_fused4_fma(x, c) };
    }
    dot_portable(x, c)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn dot_fused4_fma(x: &[f64], c: &[f64]) -> f64 {
    dot_fused4(x, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tests that force a kernel (process-wide) or depend on the one selected hold
    /// this, so that they do not run at once: the merge shortcut's test, run beside the
    /// prefilters' with the portable kernel forced, got too few f32 bounds (238 of the
    /// 360 it gets alone) and failed CI.
    static KERNEL_CHOICE: std::sync::Mutex<()> = std::sync::Mutex::new(());

    fn kernel_choice() -> std::sync::MutexGuard<'static, ()> {
        KERNEL_CHOICE.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The f64 dot products have the bits of the f64 block kernels trav used before
    /// the f32 mirror (so that trees did not change): four fused chains over
    /// `k mod 4`, summed `(c₀+c₁)+(c₂+c₃)` — here checked on a case small enough to
    /// sum by hand.
    #[test]
    fn the_fused_dot_sums_four_chains_in_its_order() {
        let x = [1.0, 1e16, 1.0, -1e16, 1.0];
        let c = [1.0, 1.0, 1.0, 1.0, 1.0];
        // chains: (1 + 1), 1e16, 1, −1e16 → (2 + 1e16) + (1 − 1e16) = 1e16 + (−1e16 + 1)
        let chains = [2.0f64, 1e16, 1.0, -1e16];
        let want = (chains[0] + chains[1]) + (chains[2] + chains[3]);
        assert_eq!(dot_fused4(&x, &c).to_bits(), want.to_bits());
        assert_ne!(want, 3.0, "the case must be sensitive to the order");
        // Two unfused chains, even and odd dimensions: (1 + 1 + 1) + (1e16 − 1e16).
        assert_eq!(dot_portable(&x, &c), 3.0);
    }

    fn mirror_of(rows: &[Vec<f64>]) -> Mirror {
        let mut m = Mirror::with_capacity(rows[0].len(), rows.len());
        for (i, r) in rows.iter().enumerate() {
            let mut cf = ClusteringFeature::empty(r.len());
            cf.n = 1;
            cf.linear_sum.clone_from(r);
            cf.sq_norm = crate::cf::dot(r, r);
            cf.squared_sum = cf.sq_norm;
            m.set(i, &cf);
        }
        m
    }

    /// What the f32 prefilters must reproduce: f64 scans of every entry and pair.
    fn full_scans(m: &Mirror, rows: &[Vec<f64>], x: &[f64]) -> (usize, (usize, usize), Vec<bool>) {
        let closest = first_minimum(m, 0..rows.len(), |i| exact_dot(x, &rows[i]));
        let n = rows.len();
        let mut far = (0.0, 0, 0);
        for i in 0..n {
            for j in i + 1..n {
                let d = m.distance(i, j, |k| &rows[k]);
                if d > far.0 {
                    far = (d, i, j);
                }
            }
        }
        let (_, a, b) = far;
        let sides = (0..n)
            .map(|i| i == a || m.distance(a, i, |k| &rows[k]) < m.distance(b, i, |k| &rows[k]))
            .collect();
        (closest, (a, b), sides)
    }

    /// Random data, near-ties below f32's resolution (entries a few ulps of f32 apart
    /// around the sample, so the f64 scores decide), exact duplicates, magnitudes near
    /// and past the f32 limit, more entries and dimensions than the prefilter takes:
    /// the closest entry, the farthest pair and each entry's side are the full f64
    /// scans', for every kernel.
    #[test]
    fn prefilters_decide_as_the_full_f64_scans() {
        let _choice = kernel_choice();
        let mut rng = crate::synthetic::Rng::new(11);
        let mut cases: Vec<(Vec<Vec<f64>>, Vec<f64>)> = Vec::new();
        for &(n, dim, scale, jitter) in &[
            (51usize, 32usize, 3.0f64, 1.0f64),
            (51, 32, 3.0, 1e-6),
            (51, 32, 3.0, 1e-9),
            (17, 5, 1.0, 1e-7),
            (3, 1, 1.0, 1e-8),
            (40, 32, 1e7, 1e-3),
            (40, 8, 1e16, 1.0),
            (260, 4, 1.0, 1e-6),
            (20, 300, 1.0, 1e-6),
        ] {
            for _ in 0..20 {
                let x: Vec<f64> = (0..dim).map(|_| rng.normal() * scale).collect();
                let rows: Vec<Vec<f64>> = (0..n)
                    .map(|_| {
                        x.iter()
                            .map(|&v| v + rng.normal() * jitter * scale)
                            .collect()
                    })
                    .collect();
                cases.push((rows, x));
            }
        }
        // Duplicates: every distance ties, and every entry ties for closest.
        let row: Vec<f64> = (0..32).map(|k| k as f64 * 0.37 - 3.0).collect();
        cases.push((vec![row.clone(); 33], row.iter().map(|v| v + 0.5).collect()));
        for kernel in [Kernel::Portable, Kernel::Avx2, Kernel::Avx512] {
            crate::simd::force(kernel);
            for (rows, x) in &cases {
                let m = mirror_of(rows);
                let (closest, pair, sides) = full_scans(&m, rows, x);
                let (got, low) = m.closest(rows.len(), x, crate::cf::dot(x, x), |k| &rows[k]);
                assert_eq!(got, closest, "closest, {kernel:?}, n {}", rows.len());
                if let Some(low) = low {
                    let d: f64 = x
                        .iter()
                        .zip(&rows[got])
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum();
                    assert!(low <= d * (1.0 + 1e-9), "bound {low} above {d}, {kernel:?}");
                }
                let (mut triangle, mut to_first) = (Vec::new(), Vec::new());
                let got = m.split_halves(rows.len(), |k| &rows[k], &mut triangle, &mut to_first);
                assert_eq!(got, pair, "farthest pair, {kernel:?}, n {}", rows.len());
                assert_eq!(to_first, sides, "sides, {kernel:?}, n {}", rows.len());
            }
        }
        crate::simd::force(Kernel::Auto);
    }

    /// The merge shortcut only ever refuses merges the exact test refuses: subclusters of
    /// 1 to 1 000 samples at magnitudes from 1e-30 to 1e12, in 1 to 300 dimensions,
    /// with thresholds a relative 1e-15 to 1e-3 either side of the merged radius (where
    /// f32's rounding, about 1e-7, would decide wrongly without the margin).
    #[test]
    fn the_merge_shortcut_refuses_only_what_the_exact_test_refuses() {
        let _choice = kernel_choice();
        crate::simd::force(Kernel::Auto);
        let mut rng = crate::synthetic::Rng::new(5);
        let (mut clear, mut clear_refused_early, mut bounded) = (0, 0, 0);
        for &dim in &[1usize, 5, 32, 300] {
            for &scale in &[1e-30f64, 1e-3, 1.0, 3e4, 1e12] {
                for &count in &[1usize, 3, 1000] {
                    for trial in 0..8 {
                        let centre: Vec<f64> =
                            (0..dim).map(|_| rng.normal() * scale * 3.0).collect();
                        let spread = scale * rng.uniform();
                        let point = |rng: &mut crate::synthetic::Rng| -> Vec<f32> {
                            centre
                                .iter()
                                .map(|&c| (c + rng.normal() * spread) as f32)
                                .collect()
                        };
                        let mut cf = ClusteringFeature::empty(dim);
                        let mut one = ClusteringFeature::empty(dim);
                        for _ in 0..count {
                            one.set_sample(&point(&mut rng));
                            cf.update(&one);
                        }
                        let mut m = Mirror::with_capacity(dim, 1);
                        m.set(0, &cf);
                        // Half the samples fall on the centroid, where the distance
                        // term vanishes and the radii's rounding alone decides.
                        let sample = match trial % 2 {
                            0 => point(&mut rng),
                            _ => cf.centroid().iter().map(|&c| c as f32).collect(),
                        };
                        one.set_sample(&sample);
                        // The merged squared radius as the exact test computes it.
                        let probe = {
                            let mut c = cf.clone();
                            c.try_merge(&one, f64::MAX.sqrt());
                            c.radius()
                        };
                        let (_, low) = m.closest(1, one.centroid(), one.sq_norm, |_| cf.centroid());
                        let Some(low) = low else {
                            continue;
                        };
                        bounded += 1;
                        for rel in [
                            -1e-3, -1e-7, -1e-13, -3e-14, -1e-15, 0.0, 1e-15, 3e-14, 1e-13, 1e-9,
                            1e-7, 1e-5, 1e-3,
                        ] {
                            let threshold = probe * (1.0 + rel);
                            if threshold.is_nan() || threshold <= 0.0 {
                                continue;
                            }
                            clear += usize::from(rel == -1e-3);
                            if m.merge_surely_exceeds(0, &one, threshold, low) {
                                clear_refused_early += usize::from(rel == -1e-3);
                                let mut c = cf.clone();
                                assert!(
                                    !c.try_merge(&one, threshold),
                                    "dim {dim}, scale {scale:e}, count {count}, rel {rel:e}: \
                                     refused a merge the exact test accepts"
                                );
                            }
                        }
                    }
                }
            }
        }
        // The f32 search bounds most cases (not those past f32's range), and the
        // shortcut decides most of the clear refusals (rel −1e-3).
        assert!(bounded * 2 > 4 * 5 * 3 * 8, "{bounded} bounded");
        assert!(
            clear_refused_early * 2 > clear,
            "{clear_refused_early} of {clear}"
        );
    }
}
