//! Where a binary's tensor work runs: on a thread of rayon's global pool.
//!
//! What it is: [`on_pool`], which runs a closure on one of the threads of rayon's global pool (the
//! pool that candle's gemm and element-wise maps, FocusDrive's own fast paths and the training
//! loop's parallel items split their work over), with a main-thread-sized stack. Called from a
//! thread outside the pool, as a binary's main thread is, every parallel op (each matrix product,
//! each large element-wise map) injects its work into the pool, wakes the pool's threads and blocks
//! on a futex until they are done: two cross-thread wake-ups per op on the critical path, and with
//! `RAYON_NUM_THREADS=2` three threads on two cores, the caller asleep. On a pool thread the same
//! op pushes its second half onto that thread's own deque and works on the first; the other thread
//! steals the second, or the caller takes it too when the other thread is slow to wake. Measured
//! on the 512×288 gaze step (`gaze_step` example, 2 threads, 2026-12-25, loaded 2-vCPU EPYC): 14 %
//! of all samples in the kernel's task switch, 7 % under `sched_yield` and 5 % in futex waits
//! (mostly `rayon_core::latch::LockLatch::wait_and_reset`: the main thread waiting) before,
//! 2.2 %, 0.6 % and 1 % after; context switches of a 20-step run 36 447 → 1 273, its CPU time
//! 1 666 → 1 143 ms.
//! What it is not: a pool of its own or a thread-count setting: the pool is rayon's global one,
//! sized as rayon sizes it (`RAYON_NUM_THREADS`, else the CPUs); candle's `Device::with_context`
//! does the same on a second, private pool. Results do not depend on the thread an op is called
//! from: every op's split is fixed by its sizes and the thread count.

/// The stack of the pool's threads: the main thread's on Linux (rayon's default is 2 MiB), since
/// the work that ran on the main thread runs on one of them, and candle's backward walks the graph
/// recursively.
const STACK_BYTES: usize = 8 << 20;

/// Runs `f` on a thread of rayon's global pool and returns its result (module doc). The first
/// call builds the global pool with [`STACK_BYTES`] stacks unless something built it before;
/// called from a pool thread, `f` runs in place.
pub fn on_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    // An error means the global pool exists already (built by an earlier call or by the first
    // parallel op): it is used as it is.
    let _ = rayon::ThreadPoolBuilder::new()
        .stack_size(STACK_BYTES)
        .build_global();
    rayon::scope(|_| f())
}

#[cfg(test)]
mod tests {
    use super::on_pool;

    #[test]
    fn the_closure_runs_on_a_pool_thread_and_returns_its_value() {
        assert_eq!(rayon::current_thread_index(), None);
        let (index, value) = on_pool(|| (rayon::current_thread_index(), 6 * 7));
        assert!(index.is_some(), "ran outside the pool");
        assert_eq!(value, 42);
        // Nested: in place, on the same thread.
        let nested = on_pool(|| {
            (
                rayon::current_thread_index(),
                on_pool(rayon::current_thread_index),
            )
        });
        assert_eq!(nested.0, nested.1);
    }
}
