//! The leaf choice of the 8-bit cells in bf16: two dimensions per multiply-add.
//!
//! A query of an 8-bit cell only has to lie within the cell's `R` of its centre: which
//! leaf it tries need not be the nearest one, since its code (relative to that leaf's
//! centre) gives `‖q − m‖²` closely enough to check that rigorously
//! ([`super::cells`]). So the leaf whose ball centre is nearest may be chosen from
//! scores of a few bits: AVX-512 BF16's `vdpbf16ps` multiplies 16 pairs of bf16 and
//! adds both products to 16 lanes of f32, half the instructions of the f32 scores (at
//! 1 066 centres the f32 leaf choice was a quarter of a search). The ball centres are
//! stored as pairs of bf16 of `−2·m` (dimensions `2k` and `2k + 1` in one 32-bit
//! lane), the query as pairs too, and the scores are `‖m‖² − 2·q·m` as in f32.

#[cfg(target_arch = "x86_64")]
use super::kernels::{keep_smaller, smallest_lane};
#[cfg(target_arch = "x86_64")]
use super::quantized::tail_mask;
use super::LANES;

/// `x` rounded to bf16 (to nearest, ties to even; NaN stays NaN).
fn to_bf16(x: f32) -> u16 {
    let bits = x.to_bits();
    if x.is_nan() {
        return ((bits >> 16) | 0x40) as u16;
    }
    let rounding = 0x7fff + ((bits >> 16) & 1);
    (bits.wrapping_add(rounding) >> 16) as u16
}

/// Number of bf16 pairs a row of `dim` values takes.
pub(super) fn pairs(dim: usize) -> usize {
    dim.div_ceil(2)
}

/// Blocks of dimension-major f32 values (`dim × 16` each, as [`super::push_block`]
/// stores them) as blocks of bf16 pairs: `pairs(dim) × 16` lanes of 32 bits, the even
/// dimension in the low half (zero past `dim`).
pub(super) fn pair_blocks(data: &[f32], dim: usize) -> Vec<u32> {
    let blocks = if dim == 0 {
        0
    } else {
        data.len() / (dim * LANES)
    };
    let p = pairs(dim);
    let mut out = vec![0u32; blocks * p * LANES];
    for b in 0..blocks {
        let block = &data[b * dim * LANES..(b + 1) * dim * LANES];
        for k in 0..dim {
            for lane in 0..LANES {
                let half = u32::from(to_bf16(block[k * LANES + lane]));
                out[(b * p + k / 2) * LANES + lane] |= half << (16 * (k % 2));
            }
        }
    }
    out
}

/// The query `q` as bf16 pairs into `out` (`pairs(q.len())` values), one value at a
/// time.
pub(super) fn query_pairs_portable(q: &[f32], out: &mut [u32]) {
    out.fill(0);
    for (k, &x) in q.iter().enumerate() {
        out[k / 2] |= u32::from(to_bf16(x)) << (16 * (k % 2));
    }
}

/// [`query_pairs_portable`] with AVX-512 BF16: 32 values per instruction.
///
/// # Safety
/// AVX-512F and AVX-512 BF16; `out` holds `pairs(q.len())` values.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn query_pairs_avx512(q: &[f32], out: &mut [u32]) {
    use std::arch::x86_64::*;
    let dim = q.len();
    assert!(out.len() >= pairs(dim));
    // SAFETY: AVX-512F and BF16 guaranteed by the caller; masked loads stay within `q`,
    // masked stores within `pairs(dim)` values of `out` (asserted).
    unsafe {
        if dim.is_multiple_of(2 * LANES) {
            // Whole vectors (32 dimensions each): no masks.
            for at in (0..dim).step_by(2 * LANES) {
                let v = _mm512_cvtne2ps_pbh(
                    _mm512_loadu_ps(q.as_ptr().add(at + LANES)),
                    _mm512_loadu_ps(q.as_ptr().add(at)),
                );
                let v = std::mem::transmute::<__m512bh, __m512i>(v);
                _mm512_storeu_si512(out.as_mut_ptr().add(at / 2).cast(), v);
            }
            return;
        }
        for at in (0..dim).step_by(2 * LANES) {
            let lo = tail_mask(at, dim);
            let hi = tail_mask(at + LANES, dim);
            let v = _mm512_cvtne2ps_pbh(
                _mm512_maskz_loadu_ps(hi, q.as_ptr().add((at + LANES).min(dim))),
                _mm512_maskz_loadu_ps(lo, q.as_ptr().add(at)),
            );
            let keep = tail_mask(at / 2, pairs(dim));
            let v = std::mem::transmute::<__m512bh, __m512i>(v);
            _mm512_mask_storeu_epi32(out.as_mut_ptr().add(at / 2).cast(), keep, v);
        }
    }
}

/// For each query (bf16 pairs, `pairs` each), the smallest score over consecutive
/// blocks of pairs (`norms.len() / 16` of them) and its lane numbered across the
/// blocks, into `out`, `Q` queries per pass over a block.
///
/// # Safety
/// AVX-512F and AVX-512 BF16; `rows.len() == Q`, every row holds `pairs` values,
/// `data` `pairs × 16` per block of `norms`, `out` `Q` values.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn arg_min_bf16<const Q: usize>(
    rows: &[&[u32]],
    pairs: usize,
    (data, norms): (&[u32], &[f32]),
    out: &mut [(f32, u32)],
) {
    use std::arch::x86_64::*;
    // SAFETY: guaranteed by the caller.
    unsafe {
        let mut best = [_mm512_set1_ps(f32::INFINITY); Q];
        let mut from = [_mm512_setzero_si512(); Q];
        let mut q = [std::ptr::null::<u32>(); Q];
        for (p, r) in q.iter_mut().zip(rows) {
            *p = r.as_ptr();
        }
        for b in 0..norms.len() / LANES {
            let p = data.as_ptr().add(b * pairs * LANES);
            let init = _mm512_loadu_ps(norms.as_ptr().add(b * LANES));
            let mut acc = [init; Q];
            for k in 0..pairs {
                let row = _mm512_loadu_si512(p.add(k * LANES).cast());
                let row = std::mem::transmute::<__m512i, __m512bh>(row);
                for j in 0..Q {
                    let pair = _mm512_set1_epi32(*q[j].add(k) as i32);
                    let pair = std::mem::transmute::<__m512i, __m512bh>(pair);
                    acc[j] = _mm512_dpbf16_ps(acc[j], row, pair);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::Rng;

    fn from_bf16(h: u16) -> f32 {
        f32::from_bits(u32::from(h) << 16)
    }

    #[test]
    fn rounding_is_to_nearest_with_ties_to_even() {
        assert_eq!(to_bf16(1.0), 0x3f80);
        // Halfway between 0x3f80 and 0x3f81: to the even one; past halfway: up.
        assert_eq!(to_bf16(f32::from_bits(0x3f80_8000)), 0x3f80);
        assert_eq!(to_bf16(f32::from_bits(0x3f81_8000)), 0x3f82);
        assert_eq!(to_bf16(f32::from_bits(0x3f80_8001)), 0x3f81);
        assert_eq!(to_bf16(-2.5), 0xc020);
        assert!(from_bf16(to_bf16(f32::NAN)).is_nan());
        assert_eq!(from_bf16(to_bf16(f32::INFINITY)), f32::INFINITY);
    }

    #[test]
    fn blocks_and_queries_pair_their_dimensions() {
        let mut rng = Rng::new(3);
        for dim in 1..=70 {
            let data: Vec<f32> = (0..2 * dim * LANES).map(|_| rng.normal() as f32).collect();
            let blocks = pair_blocks(&data, dim);
            let p = pairs(dim);
            assert_eq!(blocks.len(), 2 * p * LANES);
            for b in 0..2 {
                for k in 0..2 * p {
                    for lane in 0..LANES {
                        let word = blocks[(b * p + k / 2) * LANES + lane];
                        let half = (word >> (16 * (k % 2))) as u16;
                        let want = data.get(b * dim * LANES + k * LANES + lane);
                        let want = if k < dim { to_bf16(*want.unwrap()) } else { 0 };
                        assert_eq!(half, want, "dim {dim} block {b} k {k} lane {lane}");
                    }
                }
            }
            let q: Vec<f32> = (0..dim).map(|_| rng.normal() as f32 * 10.0).collect();
            let mut portable = vec![u32::MAX; p];
            query_pairs_portable(&q, &mut portable);
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx512bf16") {
                let mut fast = vec![0u32; p];
                // SAFETY: the CPU has AVX-512 BF16 (and so F); `fast` holds `p` values.
                unsafe { query_pairs_avx512(&q, &mut fast) };
                assert_eq!(fast, portable, "dim {dim}");
            }
        }
    }

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_chosen_lane_scores_least_up_to_bf16_rounding() {
        if !std::arch::is_x86_feature_detected!("avx512bf16") {
            return;
        }
        let mut rng = Rng::new(9);
        let dim = 20;
        let p = pairs(dim);
        let blocks = 3;
        let data: Vec<f32> = (0..blocks * dim * LANES)
            .map(|_| rng.normal() as f32)
            .collect();
        let norms: Vec<f32> = (0..blocks * LANES)
            .map(|_| rng.uniform() as f32 * 4.0)
            .collect();
        let paired = pair_blocks(&data, dim);
        // The score of each lane from the bf16 values, in f64.
        let exact = |q: &[u32], lane: usize| -> f64 {
            let (b, l) = (lane / LANES, lane % LANES);
            let mut s = f64::from(norms[lane]);
            for k in 0..2 * p {
                let w = paired[(b * p + k / 2) * LANES + l];
                let (x, y) = (
                    (w >> (16 * (k % 2))) as u16,
                    (q[k / 2] >> (16 * (k % 2))) as u16,
                );
                s += f64::from(from_bf16(x)) * f64::from(from_bf16(y));
            }
            s
        };
        for _ in 0..200 {
            let rows: Vec<Vec<u32>> = (0..3)
                .map(|_| {
                    let q: Vec<f32> = (0..dim).map(|_| rng.normal() as f32).collect();
                    let mut out = vec![0u32; p];
                    query_pairs_portable(&q, &mut out);
                    out
                })
                .collect();
            let refs: Vec<&[u32]> = rows.iter().map(Vec::as_slice).collect();
            let mut out = [(0.0f32, 0u32); 3];
            // SAFETY: the CPU has AVX-512 BF16; rows hold `p` pairs, `paired` `p × 16`
            // per block of `norms`.
            unsafe { arg_min_bf16::<3>(&refs, p, (&paired, &norms), &mut out) };
            for (q, &(score, lane)) in rows.iter().zip(&out) {
                let least = (0..blocks * LANES)
                    .map(|l| exact(q, l))
                    .fold(f64::INFINITY, f64::min);
                let chosen = exact(q, lane as usize);
                assert!(
                    chosen - least <= 1e-4 * (1.0 + least.abs()),
                    "{chosen} vs {least}"
                );
                assert!((f64::from(score) - chosen).abs() <= 1e-4 * (1.0 + chosen.abs()));
            }
        }
    }
}
