//! AVX2 for the int8 GEMM, for x86-64 CPUs without AMX or VNNI (Haswell and later,
//! AMD Zen 1–3): `VPMADDWD` multiplies 16-bit pairs and adds each pair into a 32-bit
//! lane, exactly, so it gives the other kernels' integers.
//!
//! Why not `VPMADDUBSW` (`u8 × i8` directly): it saturates its 16-bit pair sums, and
//! `255 · 127 · 2` does not fit; widening the activations to 16 bits keeps every sum
//! exact. The weights are widened once, when packed ([`super::gemm::PackedB`]'s pair
//! layout: for each 8 columns, for each pair of `k`, the 8 columns' two weights).
//!
//! The loop: 64 rows of `A` widened at a time, then for each 16 columns of `B`, every
//! 4 of those rows × the 16 columns in accumulators, each pair of `k` broadcast from
//! memory (the 16-column slice of `B`, ≤ 32 KiB, stays in L1 for the 64 rows: 8–10 %
//! faster on a Zen 3 than streaming it from L2 once per 4 rows). Tried and slower: 2
//! rows × 32 columns (one broadcast per 4 multiplies; the broadcasts were not what
//! limited it).

/// Whether the CPU has AVX2.
pub fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// `c = a · b`: `a` `m × k_pad` `u8`, `pairs` the pair layout, `c` `m × n_pad` `i32`.
///
/// # Safety
/// Only where [`available`] is true; `m` a multiple of 4, `k_pad` of 16 (at most
/// 2 048), `n_pad` of 16 (the assertion checks the shapes).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub unsafe fn gemm(m: usize, a: &[u8], k_pad: usize, n_pad: usize, pairs: &[i16], c: &mut [i32]) {
    use std::arch::x86_64::*;
    let kpairs = k_pad / 2;
    assert!(
        m.is_multiple_of(ROWS)
            && k_pad.is_multiple_of(16)
            && n_pad.is_multiple_of(16)
            && kpairs <= MAX_KPAIRS
            && a.len() >= m * k_pad
            && pairs.len() >= k_pad * n_pad
            && c.len() >= m * n_pad,
        "avx2 gemm operand sizes"
    );
    // A block's rows widened to 16 bits, as one `u32` per pair of `k`: each pair is
    // then one broadcast load, and the accumulators stay in registers (widening in
    // registers needed more of them than AVX2 has: the loop spilled). Each 16-column
    // slice of `B` then serves every row of the block from L1, instead of streaming
    // from L2 once per four rows.
    WIDE.with_borrow_mut(|wide| {
        wide.resize(BLOCK_ROWS * kpairs, 0);
        let (pairs, c) = (pairs.as_ptr(), c.as_mut_ptr());
        for m0 in (0..m).step_by(BLOCK_ROWS) {
            let rows = BLOCK_ROWS.min(m - m0);
            for (r, wide) in wide.chunks_exact_mut(kpairs).take(rows).enumerate() {
                let row = &a[(m0 + r) * k_pad..][..k_pad];
                for (dst, src) in wide.chunks_exact_mut(8).zip(row.chunks_exact(16)) {
                    // SAFETY: 16 bytes in, 8 u32 (32 bytes) out, unaligned.
                    unsafe {
                        let v = _mm256_cvtepu8_epi16(_mm_loadu_si128(src.as_ptr() as *const _));
                        _mm256_storeu_si256(dst.as_mut_ptr() as *mut _, v);
                    }
                }
            }
            let wide = wide.as_ptr();
            for nb in (0..n_pad / 8).step_by(2) {
                for r0 in (0..rows).step_by(ROWS) {
                    // SAFETY: every offset below stays inside `wide` (BLOCK_ROWS ×
                    // kpairs), `pairs` (n_pad / 8 blocks of kpairs × 16) and `c`
                    // (m × n_pad), by the assertion above.
                    unsafe {
                        let a0 = wide.add(r0 * kpairs);
                        let b0 = pairs.add(nb * kpairs * PAIR_BLOCK);
                        let b1 = b0.add(kpairs * PAIR_BLOCK);
                        let mut acc = [[_mm256_setzero_si256(); 2]; ROWS];
                        for kp in 0..kpairs {
                            let w0 = _mm256_loadu_si256(b0.add(kp * PAIR_BLOCK) as *const _);
                            let w1 = _mm256_loadu_si256(b1.add(kp * PAIR_BLOCK) as *const _);
                            for (r, acc) in acc.iter_mut().enumerate() {
                                let x = _mm256_set1_epi32(*a0.add(r * kpairs + kp) as i32);
                                acc[0] = _mm256_add_epi32(acc[0], _mm256_madd_epi16(x, w0));
                                acc[1] = _mm256_add_epi32(acc[1], _mm256_madd_epi16(x, w1));
                            }
                        }
                        for (r, acc) in acc.iter().enumerate() {
                            let row = c.add((m0 + r0 + r) * n_pad + nb * 8);
                            _mm256_storeu_si256(row as *mut _, acc[0]);
                            _mm256_storeu_si256(row.add(8) as *mut _, acc[1]);
                        }
                    }
                }
            }
        }
    });
}

thread_local! {
    static WIDE: std::cell::RefCell<Vec<u32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Rows of `A` that share each slice of `B` while it is in L1.
const BLOCK_ROWS: usize = 64;
/// Rows of accumulators per pass (× 16 columns: 8 registers).
const ROWS: usize = 4;
/// i16 values of one 8-column block of one pair of `k`: 8 columns × 2.
const PAIR_BLOCK: usize = 16;
/// The deepest `k` accepted (2 048; the default model's is 1 024).
const MAX_KPAIRS: usize = 1024;

#[cfg(not(target_arch = "x86_64"))]
pub unsafe fn gemm(_: usize, _: &[u8], _: usize, _: usize, _: &[i16], _: &mut [i32]) {
    unreachable!("AVX2 is never detected on this platform")
}
