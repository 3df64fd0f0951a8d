//! Process-wide allocator settings for tensor work on CPU.
//!
//! What it is: [`keep_freed_memory`], which tells glibc's `malloc` to keep freed memory for
//! reuse instead of handing it back to the kernel. A forward pass allocates and frees buffers
//! of a few MiB per op; with glibc's defaults (a dynamic mmap threshold that starts at 128 KiB,
//! trimming above 128 KiB of free heap top) many of them are fresh pages that fault in and are
//! zeroed by the kernel each time. Measured on the `mid` Qwen3-VL benchmark (1 thread): page
//! faults 344 k → 153 k per run, kernel time 1.15 s → 0.51 s, prefill about 20 % faster; the
//! peak resident memory is unchanged within 2 %. Buffers above 32 MiB (glibc's largest mmap
//! threshold) — the `(rows, 151 936)` logits of a planning step at the real vocabulary and their
//! gradients — were still mapped and unmapped at every use, and from a rayon thread they came
//! from a per-thread arena; so `mmap` is off and one arena serves every thread. Measured on the
//! `plan_step` example's mid shape (1 thread, 2026-12-25, EPYC Zen 5): SFT step 5 267 → 2 664 ms,
//! GRPO step (1 scene × G = 4) 21 892 → 12 476 ms, page faults per GRPO step 3.04 M → 0.38 M, the
//! same losses, peak resident memory 6.37 → 7.26 GB; either setting alone gains 5–15 %; the demo
//! (tiny shapes, 2 threads) 113.9 s against 114.2 s, the same report, peak 962 → 889 MB. The free
//! top of the heap was then still returned above 1 GiB, which a GRPO step's logits blocks (each
//! `(C, 151 936)` f32, hundreds of MiB) crossed at every step; the heap is now never trimmed:
//! the same GRPO step 10.9–11.9 → 7.3–8.0 s, page faults per step 0.31 M → 5.5 k, peak resident
//! memory 6.86 → 6.88 GB (2 steps, 2026-12-25, EPYC Zen 5, with the AVX-512 f32 products).
//! Equivalent to `GLIBC_TUNABLES=glibc.malloc.mmap_threshold=33554432:
//! glibc.malloc.trim_threshold=18446744073709551615:glibc.malloc.mmap_max=0:glibc.malloc.arena_max=1`.
//! What it is not: an allocator; elsewhere than glibc it does nothing.

/// Buffers up to 32 MiB (glibc's largest allowed threshold) come from the heap, not `mmap`.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MMAP_THRESHOLD: libc::c_int = 32 << 20;
/// The heap's free top is never returned to the kernel (glibc: −1 turns trimming off).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const TRIM_THRESHOLD: libc::c_int = -1;

/// Keeps freed memory in the process for reuse (glibc); called once at the start of a binary
/// (the `focusdrive` CLI, the benchmarks), before it starts threads (an arena a thread already
/// holds stays its own). Idempotent; a no-op where `malloc` is not glibc's.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: `mallopt` only changes malloc's tuning parameters; it is safe to call at any time.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD);
        libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD);
        // Larger buffers from the heap too, and every thread's from the one arena.
        libc::mallopt(libc::M_MMAP_MAX, 0);
        libc::mallopt(libc::M_ARENA_MAX, 1);
    }
}
