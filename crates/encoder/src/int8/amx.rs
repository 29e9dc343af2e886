//! Intel AMX (Advanced Matrix Extensions) for the int8 GEMM: eight 1 KiB tile
//! registers and `TDPBUSD`, which multiplies a 16 × 64 `u8` tile by a 64 × 16 `i8` tile
//! into 16 × 16 `i32` accumulators in one instruction (≈ 1 000 multiply–adds per cycle,
//! 30× the AVX-512 `f32` rate of the same core).
//!
//! Written with `asm!` because Rust's AMX intrinsics are not stable. The compiler never
//! emits AMX code itself, so the tile registers are ours between `asm!` blocks: a
//! thread loads the one tile configuration ([`begin`]), runs any number of [`gemm`]s
//! (the kernel saves the tiles on a context switch) and releases them ([`end`]).

/// Whether the CPU has AMX-INT8 and Linux granted this process the tile state.
pub fn available() -> bool {
    imp::available()
}

/// Loads the tile configuration every [`gemm`] of this thread uses.
///
/// # Safety
/// Only after [`available`] returned true.
pub unsafe fn begin() {
    // SAFETY: forwarded from the caller.
    unsafe { imp::begin() }
}

/// Releases the tiles (after the last [`gemm`] of a [`begin`]).
///
/// # Safety
/// Only after [`available`] returned true.
pub unsafe fn end() {
    // SAFETY: forwarded from the caller.
    unsafe { imp::end() }
}

/// `c = a · b`, `a`: `m × k_pad` `u8` (row stride `k_pad`), `tiles`: [`super::gemm::PackedB`]'s
/// AMX layout, `c`: `m × n_pad` `i32`.
///
/// # Safety
/// Between [`begin`] and [`end`] on this thread; `m` a multiple of 32, `k_pad` of 64,
/// `n_pad` of 32, and the slices at least as long as those shapes.
pub unsafe fn gemm(m: usize, a: &[u8], k_pad: usize, n_pad: usize, tiles: &[i8], c: &mut [i32]) {
    // SAFETY: forwarded from the caller.
    unsafe { imp::gemm(m, a, k_pad, n_pad, tiles, c) }
}

#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
mod imp {
    use std::arch::asm;
    use std::arch::x86_64::__cpuid_count;

    /// `arch_prctl` request for permission to use an extended state component.
    const ARCH_REQ_XCOMP_PERM: i64 = 0x1023;
    /// The XSAVE component of the tile data.
    const XFEATURE_XTILEDATA: i64 = 18;
    const SYS_ARCH_PRCTL: i64 = 158;

    pub fn available() -> bool {
        let leaf7 = __cpuid_count(7, 0);
        let (tile, int8) = ((leaf7.edx >> 24) & 1 == 1, (leaf7.edx >> 25) & 1 == 1);
        if !(tile && int8) {
            return false;
        }
        let granted: i64;
        // SAFETY: arch_prctl(ARCH_REQ_XCOMP_PERM) only changes this process's XSAVE
        // permissions; an older kernel answers with an error code, which we check.
        unsafe {
            asm!(
                "syscall",
                inlateout("rax") SYS_ARCH_PRCTL => granted,
                in("rdi") ARCH_REQ_XCOMP_PERM,
                in("rsi") XFEATURE_XTILEDATA,
                lateout("rcx") _,
                lateout("r11") _,
                options(nostack),
            );
        }
        granted == 0
    }

    /// Palette 1, tiles 0–3: 16 rows × 64 bytes (C, 16 `i32` columns each), 4–5: A
    /// (16 rows × 64 `u8`), 6–7: B (16 rows × 16 columns × 4 `i8`).
    #[repr(C, align(64))]
    struct TileConfig([u8; 64]);

    const CONFIG: TileConfig = {
        let mut cfg = [0u8; 64];
        cfg[0] = 1;
        let mut t = 0;
        while t < 8 {
            cfg[16 + 2 * t] = 64;
            cfg[48 + t] = 16;
            t += 1;
        }
        TileConfig(cfg)
    };

    pub unsafe fn begin() {
        // SAFETY: the caller checked `available`; CONFIG is a valid palette-1 layout.
        unsafe { asm!("ldtilecfg [{}]", in(reg) CONFIG.0.as_ptr(), options(nostack)) }
    }

    pub unsafe fn end() {
        // SAFETY: the caller checked `available`.
        unsafe { asm!("tilerelease", options(nostack, nomem)) }
    }

    pub unsafe fn gemm(
        m: usize,
        a: &[u8],
        k_pad: usize,
        n_pad: usize,
        tiles: &[i8],
        c: &mut [i32],
    ) {
        let kblocks = k_pad / 64;
        let ldc = n_pad * 4;
        let (a, tiles, c) = (a.as_ptr(), tiles.as_ptr(), c.as_mut_ptr());
        // SAFETY: the caller guarantees AMX is enabled and the shapes; every pointer
        // below stays inside `a` (m × k_pad), `tiles` (k_pad × n_pad) and `c`
        // (m × n_pad).
        unsafe {
            for mb in (0..m).step_by(32) {
                let a0 = a.add(mb * k_pad);
                let a1 = a0.add(16 * k_pad);
                for nb in (0..n_pad).step_by(32) {
                    let b0 = tiles.add((nb / 16) * kblocks * 1024);
                    let b1 = b0.add(kblocks * 1024);
                    asm!(
                        "tilezero tmm0",
                        "tilezero tmm1",
                        "tilezero tmm2",
                        "tilezero tmm3",
                        options(nostack)
                    );
                    for kb in 0..kblocks {
                        asm!(
                            "tileloadd tmm4, [{a0} + {lda}*1]",
                            "tileloadd tmm5, [{a1} + {lda}*1]",
                            "tileloadd tmm6, [{b0} + {ldb}*1]",
                            "tileloadd tmm7, [{b1} + {ldb}*1]",
                            "tdpbusd tmm0, tmm4, tmm6",
                            "tdpbusd tmm1, tmm4, tmm7",
                            "tdpbusd tmm2, tmm5, tmm6",
                            "tdpbusd tmm3, tmm5, tmm7",
                            a0 = in(reg) a0.add(kb * 64),
                            a1 = in(reg) a1.add(kb * 64),
                            b0 = in(reg) b0.add(kb * 1024),
                            b1 = in(reg) b1.add(kb * 1024),
                            lda = in(reg) k_pad,
                            ldb = in(reg) 64usize,
                            options(nostack, readonly)
                        );
                    }
                    let c00 = c.add(mb * n_pad + nb);
                    asm!(
                        "tilestored [{c00} + {ldc}*1], tmm0",
                        "tilestored [{c01} + {ldc}*1], tmm1",
                        "tilestored [{c10} + {ldc}*1], tmm2",
                        "tilestored [{c11} + {ldc}*1], tmm3",
                        c00 = in(reg) c00,
                        c01 = in(reg) c00.add(16),
                        c10 = in(reg) c00.add(16 * n_pad),
                        c11 = in(reg) c00.add(16 * n_pad + 16),
                        ldc = in(reg) ldc,
                        options(nostack)
                    );
                }
            }
        }
    }
}

#[cfg(not(all(target_arch = "x86_64", target_os = "linux")))]
mod imp {
    pub fn available() -> bool {
        false
    }

    pub unsafe fn begin() {
        unreachable!("AMX is never detected on this platform")
    }

    pub unsafe fn end() {
        unreachable!("AMX is never detected on this platform")
    }

    pub unsafe fn gemm(_: usize, _: &[u8], _: usize, _: usize, _: &[i8], _: &mut [i32]) {
        unreachable!("AMX is never detected on this platform")
    }
}
