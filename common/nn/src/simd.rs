//! Runs a loop with the widest vector instructions the CPU has, chosen at run time.
//!
//! The binaries are built for baseline x86-64 (SSE2), so a plain loop over `f32` uses 4 lanes.
//! [`run`] calls its closure from a function compiled for AVX-512 or AVX2 when the CPU has
//! them; the closure is inlined there and LLVM vectorises it with those lanes. Rust never
//! fuses a multiply and an add on its own and lanes are independent, so every element gets
//! the same operations in the same order whatever is chosen: the results are bitwise the same
//! on every path, only faster.

/// Calls `f` compiled for the best instruction set available (mark the closure
/// `#[inline(always)]` so that it is compiled into the dispatching function).
#[inline(always)]
pub(crate) fn run<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F, checked just above.
            return unsafe { with_avx512(f) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { with_avx2(f) };
        }
    }
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,avx")]
unsafe fn with_avx512<R>(f: impl FnOnce() -> R) -> R {
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx")]
unsafe fn with_avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}
