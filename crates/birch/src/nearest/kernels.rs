//! The block kernels: one scoring routine per instruction set, picked at run time.

use super::bf16;
#[cfg(target_arch = "x86_64")]
use super::quantized::score_vnni;
use super::quantized::{self, ChunkCodes, QuantCell, Quantized};
use super::route::Router;
use super::{dist2_query_f64, NearestIndex, Scratch, LANES, MAX_ROWS};

/// `f::<Q>(args)` for `Q` = `n` from 1 to 8 (nothing for any other `n`): each kernel
/// is compiled for every number of queries a pass can hold, so that its
/// accumulators stay in registers.
macro_rules! unrolled {
    ($n:expr, $f:ident($($arg:expr),*)) => {
        match $n {
            8 => $f::<8>($($arg),*),
            7 => $f::<7>($($arg),*),
            6 => $f::<6>($($arg),*),
            5 => $f::<5>($($arg),*),
            4 => $f::<4>($($arg),*),
            3 => $f::<3>($($arg),*),
            2 => $f::<2>($($arg),*),
            1 => $f::<1>($($arg),*),
            _ => {}
        }
    };
}

/// Scores one block for a group of queries:
/// `out[j][lane] = norms[lane] + Σ_k rows[j][k] · data[k·16 + lane]`.
pub(super) trait Kernel {
    /// # Safety
    /// The CPU must support the kernel's instruction set; every row has the same
    /// length `d`, `data` holds at least `d · 16` values, `norms` at least 16, and
    /// `out` as many entries as `rows` (at most [`MAX_ROWS`]).
    unsafe fn score(rows: &[&[f32]], data: &[f32], norms: &[f32], out: &mut [[f32; LANES]]);

    /// Scores the blocks numbered in `list` (block `b`: `data[b·d·16..]`,
    /// `norms[b·16..]`) for the rows: row `j`'s scores of entry `i` of the list into
    /// `scores[i · stride + j]`, and row `j`'s smallest score into `mins[j]`.
    ///
    /// # Safety
    /// As [`Kernel::score`], for every listed block; `scores` holds `list.len() ·
    /// stride` rows, `stride ≥ rows.len()`, and `mins` `rows.len()` values.
    #[inline(always)]
    unsafe fn score_list(
        rows: &[&[f32]],
        list: &[u32],
        (data, norms): (&[f32], &[f32]),
        scores: &mut [[f32; LANES]],
        stride: usize,
        mins: &mut [f32],
    ) {
        let d = rows.first().map_or(0, |r| r.len());
        let n = rows.len();
        for (i, &b) in list.iter().enumerate() {
            let b = b as usize;
            let out = &mut scores[i * stride..i * stride + n];
            // SAFETY: passed on from the caller.
            unsafe { Self::score(rows, &data[b * d * LANES..], &norms[b * LANES..], out) };
        }
        for (j, m) in mins[..n].iter_mut().enumerate() {
            // SAFETY: passed on from the caller.
            *m = unsafe { Self::min_strided(&scores[..list.len() * stride], j, stride) };
        }
    }

    /// For each row, the smallest score over consecutive blocks (`data` and `norms`
    /// hold `norms.len() / 16` of them) and its lane, numbered across the blocks
    /// (`block · 16 + lane`), into `out` (which lane on ties is the kernel's choice).
    ///
    /// # Safety
    /// As [`Kernel::score`], for every block.
    #[inline(always)]
    unsafe fn arg_min_blocks(rows: &[&[f32]], data: &[f32], norms: &[f32], out: &mut [(f32, u32)]) {
        let d = rows.first().map_or(0, |r| r.len());
        let mut scores = [[0.0f32; LANES]; MAX_ROWS];
        let n = rows.len().min(MAX_ROWS);
        for o in out.iter_mut() {
            *o = (f32::INFINITY, 0);
        }
        for b in 0..norms.len() / LANES {
            let block = &data[b * d * LANES..(b + 1) * d * LANES];
            // SAFETY: passed on from the caller.
            unsafe { Self::score(&rows[..n], block, &norms[b * LANES..], &mut scores[..n]) };
            for (sc, best) in scores[..n].iter().zip(out.iter_mut()) {
                for (lane, &x) in sc.iter().enumerate() {
                    if x < best.0 {
                        *best = (x, (b * LANES + lane) as u32);
                    }
                }
            }
        }
    }

    /// The smallest of 16 scores (none NaN).
    ///
    /// # Safety
    /// The CPU must support the kernel's instruction set.
    #[inline(always)]
    unsafe fn min16(scores: &[f32; LANES]) -> f32 {
        // SAFETY: passed on from the caller.
        unsafe { Self::min_strided(std::slice::from_ref(scores), 0, 1) }
    }

    /// The smallest score of rows `first`, `first + stride`, … of `scores` (none
    /// NaN).
    ///
    /// # Safety
    /// The CPU must support the kernel's instruction set.
    #[inline(always)]
    unsafe fn min_strided(scores: &[[f32; LANES]], first: usize, stride: usize) -> f32 {
        scores
            .iter()
            .skip(first)
            .step_by(stride)
            .flatten()
            .fold(f32::INFINITY, |a, &b| if b < a { b } else { a })
    }

    /// [`dist2_query_f64`]: the same chains of sums, the same rounding.
    ///
    /// # Safety
    /// The CPU must support the kernel's instruction set.
    #[inline(always)]
    unsafe fn dist2(c: &[f64], q: &[f32]) -> f64 {
        dist2_query_f64(c, q)
    }

    /// Bit `i` set where `a[i] ≤ b[i]`, for the first 16 (or fewer) pairs.
    ///
    /// # Safety
    /// The CPU must support the kernel's instruction set.
    #[inline(always)]
    unsafe fn le_mask(a: &[f32], b: &[f32]) -> u32 {
        le_mask_scalar(a, b)
    }

    /// From the scores of 16 ball centres (`‖m‖² − 2q·m`), the lower bound
    /// `(‖q−m‖ − r)²` of the distance to the centres in each ball, and the smallest
    /// upper bound `(‖q−m‖ + r)²` over the 16 balls of the distance to the nearest
    /// centre; rounding-safe (`margin`: the score's rounding bound).
    ///
    /// # Safety
    /// The CPU must support the kernel's instruction set; `radii` has 16 values.
    #[inline(always)]
    unsafe fn ball_bounds(
        scores: &[f32; LANES],
        qn: f32,
        margin: f32,
        radii: &[f32],
        lower: &mut [f32; LANES],
    ) -> f32 {
        let mut upper = f32::INFINITY;
        for lane in 0..LANES {
            let d2 = scores[lane] + qn;
            let gap = ((d2 - margin).max(0.0).sqrt() - radii[lane]).max(0.0);
            lower[lane] = gap * gap * (1.0 - 1e-6);
            let r = (d2 + margin).max(0.0).sqrt() + radii[lane];
            upper = upper.min(r * r * (1.0 + 1e-6));
        }
        upper
    }

    /// Whether the cells are scored in 8-bit integers ([`quantized`]).
    const INT8: bool = false;

    /// Whether the 8-bit cells' leaves are chosen from bf16 scores ([`bf16`]).
    const BF16: bool = false;

    /// The query `q` as bf16 pairs ([`bf16::query_pairs_portable`]).
    ///
    /// # Safety
    /// The CPU must support the kernel's instruction set; `out` holds
    /// `bf16::pairs(q.len())` values.
    #[inline(always)]
    unsafe fn query_pairs(q: &[f32], out: &mut [u32]) {
        bf16::query_pairs_portable(q, out)
    }

    /// For each row of bf16 pairs, the smallest bf16 score over consecutive blocks of
    /// pairs and its lane, as [`Kernel::arg_min_blocks`] (only kernels with `BF16`
    /// have them; the others leave `out` at +∞).
    ///
    /// # Safety
    /// The CPU must support the kernel's instruction set; every row holds `pairs`
    /// values, `data` `pairs × 16` per block of `norms`, `out` one value per row.
    #[inline(always)]
    unsafe fn arg_min_pairs(
        rows: &[&[u32]],
        pairs: usize,
        blocks: (&[u32], &[f32]),
        out: &mut [(f32, u32)],
    ) {
        let _ = (rows, pairs, blocks);
        out.fill((f32::INFINITY, 0));
    }

    /// A query's bytes in a cell's frame ([`quantized::quantize_portable`]).
    ///
    /// # Safety
    /// The CPU must support the kernel's instruction set; the cell's frame holds at
    /// least `q.len()` values, `bytes` that rounded up to 4 (zeros past `q.len()`).
    #[inline(always)]
    unsafe fn quantize(q: &[f32], cell: &QuantCell, bytes: &mut [u8]) -> Quantized {
        quantized::quantize_portable(q, cell, bytes)
    }

    /// The leaves `router` guesses for queries `first..first + n` of the tile
    /// `queries` ([`Router::route_portable`]).
    ///
    /// # Safety
    /// The CPU must support the kernel's instruction set.
    #[inline(always)]
    unsafe fn route(
        router: &Router,
        queries: &[f32],
        (dim, first, n): (usize, usize, usize),
        out: &mut [u32; 16],
    ) {
        router.route_portable(queries, dim, first, n, out)
    }

    /// A quantized cell's bounds ([`quantized::score_portable`]) for the rows (codes
    /// of `row` bytes), which are `codes`' first ones.
    ///
    /// # Safety
    /// The CPU must support the kernel's instruction set; every row holds `row`
    /// bytes, the cell's codes rows of `row` bytes, `scores` `cell.blocks() · stride`
    /// rows, `stride ≥ rows.len()`, `mins` one value per row.
    #[inline(always)]
    unsafe fn score_int8(
        rows: &[&[u8]],
        cell: (&QuantCell, usize),
        codes: &ChunkCodes,
        scores: (&mut [[f32; LANES]], usize),
        mins: &mut [f32],
    ) {
        quantized::score_portable(rows, cell, (codes, 0), scores, mins)
    }
}

/// [`Kernel::le_mask`] one pair at a time.
#[inline(always)]
fn le_mask_scalar(a: &[f32], b: &[f32]) -> u32 {
    let mut mask = 0u32;
    for (i, (x, y)) in a.iter().zip(b).enumerate().take(LANES) {
        mask |= u32::from(x <= y) << i;
    }
    mask
}

/// The lengths [`Kernel::score`] promises its vector kernels, checked once per call
/// (they index past slice bounds).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn check_score_shapes(rows: &[&[f32]], data: &[f32], norms: &[f32], out: &[[f32; LANES]]) {
    let d = rows.first().map_or(0, |r| r.len());
    assert!(
        rows.len() <= MAX_ROWS
            && out.len() >= rows.len()
            && data.len() >= d * LANES
            && norms.len() >= LANES
    );
    assert!(rows.iter().all(|r| r.len() == d));
}

/// Portable code for any target.
pub(super) struct Portable;

impl Kernel for Portable {
    #[inline(always)]
    unsafe fn score(rows: &[&[f32]], data: &[f32], norms: &[f32], out: &mut [[f32; LANES]]) {
        for (row, o) in rows.iter().zip(out.iter_mut()) {
            o.copy_from_slice(&norms[..LANES]);
            for (k, &q) in row.iter().enumerate() {
                for (acc, &x) in o.iter_mut().zip(&data[k * LANES..(k + 1) * LANES]) {
                    *acc += q * x;
                }
            }
        }
    }
}

/// AVX-512F; with `VNNI`, also AVX-512BW and AVX-512 VNNI, for the 8-bit cell scores.
#[cfg(target_arch = "x86_64")]
pub(super) struct Avx512<const VNNI: bool, const BF16: bool = false>;

#[cfg(target_arch = "x86_64")]
impl<const VNNI: bool, const BF16: bool> Kernel for Avx512<VNNI, BF16> {
    const INT8: bool = VNNI;
    const BF16: bool = BF16;

    #[inline(always)]
    unsafe fn query_pairs(q: &[f32], out: &mut [u32]) {
        if !BF16 {
            return bf16::query_pairs_portable(q, out);
        }
        // SAFETY: AVX-512F and BF16 guaranteed by the caller where BF16 is set;
        // lengths passed on.
        unsafe { bf16::query_pairs_avx512(q, out) }
    }

    #[inline(always)]
    unsafe fn arg_min_pairs(
        rows: &[&[u32]],
        pairs: usize,
        (data, norms): (&[u32], &[f32]),
        out: &mut [(f32, u32)],
    ) {
        if !BF16 {
            return out.fill((f32::INFINITY, 0));
        }
        let blocks = norms.len() / LANES;
        assert!(
            rows.iter().all(|r| r.len() >= pairs)
                && data.len() >= blocks * pairs * LANES
                && out.len() >= rows.len()
        );
        for (rows, out) in rows.chunks(AVX512_GROUP).zip(out.chunks_mut(AVX512_GROUP)) {
            // SAFETY: lengths checked above; AVX-512F and BF16 guaranteed by the caller.
            unsafe {
                unrolled!(
                    rows.len(),
                    arg_min_bf16_group(rows, pairs, (data, norms), out)
                )
            }
        }
    }

    #[inline(always)]
    unsafe fn quantize(q: &[f32], cell: &QuantCell, bytes: &mut [u8]) -> Quantized {
        // SAFETY: AVX-512F guaranteed by the caller; lengths passed on.
        unsafe { quantized::quantize_avx512(q, cell, bytes) }
    }

    #[inline(always)]
    unsafe fn route(
        router: &Router,
        queries: &[f32],
        (dim, first, n): (usize, usize, usize),
        out: &mut [u32; 16],
    ) {
        // SAFETY: AVX-512F guaranteed by the caller.
        unsafe { router.route_avx512(queries, dim, first, n, out) }
    }

    #[inline(always)]
    unsafe fn score_int8(
        rows: &[&[u8]],
        (cell, row): (&QuantCell, usize),
        codes: &ChunkCodes,
        (scores, stride): (&mut [[f32; LANES]], usize),
        mins: &mut [f32],
    ) {
        if !VNNI {
            let at = (codes, 0);
            return quantized::score_portable(rows, (cell, row), at, (scores, stride), mins);
        }
        assert!(
            rows.len() <= crate::nearest::cells::CELL_ROWS
                && row % 4 == 0
                && rows.iter().all(|r| r.len() >= row)
                && cell.is_whole(row)
                && stride >= rows.len()
                && scores.len() >= cell.blocks() * stride
                && mins.len() >= rows.len()
        );
        for (c, rows) in rows.chunks(AVX512_GROUP).enumerate() {
            let first = c * AVX512_GROUP;
            let mins = &mut mins[first..];
            let at = (&mut *scores, first, stride);
            // SAFETY: lengths checked above; AVX-512 VNNI and BW guaranteed by the
            // caller where VNNI is set.
            unsafe {
                unrolled!(
                    rows.len(),
                    score_vnni(rows, (cell, row), (codes, first), at, mins)
                )
            }
        }
    }

    #[inline(always)]
    unsafe fn min_strided(scores: &[[f32; LANES]], first: usize, stride: usize) -> f32 {
        use std::arch::x86_64::*;
        // SAFETY: AVX-512F guaranteed by the caller; each row holds 16 values.
        unsafe {
            let mut v = _mm512_set1_ps(f32::INFINITY);
            for row in scores.iter().skip(first).step_by(stride) {
                v = _mm512_min_ps(v, _mm512_loadu_ps(row.as_ptr()));
            }
            _mm512_reduce_min_ps(v)
        }
    }

    #[inline(always)]
    unsafe fn score(rows: &[&[f32]], data: &[f32], norms: &[f32], out: &mut [[f32; LANES]]) {
        check_score_shapes(rows, data, norms, out);
        for (rows, out) in rows.chunks(AVX512_GROUP).zip(out.chunks_mut(AVX512_GROUP)) {
            // SAFETY: lengths checked above; AVX-512F guaranteed by the caller.
            unsafe { unrolled!(rows.len(), group_avx512(rows, data, norms, out)) }
        }
    }

    #[inline(always)]
    unsafe fn le_mask(a: &[f32], b: &[f32]) -> u32 {
        use std::arch::x86_64::*;
        if a.len() < LANES || b.len() < LANES {
            return le_mask_scalar(a, b);
        }
        // SAFETY: AVX-512F guaranteed by the caller; both hold 16 values.
        unsafe {
            let (a, b) = (_mm512_loadu_ps(a.as_ptr()), _mm512_loadu_ps(b.as_ptr()));
            u32::from(_mm512_cmp_ps_mask::<_CMP_LE_OQ>(a, b))
        }
    }

    // The minima kept in registers while the scores are stored, not read back.
    #[inline(always)]
    unsafe fn score_list(
        rows: &[&[f32]],
        list: &[u32],
        (data, norms): (&[f32], &[f32]),
        scores: &mut [[f32; LANES]],
        stride: usize,
        mins: &mut [f32],
    ) {
        let d = rows.first().map_or(0, |r| r.len());
        let blocks = norms.len() / LANES;
        assert!(
            rows.iter().all(|r| r.len() == d)
                && data.len() >= blocks * d * LANES
                && list.iter().all(|&b| (b as usize) < blocks)
                && stride >= rows.len()
                && scores.len() >= list.len() * stride
                && mins.len() >= rows.len()
        );
        for (c, rows) in rows.chunks(AVX512_GROUP).enumerate() {
            let first = c * AVX512_GROUP;
            let mins = &mut mins[first..];
            // SAFETY: lengths checked above; AVX-512F guaranteed by the caller.
            unsafe {
                let at = (&mut *scores, first, stride);
                unrolled!(rows.len(), list_avx512(rows, list, (data, norms), at, mins))
            }
        }
    }

    // Scoring block by block and taking each block's minimum through memory, with a
    // branch per block, cost twice the multiply-adds: the minima here stay in
    // registers, lane by lane, and each query takes one horizontal minimum at the end.
    #[inline(always)]
    unsafe fn arg_min_blocks(rows: &[&[f32]], data: &[f32], norms: &[f32], out: &mut [(f32, u32)]) {
        let d = rows.first().map_or(0, |r| r.len());
        let blocks = norms.len() / LANES;
        assert!(
            rows.iter().all(|r| r.len() == d)
                && data.len() >= blocks * d * LANES
                && out.len() >= rows.len()
        );
        for (rows, out) in rows.chunks(AVX512_GROUP).zip(out.chunks_mut(AVX512_GROUP)) {
            // SAFETY: lengths checked above; AVX-512F guaranteed by the caller.
            unsafe { unrolled!(rows.len(), arg_min_avx512(rows, data, norms, out)) }
        }
    }

    // The portable code stayed scalar (one conversion, subtraction, product and sum
    // per dimension, ≈ 20 % of a search at 1 066 centres): the chains as one vector.
    #[inline(always)]
    unsafe fn dist2(c: &[f64], q: &[f32]) -> f64 {
        use std::arch::x86_64::*;
        let len = c.len().min(q.len());
        let rem = len % 8;
        let mut acc = [0.0f64; 8];
        // SAFETY: AVX-512F guaranteed by the caller; loads stay within `len`.
        unsafe {
            let mut sum = _mm512_setzero_pd();
            if rem > 0 {
                // The last `rem` dimensions into lanes 0.., zeros after them.
                let (mut qt, mut ct) = ([0.0f32; 8], [0.0f64; 8]);
                qt[..rem].copy_from_slice(&q[len - rem..len]);
                ct[..rem].copy_from_slice(&c[len - rem..len]);
                let qv = _mm512_cvtps_pd(_mm256_loadu_ps(qt.as_ptr()));
                let d = _mm512_sub_pd(_mm512_loadu_pd(ct.as_ptr()), qv);
                sum = _mm512_mul_pd(d, d);
            }
            for base in (0..len - rem).step_by(8) {
                let qv = _mm512_cvtps_pd(_mm256_loadu_ps(q.as_ptr().add(base)));
                let d = _mm512_sub_pd(_mm512_loadu_pd(c.as_ptr().add(base)), qv);
                // A product then a sum, not fused: the portable code's rounding.
                sum = _mm512_add_pd(sum, _mm512_mul_pd(d, d));
            }
            _mm512_storeu_pd(acc.as_mut_ptr(), sum);
        }
        ((acc[0] + acc[4]) + (acc[2] + acc[6])) + ((acc[1] + acc[5]) + (acc[3] + acc[7]))
    }

    // The portable loop stays scalar (f32::max's NaN rule): explicit AVX-512 here.
    #[inline(always)]
    unsafe fn ball_bounds(
        scores: &[f32; LANES],
        qn: f32,
        margin: f32,
        radii: &[f32],
        lower: &mut [f32; LANES],
    ) -> f32 {
        use std::arch::x86_64::*;
        assert!(radii.len() >= LANES);
        // SAFETY: lengths checked above; AVX-512F guaranteed by the caller.
        unsafe {
            let zero = _mm512_setzero_ps();
            let d2 = _mm512_add_ps(_mm512_loadu_ps(scores.as_ptr()), _mm512_set1_ps(qn));
            let m = _mm512_set1_ps(margin);
            let r = _mm512_loadu_ps(radii.as_ptr());
            let near = _mm512_sqrt_ps(_mm512_max_ps(_mm512_sub_ps(d2, m), zero));
            let gap = _mm512_max_ps(_mm512_sub_ps(near, r), zero);
            let lo = _mm512_mul_ps(_mm512_mul_ps(gap, gap), _mm512_set1_ps(1.0 - 1e-6));
            let far = _mm512_add_ps(_mm512_sqrt_ps(_mm512_max_ps(_mm512_add_ps(d2, m), zero)), r);
            let hi = _mm512_mul_ps(_mm512_mul_ps(far, far), _mm512_set1_ps(1.0 + 1e-6));
            _mm512_storeu_ps(lower.as_mut_ptr(), lo);
            _mm512_reduce_min_ps(hi)
        }
    }
}

/// `Q` queries against one block: each load of a block row feeds `Q` independent
/// multiply-adds (with the query component broadcast from memory).
///
/// # Safety
/// AVX-512F and the lengths of [`Kernel::score`], with `rows.len() == Q`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn group_avx512<const Q: usize>(
    rows: &[&[f32]],
    data: &[f32],
    norms: &[f32],
    out: &mut [[f32; LANES]],
) {
    use std::arch::x86_64::*;
    let d = rows[0].len();
    // SAFETY: guaranteed by the caller.
    unsafe {
        let init = _mm512_loadu_ps(norms.as_ptr());
        let mut acc = [init; Q];
        let mut q = [std::ptr::null::<f32>(); Q];
        for (p, r) in q.iter_mut().zip(rows) {
            *p = r.as_ptr();
        }
        let p = data.as_ptr();
        for k in 0..d {
            let row = _mm512_loadu_ps(p.add(k * LANES));
            for j in 0..Q {
                acc[j] = _mm512_fmadd_ps(_mm512_set1_ps(*q[j].add(k)), row, acc[j]);
            }
        }
        for (o, a) in out.iter_mut().zip(&acc) {
            _mm512_storeu_ps(o.as_mut_ptr(), *a);
        }
    }
}

/// [`Kernel::score_list`] for `Q` queries, rows `first..first + Q` of each entry's
/// stride in `scores`.
///
/// # Safety
/// AVX-512F and the lengths checked by [`Avx512::score_list`], `rows.len() == Q`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn list_avx512<const Q: usize>(
    rows: &[&[f32]],
    list: &[u32],
    (data, norms): (&[f32], &[f32]),
    (scores, first, stride): (&mut [[f32; LANES]], usize, usize),
    mins: &mut [f32],
) {
    use std::arch::x86_64::*;
    let d = rows[0].len();
    // SAFETY: guaranteed by the caller.
    unsafe {
        let mut low = [_mm512_set1_ps(f32::INFINITY); Q];
        let mut q = [std::ptr::null::<f32>(); Q];
        for (p, r) in q.iter_mut().zip(rows) {
            *p = r.as_ptr();
        }
        for (i, &b) in list.iter().enumerate() {
            let b = b as usize;
            let p = data.as_ptr().add(b * d * LANES);
            let init = _mm512_loadu_ps(norms.as_ptr().add(b * LANES));
            let mut acc = [init; Q];
            for k in 0..d {
                let row = _mm512_loadu_ps(p.add(k * LANES));
                for j in 0..Q {
                    acc[j] = _mm512_fmadd_ps(_mm512_set1_ps(*q[j].add(k)), row, acc[j]);
                }
            }
            let out = scores.as_mut_ptr().add(i * stride + first);
            for j in 0..Q {
                _mm512_storeu_ps((*out.add(j)).as_mut_ptr(), acc[j]);
                low[j] = _mm512_min_ps(low[j], acc[j]);
            }
        }
        for j in 0..Q {
            mins[j] = _mm512_reduce_min_ps(low[j]);
        }
    }
}

/// [`Kernel::arg_min_blocks`] for `Q` queries: per query a vector of lane minima and
/// one of the blocks they came from (the first block on ties), then the first lane of
/// the smallest.
///
/// # Safety
/// AVX-512F and the lengths checked by [`Avx512::arg_min_blocks`], `rows.len() == Q`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn arg_min_avx512<const Q: usize>(
    rows: &[&[f32]],
    data: &[f32],
    norms: &[f32],
    out: &mut [(f32, u32)],
) {
    use std::arch::x86_64::*;
    let d = rows[0].len();
    // SAFETY: guaranteed by the caller.
    unsafe {
        let mut best = [_mm512_set1_ps(f32::INFINITY); Q];
        let mut from = [_mm512_setzero_si512(); Q];
        let mut q = [std::ptr::null::<f32>(); Q];
        for (p, r) in q.iter_mut().zip(rows) {
            *p = r.as_ptr();
        }
        for b in 0..norms.len() / LANES {
            let p = data.as_ptr().add(b * d * LANES);
            let init = _mm512_loadu_ps(norms.as_ptr().add(b * LANES));
            let mut acc = [init; Q];
            for k in 0..d {
                let row = _mm512_loadu_ps(p.add(k * LANES));
                for j in 0..Q {
                    acc[j] = _mm512_fmadd_ps(_mm512_set1_ps(*q[j].add(k)), row, acc[j]);
                }
            }
            let here = _mm512_set1_epi32(b as i32);
            for j in 0..Q {
                keep_smaller(acc[j], (&mut best[j], &mut from[j]), here);
            }
        }
        for j in 0..Q {
            out[j] = smallest_lane(best[j], from[j]);
        }
    }
}

/// Lane by lane, `acc` into `best` where it is smaller, and `here` into `from` there.
///
/// # Safety
/// AVX-512F.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn keep_smaller(
    acc: std::arch::x86_64::__m512,
    (best, from): (
        &mut std::arch::x86_64::__m512,
        &mut std::arch::x86_64::__m512i,
    ),
    here: std::arch::x86_64::__m512i,
) {
    use std::arch::x86_64::*;
    // SAFETY: AVX-512F guaranteed by the caller.
    unsafe {
        let lower = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(acc, *best);
        *best = _mm512_mask_mov_ps(*best, lower, acc);
        *from = _mm512_mask_mov_epi32(*from, lower, here);
    }
}

/// The smallest lane of `best` and its number `from[lane] · 16 + lane` (the first
/// such lane on ties).
///
/// # Safety
/// AVX-512F.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn smallest_lane(
    best: std::arch::x86_64::__m512,
    from: std::arch::x86_64::__m512i,
) -> (f32, u32) {
    use std::arch::x86_64::*;
    // SAFETY: AVX-512F guaranteed by the caller.
    unsafe {
        let m = _mm512_reduce_min_ps(best);
        let lane = _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(best, _mm512_set1_ps(m))
            .trailing_zeros()
            .min(LANES as u32 - 1);
        let mut blocks = [0u32; LANES];
        _mm512_storeu_si512(blocks.as_mut_ptr().cast(), from);
        (m, blocks[lane as usize] * LANES as u32 + lane)
    }
}

#[cfg(target_arch = "x86_64")]
pub(super) struct Avx2;

/// Queries per pass of the AVX2 kernel: 4 × 2 accumulators, 2 block rows and a
/// broadcast fit AVX2's 16 registers (8 queries spilled them).
#[cfg(target_arch = "x86_64")]
const AVX2_GROUP: usize = 6;

/// Queries per pass of the AVX-512 kernel.
#[cfg(target_arch = "x86_64")]
const AVX512_GROUP: usize = 8;

#[cfg(target_arch = "x86_64")]
impl Kernel for Avx2 {
    #[inline(always)]
    unsafe fn min_strided(scores: &[[f32; LANES]], first: usize, stride: usize) -> f32 {
        use std::arch::x86_64::*;
        // SAFETY: AVX2 guaranteed by the caller; each row holds 16 values.
        unsafe {
            let mut v = _mm256_set1_ps(f32::INFINITY);
            for row in scores.iter().skip(first).step_by(stride) {
                let p = row.as_ptr();
                v = _mm256_min_ps(
                    v,
                    _mm256_min_ps(_mm256_loadu_ps(p), _mm256_loadu_ps(p.add(8))),
                );
            }
            let v = _mm_min_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
            let v = _mm_min_ps(v, _mm_movehl_ps(v, v));
            _mm_cvtss_f32(_mm_min_ss(v, _mm_shuffle_ps::<1>(v, v)))
        }
    }

    #[inline(always)]
    unsafe fn le_mask(a: &[f32], b: &[f32]) -> u32 {
        use std::arch::x86_64::*;
        if a.len() < LANES || b.len() < LANES {
            return le_mask_scalar(a, b);
        }
        // SAFETY: AVX2 guaranteed by the caller; both hold 16 values.
        unsafe {
            let (pa, pb) = (a.as_ptr(), b.as_ptr());
            let lo = _mm256_cmp_ps::<_CMP_LE_OQ>(_mm256_loadu_ps(pa), _mm256_loadu_ps(pb));
            let hi =
                _mm256_cmp_ps::<_CMP_LE_OQ>(_mm256_loadu_ps(pa.add(8)), _mm256_loadu_ps(pb.add(8)));
            (_mm256_movemask_ps(lo) as u32) | (_mm256_movemask_ps(hi) as u32) << 8
        }
    }

    // The portable loop compiled for AVX2 stayed scalar (each product stored back
    // to memory, measured at 81 % of a nearest search on an AMD EPYC): explicit
    // AVX2 + FMA here, 16 lanes as two halves of 8.
    #[inline(always)]
    unsafe fn score(rows: &[&[f32]], data: &[f32], norms: &[f32], out: &mut [[f32; LANES]]) {
        check_score_shapes(rows, data, norms, out);
        for (rows, out) in rows.chunks(AVX2_GROUP).zip(out.chunks_mut(AVX2_GROUP)) {
            // SAFETY: lengths checked above; AVX2 and FMA guaranteed by the caller.
            unsafe { unrolled!(rows.len(), group_avx2(rows, data, norms, out)) }
        }
    }

    #[inline(always)]
    unsafe fn ball_bounds(
        scores: &[f32; LANES],
        qn: f32,
        margin: f32,
        radii: &[f32],
        lower: &mut [f32; LANES],
    ) -> f32 {
        use std::arch::x86_64::*;
        assert!(radii.len() >= LANES);
        let mut upper = [0.0f32; LANES];
        // SAFETY: lengths checked above; AVX2 guaranteed by the caller. The
        // operations and operand orders are those of the AVX-512 kernel (`max`
        // returns its second operand for NaN), so both give the same bounds.
        unsafe {
            let zero = _mm256_setzero_ps();
            let (qn, m) = (_mm256_set1_ps(qn), _mm256_set1_ps(margin));
            for half in 0..2 {
                let at = half * 8;
                let d2 = _mm256_add_ps(_mm256_loadu_ps(scores.as_ptr().add(at)), qn);
                let r = _mm256_loadu_ps(radii.as_ptr().add(at));
                let near = _mm256_sqrt_ps(_mm256_max_ps(_mm256_sub_ps(d2, m), zero));
                let gap = _mm256_max_ps(_mm256_sub_ps(near, r), zero);
                let lo = _mm256_mul_ps(_mm256_mul_ps(gap, gap), _mm256_set1_ps(1.0 - 1e-6));
                let far =
                    _mm256_add_ps(_mm256_sqrt_ps(_mm256_max_ps(_mm256_add_ps(d2, m), zero)), r);
                let hi = _mm256_mul_ps(_mm256_mul_ps(far, far), _mm256_set1_ps(1.0 + 1e-6));
                _mm256_storeu_ps(lower.as_mut_ptr().add(at), lo);
                _mm256_storeu_ps(upper.as_mut_ptr().add(at), hi);
            }
            // No bound is NaN (`max` with 0 above), so the vector minimum is the
            // fold's.
            Self::min16(&upper)
        }
    }
}

/// `Q` queries against one block with AVX2 + FMA (see [`group_avx512`]).
///
/// # Safety
/// AVX2 and FMA, and the lengths of [`Kernel::score`], with `rows.len() == Q`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn group_avx2<const Q: usize>(
    rows: &[&[f32]],
    data: &[f32],
    norms: &[f32],
    out: &mut [[f32; LANES]],
) {
    use std::arch::x86_64::*;
    let d = rows[0].len();
    // SAFETY: guaranteed by the caller.
    unsafe {
        let init = [
            _mm256_loadu_ps(norms.as_ptr()),
            _mm256_loadu_ps(norms.as_ptr().add(8)),
        ];
        let mut acc = [init; Q];
        let mut q = [std::ptr::null::<f32>(); Q];
        for (p, r) in q.iter_mut().zip(rows) {
            *p = r.as_ptr();
        }
        let p = data.as_ptr();
        for k in 0..d {
            let lo = _mm256_loadu_ps(p.add(k * LANES));
            let hi = _mm256_loadu_ps(p.add(k * LANES + 8));
            for j in 0..Q {
                let x = _mm256_set1_ps(*q[j].add(k));
                acc[j][0] = _mm256_fmadd_ps(x, lo, acc[j][0]);
                acc[j][1] = _mm256_fmadd_ps(x, hi, acc[j][1]);
            }
        }
        for (o, a) in out.iter_mut().zip(&acc) {
            _mm256_storeu_ps(o.as_mut_ptr(), a[0]);
            _mm256_storeu_ps(o.as_mut_ptr().add(8), a[1]);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn search_avx512(
    index: &NearestIndex,
    q: &[f32],
    out: &mut [(usize, f64)],
    s: &mut Scratch,
) -> bool {
    index.search::<Avx512<false>>(q, out, s)
}

/// [`bf16::arg_min_bf16`] as the `unrolled!` macro calls it.
///
/// # Safety
/// As [`bf16::arg_min_bf16`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn arg_min_bf16_group<const Q: usize>(
    rows: &[&[u32]],
    pairs: usize,
    blocks: (&[u32], &[f32]),
    out: &mut [(f32, u32)],
) {
    // SAFETY: passed on from the caller.
    unsafe { bf16::arg_min_bf16::<Q>(rows, pairs, blocks, out) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vnni,avx512bf16")]
fn search_avx512_vnni_bf16(
    index: &NearestIndex,
    q: &[f32],
    out: &mut [(usize, f64)],
    s: &mut Scratch,
) -> bool {
    index.search::<Avx512<true, true>>(q, out, s)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
fn search_avx512_vnni(
    index: &NearestIndex,
    q: &[f32],
    out: &mut [(usize, f64)],
    s: &mut Scratch,
) -> bool {
    index.search::<Avx512<true>>(q, out, s)
}

/// Whether the CPU has what the 8-bit cell scores need (besides AVX-512F).
#[cfg(target_arch = "x86_64")]
fn has_vnni() -> bool {
    std::arch::is_x86_feature_detected!("avx512bw")
        && std::arch::is_x86_feature_detected!("avx512vnni")
}

/// Whether the CPU has AVX-512 BF16 (for the 8-bit cells' leaf choice) and it is not
/// switched off.
#[cfg(target_arch = "x86_64")]
fn has_bf16() -> bool {
    cpu_has_bf16() && super::bf16_on()
}

/// Whether this CPU can choose the 8-bit cells' leaves in bf16, whatever is switched
/// on now.
pub(super) fn cpu_has_bf16() -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        return std::arch::is_x86_feature_detected!("avx512bf16");
    }
    false
}

/// Whether this CPU can score cells in 8 bits (AVX-512F, BW and VNNI), whatever the
/// kernel selected now.
pub(super) fn cpu_has_int8() -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        return has_vnni();
    }
    false
}

/// Whether searches on this CPU, with the kernel now selected, score cells in 8 bits.
pub(super) fn int8_runs() -> bool {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::selected() == crate::simd::Kernel::Avx512 {
        return has_vnni() && super::int8_on();
    }
    false
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn search_avx2(index: &NearestIndex, q: &[f32], out: &mut [(usize, f64)], s: &mut Scratch) -> bool {
    index.search::<Avx2>(q, out, s)
}

pub(super) fn dispatch(
    index: &NearestIndex,
    q: &[f32],
    out: &mut [(usize, f64)],
    s: &mut Scratch,
) -> bool {
    match crate::simd::selected() {
        // SAFETY: `selected` returns a kernel only when the CPU supports it.
        #[cfg(target_arch = "x86_64")]
        crate::simd::Kernel::Avx512 if has_vnni() && super::int8_on() => unsafe {
            if has_bf16() {
                search_avx512_vnni_bf16(index, q, out, s)
            } else {
                search_avx512_vnni(index, q, out, s)
            }
        },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        crate::simd::Kernel::Avx512 => unsafe { search_avx512(index, q, out, s) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        crate::simd::Kernel::Avx2 => unsafe { search_avx2(index, q, out, s) },
        _ => index.search::<Portable>(q, out, s),
    }
}
