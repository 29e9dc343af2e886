//! `C = A · B` for unsigned 8-bit `A`, signed 8-bit `B`, 32-bit integer `C`: the int8
//! engine's only arithmetic kernel, in two implementations that give the same integers.
//!
//! Why integers: an integer dot product is exact and order-free, so the AMX tile kernel
//! and the portable loop produce *identical* accumulators, and a patch's latent is the
//! same bits on a Sapphire Rapids core and on a laptop. (A floating-point fast path
//! would give each machine its own rounding.)
//!
//! Shapes: `A` is `m × k_pad` row-major with `m` a multiple of [`M_BLOCK`]; `B` is packed
//! once per layer ([`PackedB`]); `C` is `m × n_pad` row-major. Padding columns of `A`
//! must be zero (they are: the im2col writes them).

use super::{amx, avx2, vnni};

/// Rows of `A` per kernel block (two AMX tiles of 16 rows).
pub const M_BLOCK: usize = 32;
/// `k` is padded to a multiple of this (one AMX tile row is 64 bytes).
pub const K_BLOCK: usize = 64;
/// `n` is padded to a multiple of this (two AMX tiles of 16 `i32` columns).
pub const N_BLOCK: usize = 32;

/// Which implementation runs the products.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// Intel AMX tiles (`TDPBUSD`): Sapphire Rapids and later, on Linux.
    Amx,
    /// AVX-512 VNNI (`VPDPBUSD`): Ice Lake, Zen 4 and later.
    Vnni,
    /// AVX2 (`VPMADDWD` on widened activations): any x86-64 since Haswell / Zen 1.
    Avx2,
    /// Plain Rust loops the compiler vectorises: every other machine.
    Portable,
}

impl Kernel {
    /// The fastest kernel this machine runs: AMX when the CPU has it and the OS
    /// grants the tile state, else VNNI, else AVX2, else the loop.
    /// `TRAV_INT8_KERNEL=vnni`, `avx2` or `portable` caps the choice (for comparisons).
    pub fn detect() -> Kernel {
        static DETECTED: std::sync::OnceLock<Kernel> = std::sync::OnceLock::new();
        *DETECTED.get_or_init(|| {
            let cap = std::env::var("TRAV_INT8_KERNEL").unwrap_or_default();
            let allowed = |k: &Kernel| match cap.as_str() {
                "portable" => *k == Kernel::Portable,
                "avx2" => matches!(k, Kernel::Avx2 | Kernel::Portable),
                "vnni" => *k != Kernel::Amx,
                _ => true,
            };
            Kernel::available()
                .into_iter()
                .find(allowed)
                .unwrap_or(Kernel::Portable)
        })
    }

    /// Every kernel this machine runs, fastest first (whatever `TRAV_INT8_KERNEL`
    /// says). The tile permission is asked of the OS once.
    pub fn available() -> Vec<Kernel> {
        static AMX: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        let amx = *AMX.get_or_init(amx::available);
        [Kernel::Amx, Kernel::Vnni, Kernel::Avx2, Kernel::Portable]
            .into_iter()
            .filter(|k| match k {
                Kernel::Amx => amx,
                Kernel::Vnni => vnni::available(),
                Kernel::Avx2 => avx2::available(),
                Kernel::Portable => true,
            })
            .collect()
    }

    pub fn name(self) -> &'static str {
        match self {
            Kernel::Amx => "amx-int8",
            Kernel::Vnni => "avx512-vnni",
            Kernel::Avx2 => "avx2",
            Kernel::Portable => "portable",
        }
    }
}

/// Rounds `v` up to a multiple of `block`.
pub fn pad_to(v: usize, block: usize) -> usize {
    v.div_ceil(block) * block
}

/// A weight matrix `k × n` in every layout the kernels read.
#[derive(Clone, Debug)]
pub struct PackedB {
    pub k_pad: usize,
    pub n_pad: usize,
    /// Row-major `k_pad × n_pad`, zero-padded (the portable loop).
    plain: Vec<i8>,
    /// AMX layout: for each 16-column block, for each 64-deep k block, a 16 × 64-byte
    /// tile whose row `r` holds `B[kb·64 + 4r + j][nb·16 + c]` at byte `4c + j`.
    tiles: Vec<i8>,
    /// AVX2 layout, widened to 16 bits: for each 8-column block, for each pair of `k`,
    /// `[B[2p][c], B[2p + 1][c]]` for the block's 8 columns `c`.
    pairs: Vec<i16>,
}

impl PackedB {
    /// Packs row-major `b` (`k × n`).
    pub fn new(b: &[i8], k: usize, n: usize) -> Self {
        assert_eq!(b.len(), k * n, "weight matrix size");
        let (k_pad, n_pad) = (pad_to(k, K_BLOCK), pad_to(n, N_BLOCK));
        let mut plain = vec![0i8; k_pad * n_pad];
        for r in 0..k {
            plain[r * n_pad..r * n_pad + n].copy_from_slice(&b[r * n..(r + 1) * n]);
        }
        let (kblocks, nblocks) = (k_pad / K_BLOCK, n_pad / 16);
        let mut tiles = vec![0i8; k_pad * n_pad];
        for nb in 0..nblocks {
            for kb in 0..kblocks {
                let tile = &mut tiles[(nb * kblocks + kb) * 1024..][..1024];
                for r in 0..16 {
                    for c in 0..16 {
                        for j in 0..4 {
                            tile[r * 64 + 4 * c + j] =
                                plain[(kb * K_BLOCK + 4 * r + j) * n_pad + nb * 16 + c];
                        }
                    }
                }
            }
        }
        let mut pairs = vec![0i16; k_pad * n_pad];
        for nb in 0..n_pad / 8 {
            for p in 0..k_pad / 2 {
                let block = &mut pairs[(nb * k_pad / 2 + p) * 16..][..16];
                for c in 0..8 {
                    for j in 0..2 {
                        block[2 * c + j] = plain[(2 * p + j) * n_pad + nb * 8 + c].into();
                    }
                }
            }
        }
        PackedB {
            k_pad,
            n_pad,
            plain,
            tiles,
            pairs,
        }
    }
}

/// A run of GEMMs on one thread: with AMX, the tile configuration is loaded once for
/// all of them and the tiles released when the session drops.
pub struct Session {
    kernel: Kernel,
    /// Tile state belongs to a thread: a session must not move to another.
    _thread_bound: std::marker::PhantomData<*const ()>,
}

impl Session {
    pub fn begin(kernel: Kernel) -> Session {
        if kernel == Kernel::Amx {
            // SAFETY: `Kernel::Amx` is only ever detected after the CPU reported
            // AMX-INT8 and the OS granted the tile state.
            unsafe { amx::begin() };
        }
        Session {
            kernel,
            _thread_bound: std::marker::PhantomData,
        }
    }

    /// `c = a · b` (overwrites `c`).
    #[inline(always)]
    pub fn gemm(&self, m: usize, a: &[u8], b: &PackedB, c: &mut [i32]) {
        assert!(
            m.is_multiple_of(M_BLOCK),
            "m = {m} is not a multiple of {M_BLOCK}"
        );
        assert!(
            a.len() >= m * b.k_pad && c.len() >= m * b.n_pad,
            "gemm operand sizes"
        );
        match self.kernel {
            // SAFETY: the session loaded the tile configuration on this thread (it
            // cannot leave it: not `Send`); sizes checked above.
            Kernel::Amx => unsafe { amx::gemm(m, a, b.k_pad, b.n_pad, &b.tiles, c) },
            // SAFETY: `Kernel::Vnni` is only offered where the CPU reported it.
            Kernel::Vnni => unsafe { vnni::gemm(m, a, b.k_pad, b.n_pad, &b.tiles, c) },
            // SAFETY: `Kernel::Avx2` is only offered where the CPU reported it.
            Kernel::Avx2 => unsafe { avx2::gemm(m, a, b.k_pad, b.n_pad, &b.pairs, c) },
            Kernel::Portable => portable(m, a, b, c),
        }
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        if self.kernel == Kernel::Amx {
            // SAFETY: as in `begin`.
            unsafe { amx::end() };
        }
    }
}

/// `c = a · b` (overwrites `c`), in a session of its own.
#[cfg(test)]
fn gemm(kernel: Kernel, m: usize, a: &[u8], b: &PackedB, c: &mut [i32]) {
    Session::begin(kernel).gemm(m, a, b, c)
}

/// The reference loop: row by row, `k` outer so the compiler vectorises over `n`.
#[inline(always)]
fn portable(m: usize, a: &[u8], b: &PackedB, c: &mut [i32]) {
    let (k_pad, n_pad) = (b.k_pad, b.n_pad);
    for (row, out) in a.chunks_exact(k_pad).zip(c.chunks_exact_mut(n_pad)).take(m) {
        out.fill(0);
        for (kk, &av) in row.iter().enumerate() {
            if av == 0 {
                continue;
            }
            let av = av as i32;
            let brow = &b.plain[kk * n_pad..(kk + 1) * n_pad];
            for (o, &bv) in out.iter_mut().zip(brow) {
                *o += av * bv as i32;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> u64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        *seed >> 33
    }

    /// Both kernels equal the naive triple loop on awkward shapes (padding in k and n).
    #[test]
    fn kernels_equal_the_definition() {
        let mut seed = 7;
        for (m, k, n) in [(32, 64, 32), (64, 512, 64), (96, 80, 40), (32, 1024, 128)] {
            let b: Vec<i8> = (0..k * n).map(|_| lcg(&mut seed) as i8).collect();
            let packed = PackedB::new(&b, k, n);
            let mut a = vec![0u8; m * packed.k_pad];
            for r in 0..m {
                for kk in 0..k {
                    a[r * packed.k_pad + kk] = lcg(&mut seed) as u8;
                }
            }
            let mut want = vec![0i32; m * n];
            for r in 0..m {
                for col in 0..n {
                    want[r * n + col] = (0..k)
                        .map(|kk| a[r * packed.k_pad + kk] as i32 * b[kk * n + col] as i32)
                        .sum();
                }
            }
            for kernel in Kernel::available() {
                let mut c = vec![-1i32; m * packed.n_pad];
                gemm(kernel, m, &a, &packed, &mut c);
                for r in 0..m {
                    assert_eq!(
                        &c[r * packed.n_pad..r * packed.n_pad + n],
                        &want[r * n..(r + 1) * n],
                        "{kernel:?} row {r} of {m}×{k}×{n}"
                    );
                }
            }
        }
    }
}
