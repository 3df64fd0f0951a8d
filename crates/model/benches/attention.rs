//! Peak memory and time of one attention forward + backward, full path against the memory-bounded
//! path (`qwen3vl::attention`), on Qwen3-VL-2B's text shape at 2.8k tokens: 16 query heads over
//! 8 key/value heads, head width 128, one causal row, f32.
//!
//! The attention core only (scores, mask, softmax, the value product, their backward): the
//! projections, norms and rope around it are the same on both paths. q, k, v are trainable
//! variables and the loss is `Σ out ⊙ w`. Peak memory is the heap's high-water mark above what
//! was live before the forward (inputs and `w`), counted by this binary's global allocator; it
//! includes the three input gradients (3 × 11 MiB at 2.8k tokens). Time is the best of
//! `REPEATS`, the two paths interleaved.
//!
//! Run: `RAYON_NUM_THREADS=2 cargo bench -p focusdrive-model --bench attention -- [L] [blocks]
//! [rows=N…] [vision]` (L = tokens, default 2800; `blocks` adds a sweep of the bounded path's
//! rows per block, `rows=N` one block size).
//! `vision` runs the bounded path alone at the vision tower's shape (16 heads of width 64 over
//! 8 160 patches), where the full path's scores alone are 4 GiB per copy.

mod common;

use candle_core::{DType, Tensor, Var};
use common::{bench_device, print_threads};
use focusdrive_model::qwen3vl::attention::{attend, attend_full, KeyMask};
use focusdrive_model::qwen3vl::AttentionOptions;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

const REPEATS: usize = 3;

/// The system allocator, counting live bytes and their high-water mark.
struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is forwarded to `System` unchanged; only counters are added.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = System.alloc(layout);
        if !p.is_null() {
            let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(live, Ordering::Relaxed);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout);
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

const MIB: f64 = 1024.0 * 1024.0;

/// Which path a run takes.
#[derive(Clone, Copy)]
enum Path {
    Full,
    /// The bounded path with this many query rows per block.
    Bounded(usize),
}

/// One forward + backward: (seconds, peak MiB above the live heap at the start).
fn step((q, k, v): (&Var, &Var, &Var), w: &Tensor, mask: &KeyMask, path: Path) -> (f64, f64) {
    let keys = k.dim(2).expect("k (B, K, S, d)");
    let scale = (q.dim(3).expect("q (B, K, R·L, d)") as f64).powf(-0.5);
    let base = LIVE.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let t0 = Instant::now();
    let out = match path {
        Path::Full => {
            let additive = mask.additive(keys, DType::F32, q.device()).expect("mask");
            attend_full(
                q.as_tensor(),
                k.as_tensor(),
                v.as_tensor(),
                scale,
                additive.as_ref(),
            )
        }
        Path::Bounded(rows) => attend(
            q.as_tensor(),
            k.as_tensor(),
            v.as_tensor(),
            scale,
            mask,
            rows,
        ),
    }
    .expect("attention");
    let grads = (out * w)
        .and_then(|t| t.sum_all())
        .and_then(|l| l.backward())
        .expect("backward");
    assert!(grads.get(q.as_tensor()).is_some() && grads.get(k.as_tensor()).is_some());
    let secs = t0.elapsed().as_secs_f64();
    drop(grads);
    let peak = PEAK.load(Ordering::Relaxed).saturating_sub(base) as f64 / MIB;
    (secs, peak)
}

/// Best time and peak memory of each path over `REPEATS` interleaved rounds.
fn run(
    name: &str,
    (heads, kv, l, d): (usize, usize, usize, usize),
    mask: KeyMask,
    paths: &[(String, Path)],
) {
    let dev = bench_device();
    let rows = heads / kv * l;
    let var = |s: usize| {
        Var::from_tensor(&Tensor::randn(0f32, 1.0, (1, kv, s, d), &dev).expect("randn"))
            .expect("var")
    };
    let (q, k, v) = (var(rows), var(l), var(l));
    let w = Tensor::randn(0f32, 1.0, (1, kv, rows, d), &dev).expect("randn");
    let mut best = vec![(f64::INFINITY, 0f64); paths.len()];
    for _ in 0..REPEATS {
        for ((_, path), best) in paths.iter().zip(best.iter_mut()) {
            let (t, m) = step((&q, &k, &v), &w, &mask, *path);
            *best = (best.0.min(t), best.1.max(m));
        }
    }
    for ((label, _), (t, m)) in paths.iter().zip(&best) {
        println!(
            "{name} {label}: forward + backward {:.0} ms, peak {m:.0} MiB",
            t * 1e3
        );
    }
}

fn main() {
    // As the CLI: the work on a thread of rayon's pool (`focusdrive_model::threads`).
    focusdrive_model::threads::on_pool(bench);
}

fn bench() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let l: usize = args.iter().find_map(|a| a.parse().ok()).unwrap_or(2800);
    print_threads();
    let sweep = args.iter().any(|a| a == "blocks");
    let extra: Vec<usize> = args
        .iter()
        .filter_map(|a| a.strip_prefix("rows=")?.parse().ok())
        .collect();
    // The default block, then (with `blocks`) a sweep of rows per block.
    let bounded = |keys: usize| {
        let rows = AttentionOptions::default().block_rows(keys);
        let mut paths = vec![(rows, Path::Bounded(rows))];
        if sweep {
            paths.extend([64, 128, 256, 512, 1024].map(|r| (r, Path::Bounded(r))));
        }
        paths.extend(extra.iter().map(|&r| (r, Path::Bounded(r))));
        paths
            .into_iter()
            .map(|(r, p)| (format!("bounded ({r} rows per block)"), p))
            .collect::<Vec<_>>()
    };
    let (heads, kv, d) = (16, 8, 128);
    let mut paths = vec![("full".to_string(), Path::Full)];
    paths.extend(bounded(l));
    let causal = KeyMask::Causal {
        past: vec![0],
        new: vec![l],
        width: l,
    };
    run(&format!("text L={l}"), (heads, kv, l, d), causal, &paths);
    if args.iter().any(|a| a == "vision") {
        let (heads, n, d) = (16, 8160, 64);
        let paths = bounded(n);
        run(
            &format!("vision N={n}"),
            (heads, heads, n, d),
            KeyMask::Full,
            &paths,
        );
    }
}
