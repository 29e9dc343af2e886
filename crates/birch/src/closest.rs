//! The closest-entry search of insertion, the hot loop of [`crate::Birch::insert`].
//!
//! Every node keeps a mirror of its entries' centroids (as scikit-learn keeps
//! `init_centroids_`), here in f64 blocks of 8 entries, dimension-major, so one
//! broadcast-multiply-add per dimension advances 8 dot products. Entries are ranked by
//! `−2·c·x + ‖c‖²` like scikit-learn; the first minimum wins.

use crate::simd::Kernel;

const LANES: usize = 8;

#[derive(Debug, Clone, Default)]
pub(crate) struct Mirror {
    dim: usize,
    /// Per block: `dim × 8` values.
    data: Vec<f64>,
    /// `‖c‖²` per entry (padding: +∞).
    norms: Vec<f64>,
}

impl Mirror {
    pub fn new(dim: usize) -> Self {
        Self {
            dim,
            data: Vec::new(),
            norms: Vec::new(),
        }
    }

    pub fn clear(&mut self) {
        self.data.clear();
        self.norms.clear();
    }

    /// Records entry `i`'s centroid and squared norm.
    pub fn set(&mut self, i: usize, centroid: &[f64], sq_norm: f64) {
        let block = i / LANES;
        if self.norms.len() <= block * LANES {
            self.data.resize((block + 1) * self.dim * LANES, 0.0);
            self.norms.resize((block + 1) * LANES, f64::INFINITY);
        }
        let base = block * self.dim * LANES + i % LANES;
        for (k, &c) in centroid.iter().enumerate() {
            self.data[base + k * LANES] = c;
        }
        self.norms[i] = sq_norm;
    }

    /// Squared norm recorded for entry `i`.
    pub fn norm(&self, i: usize) -> f64 {
        self.norms[i]
    }

    /// Dot products of `x` with entries `from..n`, into `out[from..n]` (a split needs
    /// only the upper triangle; each product has the same bits however many are asked
    /// for, and `out` below `from` may be overwritten with others).
    pub fn dots(&self, from: usize, n: usize, x: &[f64], out: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if crate::simd::selected() == Kernel::Avx512 {
            // SAFETY: `selected` returns Avx512 only when the CPU supports AVX-512F.
            return unsafe { dots_avx512(self, from, n, x, out) };
        }
        #[cfg(target_arch = "x86_64")]
        if crate::simd::selected() == Kernel::Avx2 {
            // SAFETY: `selected` returns Avx2 only when the CPU supports AVX2 and FMA.
            return unsafe { dots_avx2(self, from, n, x, out) };
        }
        dots_by(self, from, n, x, out, |b, dots| {
            *dots = block_dots_portable(self, b, x)
        });
    }

    /// The closest of the first `n` entries to `x`.
    pub fn closest(&self, n: usize, x: &[f64]) -> usize {
        debug_assert!(n <= self.norms.len());
        match crate::simd::selected() {
            // SAFETY: `selected` returns a kernel only when the CPU supports it.
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => unsafe { closest_avx512(self, n, x) },
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => unsafe { closest_avx2(self, n, x) },
            _ => closest_portable(self, n, x),
        }
    }
}

/// Picks the first minimum of `dot · −2 + norm` over a block's live lanes.
#[inline(always)]
fn rank(dots: &[f64; LANES], norms: &[f64], first: usize, n: usize, best: &mut (f64, usize)) {
    for (lane, (&dot, &norm)) in dots.iter().zip(norms).enumerate().take(n - first) {
        let d = dot * -2.0 + norm;
        if d < best.0 {
            *best = (d, first + lane);
        }
    }
}

#[inline(always)]
fn block_dots_portable(m: &Mirror, b: usize, x: &[f64]) -> [f64; LANES] {
    let dim = m.dim;
    let block = &m.data[b * dim * LANES..(b + 1) * dim * LANES];
    let mut chains = [[0.0f64; LANES]; 2];
    for (k, &xk) in x.iter().enumerate() {
        let row = &block[k * LANES..(k + 1) * LANES];
        let chain = &mut chains[k & 1];
        for lane in 0..LANES {
            chain[lane] += xk * row[lane];
        }
    }
    let mut dots = [0.0f64; LANES];
    for lane in 0..LANES {
        dots[lane] = chains[0][lane] + chains[1][lane];
    }
    dots
}

#[inline(always)]
fn closest_portable(m: &Mirror, n: usize, x: &[f64]) -> usize {
    closest_by(m, n, x, |b, dots| *dots = block_dots_portable(m, b, x))
}

/// Dot products of `x` with the 8 entries of block `b`: the AVX-512 kernel's four
/// chains and operations, 8 lanes as two halves of 4, so both give the same bits. (The
/// portable loop compiled for AVX2 kept its two chains in memory: a store and a reload
/// per step, most of the insertion's search time on an AMD EPYC.)
///
/// # Safety
/// AVX2 and FMA; block `b` lies inside `m.data` and `x` has `m.dim` values.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn block_dots_avx2(m: &Mirror, b: usize, x: &[f64], out: &mut [f64; LANES]) {
    use std::arch::x86_64::*;
    let dim = m.dim;
    // SAFETY: guaranteed by the caller.
    unsafe {
        let p = m.data.as_ptr().add(b * dim * LANES);
        let mut chains = [[_mm256_setzero_pd(); 2]; 4];
        let step = |k: usize, chain: &mut [__m256d; 2]| {
            let xk = _mm256_set1_pd(*x.get_unchecked(k));
            chain[0] = _mm256_fmadd_pd(xk, _mm256_loadu_pd(p.add(k * LANES)), chain[0]);
            chain[1] = _mm256_fmadd_pd(xk, _mm256_loadu_pd(p.add(k * LANES + 4)), chain[1]);
        };
        let mut k = 0;
        while k + 4 <= dim {
            for (c, chain) in chains.iter_mut().enumerate() {
                step(k + c, chain);
            }
            k += 4;
        }
        while k < dim {
            step(k, &mut chains[0]);
            k += 1;
        }
        let [c0, c1, c2, c3] = chains;
        for (half, dst) in out.chunks_exact_mut(4).enumerate() {
            let sum = _mm256_add_pd(
                _mm256_add_pd(c0[half], c1[half]),
                _mm256_add_pd(c2[half], c3[half]),
            );
            _mm256_storeu_pd(dst.as_mut_ptr(), sum);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn closest_avx2(m: &Mirror, n: usize, x: &[f64]) -> usize {
    // SAFETY (for the closure): blocks lie inside `data` (`closest_by` checks); AVX2
    // and FMA are enabled here.
    closest_by(m, n, x, |b, dots| unsafe { block_dots_avx2(m, b, x, dots) })
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn dots_avx2(m: &Mirror, from: usize, n: usize, x: &[f64], out: &mut [f64]) {
    // SAFETY: as in `closest_avx2`.
    dots_by(m, from, n, x, out, |b, dots| unsafe {
        block_dots_avx2(m, b, x, dots)
    })
}

/// The closest of the first `n` entries, block by block with one kernel's dot products
/// (`block_dots(b, out)`); inlined into each kernel's `target_feature` function.
#[inline(always)]
fn closest_by(
    m: &Mirror,
    n: usize,
    x: &[f64],
    mut block_dots: impl FnMut(usize, &mut [f64; LANES]),
) -> usize {
    let blocks = n.div_ceil(LANES);
    assert!(m.data.len() >= blocks * m.dim * LANES && x.len() >= m.dim);
    let mut best = (f64::INFINITY, 0);
    let mut dots = [0.0f64; LANES];
    for b in 0..blocks {
        block_dots(b, &mut dots);
        rank(
            &dots,
            &m.norms[b * LANES..(b + 1) * LANES],
            b * LANES,
            n,
            &mut best,
        );
    }
    best.1
}

/// Dot products with the entries of the blocks from `from`'s to `n`'s into `out`, with
/// one kernel's block dot products (see [`closest_by`]).
#[inline(always)]
fn dots_by(
    m: &Mirror,
    from: usize,
    n: usize,
    x: &[f64],
    out: &mut [f64],
    mut block_dots: impl FnMut(usize, &mut [f64; LANES]),
) {
    let blocks = n.div_ceil(LANES);
    assert!(m.data.len() >= blocks * m.dim * LANES && x.len() >= m.dim && out.len() >= n);
    let mut dots = [0.0f64; LANES];
    for b in from / LANES..blocks {
        block_dots(b, &mut dots);
        let live = (n - b * LANES).min(LANES);
        out[b * LANES..b * LANES + live].copy_from_slice(&dots[..live]);
    }
}

/// Dot products of `x` with the 8 entries of block `b`, in four chains so that
/// consecutive multiply-adds do not wait on each other.
///
/// # Safety
/// AVX-512F; block `b` lies inside `m.data` and `x` has `m.dim` values.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn block_dots_avx512(m: &Mirror, b: usize, x: &[f64], out: &mut [f64; LANES]) {
    use std::arch::x86_64::*;
    let dim = m.dim;
    // SAFETY: guaranteed by the caller.
    unsafe {
        let p = m.data.as_ptr().add(b * dim * LANES);
        let mut chains = [_mm512_setzero_pd(); 4];
        let mut k = 0;
        while k + 4 <= dim {
            for (c, chain) in chains.iter_mut().enumerate() {
                *chain = _mm512_fmadd_pd(
                    _mm512_set1_pd(*x.get_unchecked(k + c)),
                    _mm512_loadu_pd(p.add((k + c) * LANES)),
                    *chain,
                );
            }
            k += 4;
        }
        while k < dim {
            chains[0] = _mm512_fmadd_pd(
                _mm512_set1_pd(*x.get_unchecked(k)),
                _mm512_loadu_pd(p.add(k * LANES)),
                chains[0],
            );
            k += 1;
        }
        let sum = _mm512_add_pd(
            _mm512_add_pd(chains[0], chains[1]),
            _mm512_add_pd(chains[2], chains[3]),
        );
        _mm512_storeu_pd(out.as_mut_ptr(), sum);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn closest_avx512(m: &Mirror, n: usize, x: &[f64]) -> usize {
    // SAFETY (for the closure): blocks lie inside `data` (`closest_by` checks);
    // AVX-512F is enabled here.
    closest_by(m, n, x, |b, dots| unsafe {
        block_dots_avx512(m, b, x, dots)
    })
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn dots_avx512(m: &Mirror, from: usize, n: usize, x: &[f64], out: &mut [f64]) {
    // SAFETY: as in `closest_avx512`.
    dots_by(m, from, n, x, out, |b, dots| unsafe {
        block_dots_avx512(m, b, x, dots)
    })
}
