//! Cells scored in 8-bit integers: four dimensions per multiply-add instead of one.
//!
//! Scoring in f32 was most of a search on clustered data (at 1 066 centres, stopping
//! the search after each step: the leaf choice and the cells' f32 scores ≈ 80 % of
//! it). AVX-512 VNNI's `vpdpbusd` multiplies 64 pairs of bytes and adds them in fours
//! to 16 lanes of i32 per instruction, at about the rate of one 16-wide f32
//! multiply-add. Eight bits suffice to pick candidates when both sides are taken
//! relative to the cell's own centre `m` (its queries lie within `R` of it, its
//! centres near it) and each centre has a scale of its own; exactness comes as in the
//! f32 path: every centre whose lower bound is within the best upper bound is
//! re-scored in f64, so the answers are bit for bit those of the other paths.
//!
//! For a query `q` of the cell let `p = q − m` (computed in f32: `p̃`) and for each
//! centre `aᵢ = cᵢ − m`: `‖q − cᵢ‖² = ‖p‖² + Tᵢ` with `Tᵢ = ‖aᵢ‖² − 2·p·aᵢ`, so the
//! nearest centre has the smallest `Tᵢ`. Centre `i` is stored as `ĉᵢ = round(aᵢ/sᵢ)`
//! (its own scale), the query as `q̂ = round(p̃/s_q)` (`s_q` the cell's, see
//! [`cell_query_scale`], clamped to ±127); the kernel computes `Qᵢ = q̂·ĉᵢ` exactly
//! in i32 and `Sᵢ = ‖aᵢ‖² − 2·s_q·sᵢ·Qᵢ` in one f32 multiply-add. With the residuals
//! `r_q = p̃ − s_q·q̂` and `rᵢ = aᵢ − sᵢ·ĉᵢ`, `P = ‖p̃‖`, `Rq = ‖r_q‖`, `Aᵢ ≥ ‖aᵢ‖` and
//! `Rᵢ ≥ ‖rᵢ‖`:
//!
//! `p·aᵢ − s_q·sᵢ·Qᵢ = s_q·q̂·rᵢ + r_q·aᵢ + (p − p̃)·aᵢ`, so
//! `|p·aᵢ − s_q·sᵢ·Qᵢ| ≤ (P + Rq)·Rᵢ + Rq·Aᵢ + u·P·Aᵢ`
//!
//! and `|Sᵢ − Tᵢ| ≤ Eᵢ`: twice that plus the f32 roundings (see [`lane_terms`]). The
//! kernel keeps `Sᵢ − Eᵢ`, a lower bound of `Tᵢ`, and the smallest `Sⱼ + Eⱼ`, an upper
//! bound of the smallest `T`: only the centres whose lower bound is within it can be
//! the nearest.

use std::ops::Range;

use rayon::prelude::*;

use super::cells::CELL_ROWS;
use super::kernels::Kernel;
use super::{Ball, NearestIndex, Scratch, LANES};

/// Most bytes of quantized cells an index holds, as a multiple of its f32 blocks and
/// exact centres, and at most; the cells past it keep the f32 path. A cell lists up to
/// a quarter of all blocks, so every centre has a copy in each cell that lists it: at
/// 19 999 subclusters (one sample each) the codes of every cell take 37 MB, 4.0× the
/// f32 blocks and exact centres (9.4 MB), and building them 60–130 ms.
const BUDGET_FACTOR: usize = 4;
const BUDGET_BYTES: usize = 64 << 20;

/// Smallest scale of a centre or a query: keeps `2·s_q·sᵢ` a normal f32 (a smaller
/// one only makes the codes coarser, never wrong).
const MIN_SCALE: f64 = 1e-15;

/// Largest cell radius and centre offset quantized, so that every score and bound
/// stays finite in f32.
const MAX_EXTENT: f64 = 1e15;

/// Most dimensions: `Qᵢ` (at most `dim · 255 · 127` in size) stays exact in f32.
const MAX_DIM: usize = 512;

/// One quantized cell: its frame and, per block of 16 of its centres, their codes and
/// per lane the numbers the kernel and the bounds need.
#[derive(Debug, Clone, Default)]
pub(super) struct QuantCell {
    /// The frame `m` (the leaf's ball centre as the index stores it).
    frame: Vec<f32>,
    /// The queries' scale `s_q` and its inverse, one for the whole cell (see
    /// [`query_scale`]).
    query_scale: (f32, f32),
    /// Per block, `row / 4` groups of 64 bytes: lane `l`'s dimensions `4g..4g + 4` at
    /// bytes `64g + 4l..`, as `vpdpbusd` pairs them with a query's four bytes; each
    /// byte is `ĉᵢₖ + 128` (the instruction's unsigned side; the query is the signed
    /// one, so that its four bytes can be broadcast from memory).
    data: Vec<u8>,
    /// Per block, per lane (here and below): `‖aᵢ‖²` (+∞ for padding).
    weights: Vec<f32>,
    /// `−2·sᵢ·s_q`, rounded once.
    scales: Vec<f32>,
    /// `Eᵢ = (P + Rq)·αᵢ + Rq·βᵢ + γᵢ` ([`lane_terms`]).
    alpha: Vec<f32>,
    beta: Vec<f32>,
    gamma: Vec<f32>,
    /// The centre's place in the index (`block · 16 + lane`; `u32::MAX`: padding).
    slots: Vec<u32>,
}

impl QuantCell {
    /// Number of blocks.
    pub(super) fn blocks(&self) -> usize {
        self.weights.len() / LANES
    }

    /// Whether the arrays hold `blocks()` blocks of rows of `row` bytes.
    pub(super) fn is_whole(&self, row: usize) -> bool {
        let lanes = self.blocks() * LANES;
        self.data.len() == lanes * row
            && [&self.scales, &self.alpha, &self.beta, &self.gamma]
                .iter()
                .all(|v| v.len() == lanes)
    }
}

/// The quantized cells of an index.
#[derive(Debug, Clone, Default)]
pub(super) struct QuantCells {
    /// Bytes per code: the dimension rounded up to 4.
    row: usize,
    /// Per leaf of the index: its cell in `cells` (`u32::MAX`: none).
    of_leaf: Vec<u32>,
    /// Each cell's arrays of its own (copied into one array, they were a third of
    /// building the codes).
    cells: Vec<QuantCell>,
}

/// Bytes one block of codes takes, with its lanes' seven numbers.
fn block_bytes(row: usize) -> usize {
    row * LANES + 28 * LANES
}

/// A lane's `(αᵢ, βᵢ, γᵢ)` from `Aᵢ` and `Rᵢ` (both already bounds of the exact
/// norms), so that `Eᵢ = (P + Rq)·αᵢ + Rq·βᵢ + γᵢ` bounds `|Sᵢ − Tᵢ|` and what rounds in
/// `Sᵢ ± Eᵢ`.
///
/// With `u` the unit roundoff and `ε = 2u` (f32's machine epsilon): twice the offset of
/// the module's note, `2·(P + Rq)·Rᵢ + 2·Rq·Aᵢ + ε·P·Aᵢ`; `‖aᵢ‖²` rounded to f32 (`u·Aᵢ²`);
/// `2·s_q·sᵢ` rounded (`2u` relative, both scales normal) times `|Qᵢ|`, with
/// `s_q·sᵢ·|Qᵢ| ≤ K = (P + Rq)·(Aᵢ + Rᵢ) + ε·P·Aᵢ`; the multiply-add (`u·(Aᵢ² + 2K)`);
/// `Sᵢ ± Eᵢ` (`u·(|Sᵢ| + Eᵢ)`, `|Sᵢ| ≤ Aᵢ² + 2K + Eᵢ`). Together below
/// `(P + Rq)·(2Rᵢ + 16ε·(Aᵢ + Rᵢ)) + Rq·2Aᵢ + 8ε·Aᵢ² + 2ε·Eᵢ`; the factor `1 + 10⁻³`
/// covers the last term and the f32 arithmetic of `Eᵢ` itself.
fn lane_terms(extent: f64, resid: f64) -> (f32, f32, f32) {
    let eps = f64::from(f32::EPSILON);
    let up = |x: f64| (x * (1.0 + 1e-3)) as f32;
    (
        up(2.0 * resid + 16.0 * eps * (extent + resid)),
        up(2.0 * extent),
        up(8.0 * eps * extent * extent) + 1e-30,
    )
}

impl QuantCells {
    /// Quantizes the cells of `index` (its cells built), leaf by leaf until the
    /// budget is spent; `balls` are the stored leaf balls, `lanes` each cell's centres
    /// within reach ([`super::cells::Cells::build`]).
    pub(super) fn build(index: &NearestIndex, balls: &[Ball], lanes: &[Vec<u32>]) -> QuantCells {
        let dim = index.dim;
        let row = dim.div_ceil(4) * 4;
        let mut out = QuantCells {
            row,
            of_leaf: vec![u32::MAX; index.leaves.len()],
            ..QuantCells::default()
        };
        // Codes no kernel of this CPU can read are not built.
        if dim == 0 || dim > MAX_DIM || !super::kernels::cpu_has_int8() {
            return out;
        }
        let f32_bytes = 4 * index.block_data.len() + 8 * index.centers64.len();
        let budget = (BUDGET_FACTOR * f32_bytes).min(BUDGET_BYTES);
        let mut chosen = Vec::new();
        let mut bytes = 0;
        for (leaf, within) in lanes.iter().enumerate() {
            if index.cells.reach2(leaf) > 0.0 && !within.is_empty() {
                bytes += within.len().div_ceil(LANES) * block_bytes(row);
                if bytes > budget {
                    break;
                }
                chosen.push(leaf);
            }
        }
        let built: Vec<(usize, Option<QuantCell>)> = chosen
            .into_par_iter()
            .map(|leaf| {
                let reach2 = index.cells.reach2(leaf);
                let centre = |slot: u32| {
                    let at = slot as usize * dim;
                    &index.centers64[at..at + dim]
                };
                let frame = (balls[leaf].0.as_slice(), reach2);
                (leaf, build_cell(frame, &lanes[leaf], centre, row))
            })
            .collect();
        for (leaf, cell) in built {
            if let Some(cell) = cell {
                out.of_leaf[leaf] = out.cells.len() as u32;
                out.cells.push(cell);
            }
        }
        out
    }

    /// Leaf `leaf`'s quantized cell, if it has one.
    pub(super) fn cell(&self, leaf: usize) -> Option<&QuantCell> {
        let c = *self.of_leaf.get(leaf)?;
        self.cells.get(c as usize)
    }

    /// Number of quantized cells.
    pub(super) fn len(&self) -> usize {
        self.cells.len()
    }
}

/// Whether `x` is at most [`MAX_EXTENT`] (false for NaN).
fn within_extent(x: f64) -> bool {
    x <= MAX_EXTENT
}

/// [`built_cell`], compiled for AVX-512 where the CPU has it (its loops over the
/// dimensions then take 8 values per instruction: building the codes was 3× the rest
/// of the index at 9 940 centres).
fn build_cell<'a>(
    frame: (&[f64], f32),
    lanes: &[u32],
    centre: impl Fn(u32) -> &'a [f64],
    row: usize,
) -> Option<QuantCell> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512F.
        return unsafe { built_cell_avx512(frame, lanes, centre, row) };
    }
    built_cell(frame, lanes, centre, row)
}

/// [`built_cell`] with AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn built_cell_avx512<'a>(
    frame: (&[f64], f32),
    lanes: &[u32],
    centre: impl Fn(u32) -> &'a [f64],
    row: usize,
) -> Option<QuantCell> {
    built_cell(frame, lanes, centre, row)
}

/// The codes of the centres `centre(slot)` of `lanes` relative to the frame `m` (an
/// f32 vector, held exactly in f64), for a cell of `R²` `reach2`, in rows of `row`
/// bytes; `None` where magnitudes could overflow the f32 bounds.
#[inline(always)]
fn built_cell<'a>(
    (m, reach2): (&[f64], f32),
    lanes: &[u32],
    centre: impl Fn(u32) -> &'a [f64],
    row: usize,
) -> Option<QuantCell> {
    let dim = m.len();
    if !within_extent(f64::from(reach2).sqrt()) {
        return None;
    }
    let blocks = lanes.len().div_ceil(LANES);
    let query_scale = cell_query_scale((m, reach2), lanes, &centre);
    let mut b = QuantCell {
        frame: m.iter().map(|&x| x as f32).collect(),
        query_scale,
        data: vec![128; blocks * row * LANES],
        weights: vec![f32::INFINITY; blocks * LANES],
        scales: vec![0.0; blocks * LANES],
        alpha: vec![0.0; blocks * LANES],
        beta: vec![0.0; blocks * LANES],
        gamma: vec![0.0; blocks * LANES],
        slots: vec![u32::MAX; blocks * LANES],
    };
    let (mut a, mut codes) = (vec![0.0f64; dim], vec![0.0f64; dim]);
    for (i, &slot) in lanes.iter().enumerate() {
        for ((a, c), m) in a.iter_mut().zip(centre(slot)).zip(m) {
            *a = c - m;
        }
        let sq: f64 = a.iter().map(|x| x * x).sum();
        let extent = sq.sqrt() * (1.0 + 1e-9);
        if !within_extent(extent) {
            return None;
        }
        let largest = a.iter().fold(0.0f64, |acc, x| acc.max(x.abs()));
        let scale = (largest / 127.0).max(MIN_SCALE) as f32;
        let (s, inv) = (f64::from(scale), 1.0 / f64::from(scale));
        // Any integer codes are right (the residual is taken with them): |x|·inv is
        // at most 127 up to rounding, which the clamp guards.
        for (code, &x) in codes.iter_mut().zip(&a) {
            *code = round_small(x * inv).clamp(-127.0, 127.0);
        }
        let r2: f64 = a
            .iter()
            .zip(&codes)
            .map(|(x, c)| (x - s * c) * (x - s * c))
            .sum();
        let at = (i / LANES) * row * LANES + (i % LANES) * 4;
        for (k, &code) in codes.iter().enumerate() {
            b.data[at + (k / 4) * 64 + k % 4] = (code as i32 + 128) as u8;
        }
        // The offsets carry f64 rounding (≈ 2⁻⁵² of `Aᵢ`): the residual's bound takes
        // it up, and both bounds their f32 rounding.
        let resid = (r2.sqrt() + 1e-15 * extent) * (1.0 + 1e-6);
        let (alpha, beta, gamma) = lane_terms(extent * (1.0 + 1e-6), resid);
        b.weights[i] = sq as f32;
        // A product of two f32 is exact in f64: one rounding, as the bounds allow.
        b.scales[i] = (-2.0 * f64::from(scale) * f64::from(query_scale.0)) as f32;
        b.alpha[i] = alpha;
        b.beta[i] = beta;
        b.gamma[i] = gamma;
        b.slots[i] = slot;
    }
    Some(b)
}

/// The queries' scale of a cell with frame `m` and `R²` `reach2`, from its centres
/// within `R` (those of queries like its own): the largest offset of theirs in any
/// dimension codes as 127. A query's own largest offset had set its scale, a
/// reduction and a division in the middle of each code; one scale per cell also
/// folds `s_q` into the centres' `−2·sᵢ` (a product per block and query fewer in the
/// kernel). A query that reaches farther is coded again at the cell's scale times the
/// power of two that holds it ([`Quantized::factor`]; 1.4 % of the bench's queries at
/// 1 066 centres), which scales `−2·sᵢ·s_q` exactly.
fn cell_query_scale<'a>(
    (m, reach2): (&[f64], f32),
    lanes: &[u32],
    centre: &impl Fn(u32) -> &'a [f64],
) -> (f32, f32) {
    let r2 = f64::from(reach2);
    let mut largest = 0.0f64;
    for &slot in lanes {
        let c = centre(slot);
        let sq: f64 = c.iter().zip(m).map(|(c, m)| (c - m) * (c - m)).sum();
        if sq <= r2 {
            largest = c
                .iter()
                .zip(m)
                .fold(largest, |acc, (c, m)| acc.max((c - m).abs()));
        }
    }
    query_scale(largest as f32)
}

/// `x` rounded to an integer (to nearest, ties to even) for `|x| < 2⁵¹`, by adding and
/// taking off 1.5·2⁵²: `f64::round` is a call into libm on targets without SSE4.1,
/// and was a third of building the codes.
#[inline(always)]
fn round_small(x: f64) -> f64 {
    const SHIFT: f64 = 6_755_399_441_055_744.0; // 1.5 · 2⁵²
    (x + SHIFT) - SHIFT
}

/// What quantizing a query gives besides its bytes: `‖p̃‖²` and `‖r_q‖²` (both summed
/// in f32, in any order) and `−128·Σₖ q̂ₖ`, which turns the kernel's sums of
/// `(ĉᵢₖ + 128)·q̂ₖ` into `Qᵢ`.
#[derive(Debug, Clone, Copy)]
pub(super) struct Quantized {
    /// The power of two by which the query's scale exceeds its cell's (1 for most).
    pub factor: f32,
    pub p2: f32,
    pub r2: f32,
    pub bias: i32,
}

impl Default for Quantized {
    fn default() -> Quantized {
        Quantized {
            factor: 1.0,
            p2: 0.0,
            r2: 0.0,
            bias: 0,
        }
    }
}

/// The power of two `f ≥ 1` by which a cell's query scale `s` must grow so that an
/// offset `largest` codes within 127, with `1/f`; `None` where it is not finite.
fn wider(largest: f32, (s, inv): (f32, f32)) -> Option<(f32, f32)> {
    let need = largest * inv * (1.0 / 127.0);
    if !need.is_finite() {
        return None;
    }
    let mut f = 1.0f32;
    // At most ≈ 2⁹⁰ (offsets up to MAX_EXTENT over a scale down to MIN_SCALE).
    while f < need && f < 1e30 {
        f *= 2.0;
    }
    (s * f).is_finite().then_some((f, 1.0 / f))
}

/// `(s_q, 1/s_q)` that code an offset `largest` as 127 (`s_q` itself need only be near
/// `1/inv`: the residual is taken with it).
fn query_scale(largest: f32) -> (f32, f32) {
    let largest = largest.max((127.0 * MIN_SCALE) as f32);
    (largest * (1.0 / 127.0), 127.0 / largest)
}

/// The query `q`'s codes `q̂ₖ` in `cell`'s frame into `bytes` (`row` of them, zeros
/// past `q.len()`), one dimension at a time.
pub(super) fn quantize_portable(q: &[f32], cell: &QuantCell, bytes: &mut [u8]) -> Quantized {
    let p: Vec<f32> = q.iter().zip(&cell.frame).map(|(a, b)| a - b).collect();
    let (mut scale, mut inv) = cell.query_scale;
    let mut out = Quantized::default();
    // As the vector code decides: where some offset codes past 127.
    if p.iter().any(|&x| (x * inv).round_ties_even().abs() > 127.0) {
        let largest = p.iter().fold(0.0f32, |acc, x| acc.max(x.abs()));
        if let Some((f, f_inv)) = wider(largest, (scale, inv)) {
            (scale, inv, out.factor) = (scale * f, inv * f_inv, f);
        }
    }
    bytes.fill(0);
    for (&x, byte) in p.iter().zip(bytes.iter_mut()) {
        // A code that is not a number is the vector code's: −127.
        let code = (x * inv).round_ties_even().clamp(-127.0, 127.0);
        let code = if code.is_nan() { -127.0 } else { code };
        let r = (-code).mul_add(scale, x);
        out.p2 += x * x;
        out.r2 += r * r;
        out.bias -= 128 * code as i32;
        *byte = code as i8 as u8;
    }
    out
}

/// Per query of a chunk, what the kernels read: `P + Rq` and `Rq` (taken up from their
/// f32 sums of squares) and the bias.
#[derive(Debug, Clone, Copy)]
pub(super) struct ChunkCodes {
    /// Each query's [`Quantized::factor`], and whether any is not 1.
    pub factor: [f32; CELL_ROWS],
    pub scaled: bool,
    pub pq: [f32; CELL_ROWS],
    pub rq: [f32; CELL_ROWS],
    pub bias: [i32; CELL_ROWS],
}

impl ChunkCodes {
    /// From the quantized queries of a chunk (`dim`: their dimension); 16 at once, so
    /// that the square roots take one vector.
    #[inline(always)]
    pub(super) fn of(q: &[Quantized; CELL_ROWS], dim: usize) -> ChunkCodes {
        let eps = f32::EPSILON;
        // The sums of squares round by less than (dim + 2)·u relative; a square root
        // and a product by u each.
        let grow = 1.0 + (dim as f32 + 8.0) * eps;
        let up = 1.0 + 4.0 * eps;
        let root = |x: f32| (x * grow).sqrt() * up;
        let rq: [f32; CELL_ROWS] = std::array::from_fn(|j| root(q[j].r2));
        ChunkCodes {
            factor: std::array::from_fn(|j| q[j].factor),
            scaled: q.iter().any(|q| q.factor != 1.0),
            pq: std::array::from_fn(|j| (root(q[j].p2) + rq[j]) * up),
            rq,
            bias: std::array::from_fn(|j| q[j].bias),
        }
    }
}

/// The bounds of the blocks of `cell` for the query codes `rows` (`row` bytes each;
/// their numbers in `codes` from `first`), one dimension at a time: row `j`'s lower
/// bounds `Sᵢ − Eᵢ` of block `b` into `scores[b · stride + j]`, its smallest upper
/// bound `Sᵢ + Eᵢ` into `mins[j]`.
pub(super) fn score_portable(
    rows: &[&[u8]],
    (cell, row): (&QuantCell, usize),
    (codes, first): (&ChunkCodes, usize),
    (scores, stride): (&mut [[f32; LANES]], usize),
    mins: &mut [f32],
) {
    let cells = cell;
    for (j, q) in rows.iter().enumerate() {
        let c = first + j;
        let mut low = f32::INFINITY;
        for b in 0..cell.blocks() {
            let data = &cells.data[b * row * LANES..(b + 1) * row * LANES];
            let out = &mut scores[b * stride + j];
            for (lane, o) in out.iter_mut().enumerate() {
                let at = b * LANES + lane;
                let mut sum = codes.bias[c];
                for (k, &byte) in q[..row].iter().enumerate() {
                    let centre = data[(k / 4) * 64 + lane * 4 + k % 4];
                    sum += i32::from(centre) * i32::from(byte as i8);
                }
                // Times a power of two: exact.
                let g = cells.scales[at] * codes.factor[c];
                let s = (sum as f32).mul_add(g, cells.weights[at]);
                let e = codes.pq[c].mul_add(
                    cells.alpha[at],
                    codes.rq[c].mul_add(cells.beta[at], cells.gamma[at]),
                );
                *o = s - e;
                low = low.min(s + e);
            }
        }
        mins[j] = low;
    }
}

/// The lanes of the 16 values from `at` that lie before `end`, as a mask (none when
/// `at` is past `end`).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) fn tail_mask(at: usize, end: usize) -> u16 {
    match end.saturating_sub(at) {
        0 => 0,
        n if n >= LANES => 0xffff,
        n => ((1u32 << n) - 1) as u16,
    }
}

/// [`Kernel::quantize`] for AVX-512: 16 dimensions per vector, the tail masked.
///
/// # Safety
/// AVX-512F; `cell`'s frame holds at least `q.len()` values, `bytes` `q.len()`
/// rounded up to 4.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn quantize_avx512(q: &[f32], cell: &QuantCell, bytes: &mut [u8]) -> Quantized {
    // The encoders' dimensions as constants: loops of one, two or four vectors.
    // SAFETY: passed on from the caller.
    unsafe {
        match q.len() {
            16 => quantize_dims(q, cell, bytes, 16),
            32 => quantize_dims(q, cell, bytes, 32),
            64 => quantize_dims(q, cell, bytes, 64),
            dim => quantize_dims(q, cell, bytes, dim),
        }
    }
}

/// [`quantize_avx512`] for `q.len() == dim`.
///
/// # Safety
/// As [`quantize_avx512`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn quantize_dims(q: &[f32], cell: &QuantCell, bytes: &mut [u8], dim: usize) -> Quantized {
    use std::arch::x86_64::*;
    let frame = cell.frame.as_slice();
    assert!(q.len() == dim && frame.len() >= dim && bytes.len() >= dim.div_ceil(4) * 4);
    // SAFETY: AVX-512F guaranteed by the caller; lengths asserted above.
    unsafe {
        let (mut out, over) = code_pass(q, frame, bytes, dim, cell.query_scale);
        if over == 0 {
            return out;
        }
        // An offset past the cell's scale: the largest, and the scale that holds it.
        let mut largest = _mm512_setzero_ps();
        for at in (0..dim).step_by(LANES) {
            let k = tail_mask(at, dim);
            let p = _mm512_sub_ps(
                _mm512_maskz_loadu_ps(k, q.as_ptr().add(at)),
                _mm512_maskz_loadu_ps(k, frame.as_ptr().add(at)),
            );
            largest = _mm512_max_ps(largest, _mm512_abs_ps(p));
        }
        let (s, inv) = cell.query_scale;
        if let Some((f, f_inv)) = wider(_mm512_reduce_max_ps(largest), (s, inv)) {
            (out, _) = code_pass(q, frame, bytes, dim, (s * f, inv * f_inv));
            out.factor = f;
        }
        out
    }
}

/// One pass of [`quantize_dims`] at the scale `(s, 1/s)`: the codes into `bytes`, and
/// the lanes where an offset coded past 127 (clamped) in any vector.
///
/// # Safety
/// AVX-512F; `q` and `frame` hold `dim` values, `bytes` `dim` rounded up to 4.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn code_pass(
    q: &[f32],
    frame: &[f32],
    bytes: &mut [u8],
    dim: usize,
    (s, inv): (f32, f32),
) -> (Quantized, u16) {
    use std::arch::x86_64::*;
    let row = dim.div_ceil(4) * 4;
    // SAFETY: AVX-512F guaranteed by the caller; masked loads stay within `dim` values
    // of `q` and `frame`, masked stores within `row` bytes.
    unsafe {
        let (s, inv) = (_mm512_set1_ps(s), _mm512_set1_ps(inv));
        let (top, bottom) = (_mm512_set1_epi32(127), _mm512_set1_epi32(-127));
        let (mut p2, mut r2) = (_mm512_setzero_ps(), _mm512_setzero_ps());
        let mut sum = _mm512_setzero_si512();
        let mut over = 0u16;
        // No closures here: a closure does not take on the caller's target features,
        // and its intrinsics would be calls. Whole vectors (the dimensions of the
        // encoders, 16·k) take no masks.
        let whole = dim == row && dim.is_multiple_of(LANES);
        for at in (0..dim).step_by(LANES) {
            // Zeros past `dim` (masked loads) give zero codes up to `row`.
            let k = if whole { 0xffff } else { tail_mask(at, dim) };
            let p = _mm512_sub_ps(
                _mm512_maskz_loadu_ps(k, q.as_ptr().add(at)),
                _mm512_maskz_loadu_ps(k, frame.as_ptr().add(at)),
            );
            p2 = _mm512_fmadd_ps(p, p, p2);
            // Rounds to nearest (ties to even), the default rounding mode; a code past
            // 127 (or of an offset that is not a number: i32::MIN) is clamped, its
            // residual taken with the clamped code.
            let raw = _mm512_cvtps_epi32(_mm512_mul_ps(p, inv));
            let code = _mm512_max_epi32(_mm512_min_epi32(raw, top), bottom);
            over |= _mm512_cmpneq_epi32_mask(raw, code);
            let r = _mm512_fnmadd_ps(_mm512_cvtepi32_ps(code), s, p);
            r2 = _mm512_fmadd_ps(r, r, r2);
            sum = _mm512_add_epi32(sum, code);
            let k = if whole { 0xffff } else { tail_mask(at, row) };
            _mm512_mask_cvtepi32_storeu_epi8(bytes.as_mut_ptr().add(at).cast(), k, code);
        }
        let out = Quantized {
            factor: 1.0,
            p2: _mm512_reduce_add_ps(p2),
            r2: _mm512_reduce_add_ps(r2),
            // At most 127·dim in size (MAX_DIM).
            bias: _mm512_reduce_add_epi32(sum) * -128,
        };
        (out, over)
    }
}

/// [`Kernel::score_int8`] with AVX-512 VNNI, `Q` query codes per pass over a block:
/// each 64-byte load of a block's codes feeds `Q` `vpdpbusd`s (four dimensions of 16
/// centres each, the query's four bytes broadcast from memory).
///
/// # Safety
/// AVX-512F, AVX-512BW and AVX-512 VNNI; the lengths of [`score_portable`], with
/// `rows.len() == Q`, every row `row` bytes long and the cell whole for that row.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn score_vnni<const Q: usize>(
    rows: &[&[u8]],
    cell: (&QuantCell, usize),
    codes: (&ChunkCodes, usize),
    scores: (&mut [[f32; LANES]], usize, usize),
    mins: &mut [f32],
) {
    // SAFETY: passed on from the caller.
    unsafe {
        if codes.0.scaled {
            score_vnni_at::<Q, true>(rows, cell, codes, scores, mins)
        } else {
            score_vnni_at::<Q, false>(rows, cell, codes, scores, mins)
        }
    }
}

/// [`score_vnni`], where `SCALED` some query's scale is its cell's times a power of
/// two ([`Quantized::factor`]) and else every one's is the cell's.
///
/// # Safety
/// As [`score_vnni`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn score_vnni_at<const Q: usize, const SCALED: bool>(
    rows: &[&[u8]],
    (cells, row): (&QuantCell, usize),
    (codes, first): (&ChunkCodes, usize),
    (scores, at, stride): (&mut [[f32; LANES]], usize, usize),
    mins: &mut [f32],
) {
    use std::arch::x86_64::*;
    let groups = row / 4;
    // SAFETY: guaranteed by the caller.
    unsafe {
        let mut low = [_mm512_set1_ps(f32::INFINITY); Q];
        let mut q = [std::ptr::null::<u8>(); Q];
        // The chunk's numbers copied into arrays of `Q`, every index below a constant:
        // one loop of a length LLVM could not see (a zip with the chunk's rest) kept
        // the accumulators on the stack, stored and loaded again at every block.
        let (mut bias, mut pq, mut rq) = ([0i32; Q], [0.0f32; Q], [0.0f32; Q]);
        let mut factor = [1.0f32; Q];
        for j in 0..Q {
            q[j] = rows[j].as_ptr();
            bias[j] = codes.bias[first + j];
            factor[j] = codes.factor[first + j];
            pq[j] = codes.pq[first + j];
            rq[j] = codes.rq[first + j];
        }
        for b in 0..cells.blocks() {
            let p = cells.data.as_ptr().add(b * groups * 64);
            let mut acc = [_mm512_setzero_si512(); Q];
            for j in 0..Q {
                acc[j] = _mm512_set1_epi32(bias[j]);
            }
            if Q <= 4 {
                // Few queries (a cell's share of a tile is often 1–4 where the model has
                // many small cells): two chains per query, even and odd groups, so that
                // the instruction's latency does not set the pace.
                let mut odd = [_mm512_setzero_si512(); Q];
                for k in (0..groups).step_by(2) {
                    let even_codes = _mm512_loadu_si512(p.add(k * 64).cast());
                    let more = k + 1 < groups;
                    let odd_codes = if more {
                        _mm512_loadu_si512(p.add((k + 1) * 64).cast())
                    } else {
                        _mm512_setzero_si512()
                    };
                    for j in 0..Q {
                        let four = q[j].add(k * 4).cast::<i32>().read_unaligned();
                        acc[j] = _mm512_dpbusd_epi32(acc[j], even_codes, _mm512_set1_epi32(four));
                        if more {
                            let four = q[j].add(k * 4 + 4).cast::<i32>().read_unaligned();
                            odd[j] =
                                _mm512_dpbusd_epi32(odd[j], odd_codes, _mm512_set1_epi32(four));
                        }
                    }
                }
                for j in 0..Q {
                    acc[j] = _mm512_add_epi32(acc[j], odd[j]);
                }
            } else {
                for k in 0..groups {
                    let centres = _mm512_loadu_si512(p.add(k * 64).cast());
                    for j in 0..Q {
                        let four = q[j].add(k * 4).cast::<i32>().read_unaligned();
                        acc[j] = _mm512_dpbusd_epi32(acc[j], centres, _mm512_set1_epi32(four));
                    }
                }
            }
            // Loads written out: a closure would not take on the target features.
            let w = _mm512_loadu_ps(cells.weights.as_ptr().add(b * LANES));
            let sc = _mm512_loadu_ps(cells.scales.as_ptr().add(b * LANES));
            let alpha = _mm512_loadu_ps(cells.alpha.as_ptr().add(b * LANES));
            let beta = _mm512_loadu_ps(cells.beta.as_ptr().add(b * LANES));
            let gamma = _mm512_loadu_ps(cells.gamma.as_ptr().add(b * LANES));
            let out = scores.as_mut_ptr().add(b * stride + at);
            for j in 0..Q {
                // Times a power of two: exact, as the portable code's.
                let g = if SCALED {
                    _mm512_mul_ps(sc, _mm512_set1_ps(factor[j]))
                } else {
                    sc
                };
                let s = _mm512_fmadd_ps(_mm512_cvtepi32_ps(acc[j]), g, w);
                let e = _mm512_fmadd_ps(
                    _mm512_set1_ps(pq[j]),
                    alpha,
                    _mm512_fmadd_ps(_mm512_set1_ps(rq[j]), beta, gamma),
                );
                _mm512_storeu_ps((*out.add(j)).as_mut_ptr(), _mm512_sub_ps(s, e));
                low[j] = _mm512_min_ps(low[j], _mm512_add_ps(s, e));
            }
        }
        for j in 0..Q {
            mins[j] = _mm512_reduce_min_ps(low[j]);
        }
    }
}

impl NearestIndex {
    /// Makes room in `s` for the codes of a tile of `n` queries.
    pub(super) fn prepare_codes(&self, n: usize, s: &mut Scratch) {
        s.codes.resize(n * self.quant.row, 0);
        s.quantized.resize(n, Quantized::default());
    }

    /// Quantizes query `t` of the tile `queries` relative to leaf `leaf`'s cell, if it
    /// is quantized, into `codes` and `quantized` (a scratch's, sized by
    /// [`prepare_codes`](Self::prepare_codes)); `‖q − m‖²` as the code found it (see
    /// [`Quantized::p2`]), or `None` where the leaf has no 8-bit cell.
    #[inline(always)]
    pub(super) fn quantize_query<K: Kernel>(
        &self,
        leaf: usize,
        queries: &[f32],
        t: usize,
        (codes, quantized): (&mut [u8], &mut [Quantized]),
    ) -> Option<f32> {
        let cell = self.quant.cell(leaf)?;
        let (dim, row) = (self.dim, self.quant.row);
        let q = &queries[t * dim..(t + 1) * dim];
        let bytes = &mut codes[t * row..(t + 1) * row];
        // SAFETY: `dispatch` picked K for this CPU; the cell's frame holds `dim` values,
        // `bytes` `row`.
        quantized[t] = unsafe { K::quantize(q, cell, bytes) };
        Some(quantized[t].p2)
    }

    /// Answers the queries `s.order[span]` of leaf `leaf`'s quantized cell into `out`
    /// (distances square-rooted), as [`NearestIndex::search_cells`] answers a cell's
    /// queries; `false` (nothing done) when the leaf has none.
    #[inline(always)]
    pub(super) fn search_quantized<K: Kernel>(
        &self,
        leaf: usize,
        span: Range<usize>,
        queries: &[f32],
        out: &mut [(usize, f64)],
        s: &mut Scratch,
    ) -> bool {
        let Some(cell) = self.quant.cell(leaf) else {
            return false;
        };
        let order = std::mem::take(&mut s.order);
        self.score_quantized::<K>(cell, &order[span], queries, out, s);
        s.order = order;
        true
    }

    #[inline(always)]
    fn score_quantized<K: Kernel>(
        &self,
        cell: &QuantCell,
        members: &[u32],
        queries: &[f32],
        out: &mut [(usize, f64)],
        s: &mut Scratch,
    ) {
        let (dim, row) = (self.dim, self.quant.row);
        let blocks = cell.blocks();
        // Whole fours of blocks for the candidates' masks, the padding +∞.
        let quads = blocks.div_ceil(4);
        s.leaf_scores.resize(quads * 4 * CELL_ROWS, [0.0; LANES]);
        // Filled as one run of f32 (filled row by row, LLVM wrote each value with a
        // scatter: 4 % of a search at 1 066 centres).
        s.leaf_scores[blocks * CELL_ROWS..quads * 4 * CELL_ROWS]
            .as_flattened_mut()
            .fill(f32::INFINITY);
        for chunk in members.chunks(CELL_ROWS) {
            let n = chunk.len();
            let mut quantized = [Quantized::default(); CELL_ROWS];
            let mut rows: [&[u8]; CELL_ROWS] = [&[]; CELL_ROWS];
            for (j, &t) in chunk.iter().enumerate() {
                let t = t as usize;
                quantized[j] = s.quantized[t];
                rows[j] = &s.codes[t * row..(t + 1) * row];
            }
            let codes = ChunkCodes::of(&quantized, dim);
            let mut mins = [0.0f32; CELL_ROWS];
            // SAFETY: `dispatch` picked K for this CPU; the rows are `row` bytes (their
            // queries were quantized into this cell's frame while its leaf was chosen),
            // `leaf_scores` holds CELL_ROWS rows per block.
            unsafe {
                K::score_int8(
                    &rows[..n],
                    (cell, row),
                    &codes,
                    (&mut s.leaf_scores, CELL_ROWS),
                    &mut mins[..n],
                )
            };
            // The candidates of the whole chunk first, each centre's exact row asked for
            // as it is found: in large models those rows were a cache miss each, now
            // overlapped.
            s.candidates.clear();
            for (j, &t) in chunk.iter().enumerate() {
                let limit = [mins[j]; LANES];
                let scores = &s.leaf_scores[j..];
                if s.labels_only {
                    // Most queries have one candidate: the answer the f64 decision
                    // would give, found without a list.
                    let (mut count, mut lane) = (0, 0);
                    for quad in 0..quads {
                        let near = quad_mask::<K>(scores, quad, &limit);
                        if count == 0 {
                            lane = quad * 64 + near.trailing_zeros() as usize;
                        }
                        count += near.count_ones();
                    }
                    if count == 1 {
                        out[t as usize] = (self.ids[cell.slots[lane] as usize] as usize, 0.0);
                        continue;
                    }
                }
                out[t as usize] = (usize::MAX, f64::INFINITY);
                for quad in 0..quads {
                    let mut near = quad_mask::<K>(scores, quad, &limit);
                    while near != 0 {
                        let lane = quad * 64 + near.trailing_zeros() as usize;
                        near &= near - 1;
                        let at = cell.slots[lane];
                        if let Some(c) = self.centers64.get(at as usize * dim..) {
                            crate::simd::prefetch_slice(&c[..dim.min(c.len())]);
                        }
                        s.candidates.push((t, at, 0.0));
                    }
                }
            }
            for &(t, at, _) in &s.candidates {
                let t = t as usize;
                self.keep_nearer::<K>(&queries[t * dim..(t + 1) * dim], at as usize, &mut out[t]);
            }
            if !s.labels_only {
                for &t in chunk {
                    let found = &mut out[t as usize];
                    found.1 = found.1.sqrt();
                }
            }
        }
    }
}

/// The lanes of blocks `4·quad..4·quad + 4` whose bounds are at most `limit`, as one
/// mask (block `b`'s bounds: `scores[b · CELL_ROWS]`). A function, not a closure: a
/// closure does not take on the caller's target features.
#[inline(always)]
fn quad_mask<K: Kernel>(scores: &[[f32; LANES]], quad: usize, limit: &[f32; LANES]) -> u64 {
    let mut near = 0u64;
    for i in 0..4 {
        let b = quad * 4 + i;
        // SAFETY: `dispatch` picked K for this CPU.
        near |= u64::from(unsafe { K::le_mask(&scores[b * CELL_ROWS], limit) }) << (16 * i);
    }
    near
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::Rng;

    /// A cell of `n` centres around a frame, in `dim` dimensions at magnitude `scale`:
    /// the frame (f32), the centres (f64) and the cell's `R²`.
    struct Case {
        frame: Vec<f64>,
        centres: Vec<Vec<f64>>,
        reach2: f32,
    }

    fn case(rng: &mut Rng, dim: usize, n: usize, scale: f64, tight: bool) -> Case {
        let frame: Vec<f64> = (0..dim)
            .map(|_| f64::from((rng.normal() * 10.0 * scale) as f32))
            .collect();
        let centres = (0..n)
            .map(|i| {
                // Tight: centres near the frame; else spread to the cell's rim, one
                // far out.
                let spread = if tight {
                    0.1
                } else if i == 0 {
                    3.0
                } else {
                    1.0
                };
                frame
                    .iter()
                    .map(|m| m + rng.normal() * spread * scale / (dim as f64).sqrt())
                    .collect()
            })
            .collect();
        Case {
            frame,
            centres,
            reach2: (4.0 * scale * scale) as f32,
        }
    }

    /// A query within `R` of the frame (at it when `at_frame`).
    fn query(rng: &mut Rng, c: &Case, at_frame: bool) -> Vec<f32> {
        let r = f64::from(c.reach2).sqrt() * rng.uniform() * 0.99;
        let dir: Vec<f64> = c.frame.iter().map(|_| rng.normal()).collect();
        let norm = dir.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-300);
        c.frame
            .iter()
            .zip(&dir)
            .map(|(m, d)| {
                if at_frame {
                    *m as f32
                } else {
                    (m + d / norm * r) as f32
                }
            })
            .collect()
    }

    /// Every lane's bounds from the portable code (and the VNNI kernel's, which must
    /// be the same bits, where the CPU has it) against `Tᵢ` in f64; returns the number
    /// of candidates (lanes whose lower bound is within the smallest upper bound) and
    /// whether the query was coded at a wider scale than its cell's.
    fn check(c: &Case, q: &[f32], what: &str) -> (usize, bool) {
        let dim = c.frame.len();
        let row = dim.div_ceil(4) * 4;
        let lanes: Vec<u32> = (0..c.centres.len() as u32).collect();
        let centre = |slot: u32| c.centres[slot as usize].as_slice();
        let cell = built_cell((&c.frame, c.reach2), &lanes, centre, row).expect(what);
        let mut bytes = vec![0u8; row];
        let qz = quantize_portable(q, &cell, &mut bytes);
        let mut all = [Quantized::default(); CELL_ROWS];
        all[0] = qz;
        let codes = ChunkCodes::of(&all, dim);
        let mut scores = vec![[0.0f32; LANES]; cell.blocks()];
        let mut mins = [0.0f32; 1];
        score_portable(
            &[&bytes],
            (&cell, row),
            (&codes, 0),
            (&mut scores, 1),
            &mut mins,
        );
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512vnni")
            && std::arch::is_x86_feature_detected!("avx512bw")
        {
            let (mut vbytes, mut vscores, mut vmins) = (
                vec![0u8; row],
                vec![[0.0f32; LANES]; cell.blocks()],
                [0.0f32; 1],
            );
            // SAFETY: the CPU has AVX-512F, BW and VNNI (checked); lengths as built.
            let vq = unsafe {
                vector(
                    q,
                    &mut vbytes,
                    (&cell, row),
                    &codes,
                    &mut vscores,
                    &mut vmins,
                )
            };
            assert_eq!(vbytes, bytes, "{what}: codes");
            assert_eq!((vq.bias, vq.factor), (qz.bias, qz.factor), "{what}");
            // The sums of squares may round otherwise (another order of summation).
            let near = |a: f32, b: f32| (a - b).abs() <= 1e-5 * a.abs().max(b.abs());
            assert!(
                near(vq.p2, qz.p2) && near(vq.r2, qz.r2),
                "{what}: {vq:?} against {qz:?}"
            );
            assert_eq!(vmins, mins, "{what}: smallest upper bound");
            let flat =
                |s: &[[f32; LANES]]| s.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(flat(&vscores), flat(&scores), "{what}: lower bounds");
        }
        let p: Vec<f64> = q
            .iter()
            .zip(&c.frame)
            .map(|(&q, m)| f64::from(q) - m)
            .collect();
        let mut lowest = f64::INFINITY;
        for (i, a) in c.centres.iter().enumerate() {
            let a: Vec<f64> = a.iter().zip(&c.frame).map(|(c, m)| c - m).collect();
            let sq: f64 = a.iter().map(|x| x * x).sum();
            let t = sq - 2.0 * a.iter().zip(&p).map(|(a, p)| a * p).sum::<f64>();
            // Room for this f64 evaluation's own rounding.
            let slack = 1e-12 * (sq + p.iter().map(|x| x * x).sum::<f64>());
            let lower = f64::from(scores[i / LANES][i % LANES]);
            assert!(
                lower <= t + slack,
                "{what}: lane {i}: lower bound {lower} above T = {t}"
            );
            lowest = lowest.min(t);
        }
        assert!(
            f64::from(mins[0]) >= lowest - 1e-12 * lowest.abs(),
            "{what}: smallest upper bound {} below min T = {lowest}",
            mins[0]
        );
        let candidates = scores.iter().flatten().filter(|&&l| l <= mins[0]).count();
        (candidates, qz.factor > 1.0)
    }

    /// The vector code on one query, compiled with the features it needs: its
    /// quantization into `bytes`, and the kernel's bounds from those bytes and `codes`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    fn vector(
        q: &[f32],
        bytes: &mut [u8],
        cell: (&QuantCell, usize),
        codes: &ChunkCodes,
        scores: &mut [[f32; LANES]],
        mins: &mut [f32; 1],
    ) -> Quantized {
        // SAFETY: the features are enabled here; lengths as the caller built them.
        unsafe {
            let qz = quantize_avx512(q, cell.0, bytes);
            score_vnni::<1>(&[bytes], cell, (codes, 0), (scores, 0, 1), mins);
            qz
        }
    }

    #[test]
    fn the_bounds_hold_for_every_lane_and_pick_few_candidates() {
        let mut rng = Rng::new(5);
        let (mut tight_candidates, mut widened, mut total) = (Vec::new(), 0, 0);
        for dim in [1, 3, 4, 17, 32, 70] {
            for scale in [1e-9, 1e-3, 1.0, 1e4, 1e9] {
                for tight in [true, false] {
                    let c = case(&mut rng, dim, 40, scale, tight);
                    for k in 0..30 {
                        let q = query(&mut rng, &c, k == 0);
                        let what = format!("dim {dim}, scale {scale:e}, tight {tight}, query {k}");
                        let (n, wide) = check(&c, &q, &what);
                        assert!(n >= 1, "{what}: no candidate");
                        widened += usize::from(wide);
                        total += 1;
                        if tight && dim >= 17 {
                            tight_candidates.push(n);
                        }
                    }
                }
            }
        }
        // Not vacuous: where the centres lie close to the frame, eight bits tell
        // them apart nearly as the exact scores do.
        tight_candidates.sort_unstable();
        let median = tight_candidates[tight_candidates.len() / 2];
        assert!(median <= 3, "median {median} candidates of 40");
        // Queries over the whole ball of tight cells reach past the cell's scale:
        // both codes took the wider one.
        assert!(
            widened > 0 && widened < total,
            "{widened} of {total} queries widened"
        );
    }

    #[test]
    fn a_centre_at_the_frame_and_a_query_at_it_are_exact() {
        let mut rng = Rng::new(9);
        let mut c = case(&mut rng, 8, 20, 1.0, true);
        c.centres[3] = c.frame.clone();
        let at: Vec<f32> = c.frame.iter().map(|&x| x as f32).collect();
        check(&c, &at, "query at the frame");
        let q = query(&mut rng, &c, false);
        check(&c, &q, "a centre at the frame");
    }
}
