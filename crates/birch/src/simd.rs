//! Which instruction set the kernels use: detected at run time, or forced (to compare
//! the paths in tests and benchmarks). Forcing a set the CPU lacks falls back to the
//! best one it has below it, so no choice is ever unsafe.

use std::sync::atomic::{AtomicU8, Ordering};

/// An instruction-set choice for the kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kernel {
    /// The best the CPU supports.
    Auto = 0,
    Avx512 = 1,
    Avx2 = 2,
    /// Plain code for any target.
    Portable = 3,
}

static FORCED: AtomicU8 = AtomicU8::new(Kernel::Auto as u8);

/// Forces a kernel for the whole process (`Kernel::Auto` restores detection).
pub fn force(kernel: Kernel) {
    FORCED.store(kernel as u8, Ordering::Relaxed);
}

/// The kernel the next call will use: the forced one if the CPU supports it, else the
/// best supported one below it.
pub fn selected() -> Kernel {
    let forced = FORCED.load(Ordering::Relaxed);
    #[cfg(target_arch = "x86_64")]
    {
        if forced <= Kernel::Avx512 as u8 && std::arch::is_x86_feature_detected!("avx512f") {
            return Kernel::Avx512;
        }
        if forced <= Kernel::Avx2 as u8
            && std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
        {
            return Kernel::Avx2;
        }
    }
    let _ = forced;
    Kernel::Portable
}

/// Asks the CPU to bring `values` into cache ahead of use: the CF-tree's entries each
/// own their sums on the heap, and a pass over a node's entries otherwise waits on one
/// cache miss after another.
#[inline(always)]
pub(crate) fn prefetch_slice<T>(values: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let bytes = std::mem::size_of_val(values);
        let start = values.as_ptr() as *const i8;
        for offset in (0..bytes).step_by(64) {
            // SAFETY: a prefetch never faults; the address lies inside `values`.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(start.add(offset)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = values;
}

/// Asks the CPU to bring the `len` values from `start` into cache for writing
/// (`PREFETCHW`, where the CPU has it), so that stores there later find their lines
/// owned instead of waiting for them — and holding up every store after them.
#[inline(always)]
pub(crate) fn prefetch_for_write<T>(start: *const T, len: usize) {
    #[cfg(target_arch = "x86_64")]
    if has_prefetchw() {
        let bytes = len * std::mem::size_of::<T>();
        let start = start as *const u8;
        for offset in (0..bytes).step_by(64) {
            // SAFETY: the CPU has the instruction; a prefetch never faults and writes
            // nothing, and the asm only reads its register operand.
            unsafe {
                std::arch::asm!(
                    "prefetchw [{0}]",
                    in(reg) start.wrapping_add(offset),
                    options(nostack, readonly, preserves_flags)
                )
            };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (start, len);
}

/// 0: not asked yet, 1: no `PREFETCHW`, 2: `PREFETCHW`.
#[cfg(target_arch = "x86_64")]
static PREFETCHW: AtomicU8 = AtomicU8::new(0);

/// Whether the CPU has `PREFETCHW` (CPUID 8000_0001h, ECX bit 8: `std` does not
/// detect it).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn has_prefetchw() -> bool {
    match PREFETCHW.load(Ordering::Relaxed) {
        0 => detect_prefetchw(),
        known => known == 2,
    }
}

#[cfg(target_arch = "x86_64")]
#[cold]
fn detect_prefetchw() -> bool {
    use std::arch::x86_64::__cpuid;
    #[allow(unused_unsafe)]
    // SAFETY: CPUID exists on every x86-64 CPU; leaf 8000_0001h is asked only where
    // the highest extended leaf reaches it.
    let yes = unsafe {
        __cpuid(0x8000_0000).eax >= 0x8000_0001 && (__cpuid(0x8000_0001).ecx >> 8) & 1 == 1
    };
    PREFETCHW.store(if yes { 2 } else { 1 }, Ordering::Relaxed);
    yes
}
