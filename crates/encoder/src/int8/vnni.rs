//! AVX-512 VNNI for the int8 GEMM (Ice Lake, Zen 4 and later without AMX): `VPDPBUSD`
//! adds four `u8 × i8` products into each of sixteen `i32` lanes, exactly (no
//! saturation), so it gives the AMX kernel's and the portable loop's integers.
//!
//! It reads `B` in the AMX tile layout: a tile row (64 bytes) is four consecutive `k`
//! for sixteen columns, which is one VNNI operand.

/// Whether the CPU has AVX-512 F, BW and VNNI.
pub fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512vnni")
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// `c = a · b` (see [`super::amx::gemm`] for the layouts).
///
/// # Safety
/// Only where [`available`] is true; `m` a multiple of 4, `k_pad` of 64, `n_pad` of
/// 32, and the slices at least as long as those shapes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
pub unsafe fn gemm(m: usize, a: &[u8], k_pad: usize, n_pad: usize, tiles: &[i8], c: &mut [i32]) {
    use std::arch::x86_64::*;
    const ROWS: usize = 4;
    let kblocks = k_pad / 64;
    for m0 in (0..m).step_by(ROWS) {
        // 32 columns (two registers) per pass: 4 rows × 2 = 8 accumulators.
        for nb in (0..n_pad / 16).step_by(2) {
            let mut acc = [[_mm512_setzero_si512(); 2]; ROWS];
            for kb in 0..kblocks {
                let t0 = &tiles[(nb * kblocks + kb) * 1024..][..1024];
                let t1 = &tiles[((nb + 1) * kblocks + kb) * 1024..][..1024];
                for r in 0..16 {
                    // SAFETY: r · 64 + 64 ≤ 1024 (tile rows); unaligned loads.
                    let (b0, b1) = unsafe {
                        (
                            _mm512_loadu_si512(t0.as_ptr().add(r * 64) as *const _),
                            _mm512_loadu_si512(t1.as_ptr().add(r * 64) as *const _),
                        )
                    };
                    let k = kb * 64 + 4 * r;
                    for (i, acc) in acc.iter_mut().enumerate() {
                        let at = (m0 + i) * k_pad + k;
                        let four = u32::from_le_bytes([a[at], a[at + 1], a[at + 2], a[at + 3]]);
                        let x = _mm512_set1_epi32(four as i32);
                        acc[0] = _mm512_dpbusd_epi32(acc[0], x, b0);
                        acc[1] = _mm512_dpbusd_epi32(acc[1], x, b1);
                    }
                }
            }
            for (i, acc) in acc.iter().enumerate() {
                let row = &mut c[(m0 + i) * n_pad + nb * 16..][..32];
                // SAFETY: `row` holds 32 i32 (checked by the slice above).
                unsafe {
                    _mm512_storeu_si512(row.as_mut_ptr() as *mut _, acc[0]);
                    _mm512_storeu_si512(row.as_mut_ptr().add(16) as *mut _, acc[1]);
                }
            }
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
pub unsafe fn gemm(_: usize, _: &[u8], _: usize, _: usize, _: &[i8], _: &mut [i32]) {
    unreachable!("VNNI is never detected on this platform")
}
