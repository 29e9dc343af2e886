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
