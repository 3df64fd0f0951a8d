//! Per-pixel kernels compiled twice: for AVX2, used where the CPU has it (checked at
//! run time), and for the baseline, so that the same loops work on eight float32 or
//! four float64 lanes per instruction instead of SSE2's four and two.
//!
//! Only the instruction width changes: the kernels' float operations and their
//! order are the same (nothing is fused into FMA), so the results are identical
//! bit for bit on every CPU.

/// `wide_fn! { fn name(arg: Type, …) -> Output { body } }` defines `name`, running
/// `body` compiled with AVX2 enabled where the CPU supports it. The body's loops
/// must be inlined into it (`#[inline(always)]` helpers) to benefit. Without
/// `-> Output`, the function returns nothing.
macro_rules! wide_fn {
    ($(#[$attr:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        wide_fn! { $(#[$attr])* $vis fn $name($($arg: $ty),*) -> () $body }
    };
    ($(#[$attr:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty $body:block) => {
        $(#[$attr])*
        $vis fn $name($($arg: $ty),*) -> $ret {
            #[inline(always)]
            fn kernel($($arg: $ty),*) -> $ret $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                unsafe fn avx2($($arg: $ty),*) -> $ret {
                    kernel($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU supports AVX2, checked just above.
                    return unsafe { avx2($($arg),*) };
                }
            }
            kernel($($arg),*)
        }
    };
}

pub(crate) use wide_fn;
