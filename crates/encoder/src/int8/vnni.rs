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
/// Blocks of sixteen accumulators (of the 32 vector registers): four rows × 64 columns
/// where `n_pad` allows, else eight rows × 32 columns. Each step loads one `B` register
/// per column group and broadcasts four bytes of `A` straight from memory per row, so
/// a block does 16 `VPDPBUSD` per 6–10 loads (8 per 6 loads and 16 byte reads before).
///
/// # Safety
/// Only where [`available`] is true; `m` a multiple of 8, `k_pad` of 64, `n_pad` of
/// 32, and the slices at least as long as those shapes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
pub unsafe fn gemm(m: usize, a: &[u8], k_pad: usize, n_pad: usize, tiles: &[i8], c: &mut [i32]) {
    assert!(
        m.is_multiple_of(8)
            && k_pad.is_multiple_of(64)
            && n_pad.is_multiple_of(32)
            && a.len() >= m * k_pad
            && tiles.len() >= k_pad * n_pad
            && c.len() >= m * n_pad,
        "VNNI gemm shapes"
    );
    let shape = Shape { k_pad, n_pad };
    for m0 in (0..m).step_by(8) {
        if n_pad.is_multiple_of(64) {
            for nb in (0..n_pad / 16).step_by(4) {
                // SAFETY: the CPU has the features (caller); every index the blocks
                // touch is inside the shapes checked above.
                unsafe {
                    block::<4, 4>(shape, m0, nb, a, tiles, c);
                    block::<4, 4>(shape, m0 + 4, nb, a, tiles, c);
                }
            }
        } else {
            for nb in (0..n_pad / 16).step_by(2) {
                // SAFETY: as above.
                unsafe { block::<8, 2>(shape, m0, nb, a, tiles, c) };
            }
        }
    }
}

#[derive(Clone, Copy)]
struct Shape {
    k_pad: usize,
    n_pad: usize,
}

/// Rows `m0..m0 + R` × columns `16 nb..16 (nb + C)` of `c`.
///
/// # Safety
/// The CPU has AVX-512 F, BW and VNNI; `m0 + R ≤ m`, `nb + C ≤ n_pad / 16`, and the
/// slices hold the shapes of [`gemm`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
#[inline]
unsafe fn block<const R: usize, const C: usize>(
    shape: Shape,
    m0: usize,
    nb: usize,
    a: &[u8],
    tiles: &[i8],
    c: &mut [i32],
) {
    use std::arch::x86_64::*;
    let kblocks = shape.k_pad / 64;
    let mut acc = [[_mm512_setzero_si512(); C]; R];
    for kb in 0..kblocks {
        let tile = |j: usize| tiles[((nb + j) * kblocks + kb) * 1024..].as_ptr();
        let t: [*const i8; C] = std::array::from_fn(tile);
        for r in 0..16 {
            let k = kb * 64 + 4 * r;
            // SAFETY: r · 64 + 64 ≤ 1024 inside each tile (unaligned loads); row
            // `m0 + i < m` and `k + 4 ≤ k_pad`, so the four bytes lie in `a`.
            unsafe {
                let b: [__m512i; C] =
                    std::array::from_fn(|j| _mm512_loadu_si512(t[j].add(r * 64) as *const _));
                for (i, acc) in acc.iter_mut().enumerate() {
                    let at = a.as_ptr().add((m0 + i) * shape.k_pad + k);
                    let x = _mm512_set1_epi32((at as *const i32).read_unaligned());
                    for (acc, b) in acc.iter_mut().zip(&b) {
                        *acc = _mm512_dpbusd_epi32(*acc, x, *b);
                    }
                }
            }
        }
    }
    for (i, acc) in acc.iter().enumerate() {
        let row = &mut c[(m0 + i) * shape.n_pad + nb * 16..][..16 * C];
        for (j, acc) in acc.iter().enumerate() {
            // SAFETY: `row` holds 16 · C i32 (checked by the slice above).
            unsafe { _mm512_storeu_si512(row.as_mut_ptr().add(16 * j) as *mut _, *acc) };
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
pub unsafe fn gemm(_: usize, _: &[u8], _: usize, _: usize, _: &[i8], _: &mut [i32]) {
    unreachable!("VNNI is never detected on this platform")
}
