//! One kernel body compiled for three x86-64 instruction widths — AVX-512 (16 f32 lanes),
//! AVX2 + FMA (8) and the baseline SSE2 (4) — and run at the widest the CPU has (checked at
//! run time): the plain per-element loops of FocusDrive's CPU kernels (the gaze metrics, the
//! model's fused element-wise ops), which the compiler vectorises to the width it is given.
//!
//! Why a macro and not `pulp::Arch::dispatch(closure)`: a closure is compiled as a function
//! of its own, at the baseline width, unless the optimiser happens to inline it into pulp's
//! `#[target_feature]` wrapper — measured: the model's row softmax ran SSE2 code on an AVX2
//! CPU that way. Here the body is an `#[inline(always)]` function called directly from the
//! `#[target_feature]` copies, so it is compiled at each width (helpers it calls must be
//! `#[inline(always)]` too).
//!
//! Only the width changes: Rust neither fuses a multiply and an add nor reorders float
//! operations, so a kernel gives bit-identical results on every CPU (reductions fix their
//! order in code, e.g. eight interleaved partial sums).
//! What it is not: explicit intrinsics; other architectures run the baseline body.
#![deny(missing_docs)]

/// `wide_fn! { fn name(arg: Type, …) -> Output { body } }` defines `name`, running `body`
/// compiled for AVX-512 or AVX2 + FMA where the CPU has it, else for the baseline (crate
/// doc). Without `-> Output`, the function returns nothing. Arguments are plain (no generic
/// parameters); references with elided lifetimes are fine.
///
/// ```
/// focusdrive_simd::wide_fn! {
///     /// Doubles every element.
///     fn double(x: &mut [f32]) {
///         for v in x.iter_mut() {
///             *v *= 2.0;
///         }
///     }
/// }
/// let mut x = [1.0, 2.5];
/// double(&mut x);
/// assert_eq!(x, [2.0, 5.0]);
/// ```
#[macro_export]
macro_rules! wide_fn {
    ($(#[$attr:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $crate::wide_fn! { $(#[$attr])* $vis fn $name($($arg: $ty),*) -> () $body }
    };
    ($(#[$attr:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty $body:block) => {
        $(#[$attr])*
        $vis fn $name($($arg: $ty),*) -> $ret {
            #[inline(always)]
            fn kernel($($arg: $ty),*) -> $ret $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                unsafe fn avx512($($arg: $ty),*) -> $ret {
                    kernel($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                unsafe fn avx2($($arg: $ty),*) -> $ret {
                    kernel($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU supports AVX-512F, checked just above.
                    return unsafe { avx512($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: the CPU supports AVX2 and FMA, checked just above.
                    return unsafe { avx2($($arg),*) };
                }
            }
            kernel($($arg),*)
        }
    };
}
