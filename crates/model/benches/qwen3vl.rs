//! Prefill and decode throughput of the Qwen3-VL port on CPU, with random weights.
//!
//! Weights are random and held as constants, as a loaded checkpoint is (see `random_model`).
//! Configs: `tiny` (the committed golden checkpoint's config, its 100×70 image) and `mid`
//! (`tools/bench/qwen3vl-mid.json`: text hidden 512, 8 layers, vocabulary 151936; vision
//! width 256, 8 blocks; a 512×288 image → 144 image tokens). The PyTorch side is
//! `tools/bench/qwen3vl_bench.py` on the same configs and thread count. `2b` (Qwen3-VL-2B's
//! shapes, the paper's 1920×1088 frame → 2040 image tokens) runs only when named, on the device
//! `FOCUSDRIVE_BENCH_DEVICE` names (`scripts/gpu-check.sh`).
//!
//! Run: `RAYON_NUM_THREADS=2 cargo bench -p focusdrive-model --bench qwen3vl -- [tiny|mid]`.
//! Prints prompt tokens, prefill tokens/s (vision + decoder prefill + last logits), decode
//! tokens/s, and the process's peak resident memory (VmHWM).

mod common;

use common::{config, peak_rss_mib, print_threads, prompt, random_image, random_model};
use focusdrive_model::qwen3vl::{generate, Config, SamplingOptions};
use std::time::Instant;

const DECODE_TOKENS: usize = 32;
const REPEATS: usize = 3;

fn run(name: &str, cfg: &Config, (w, h): (usize, usize), n_text: usize) {
    let model = random_model(cfg);
    let (pixels, grid) = random_image(cfg, (w, h));
    let v = &cfg.vision_config;
    let ids = prompt(cfg, grid.merged_tokens(v.spatial_merge_size), n_text);
    let image = Some((&pixels, &[grid][..]));
    let time = |n: usize| {
        let params = SamplingOptions::greedy(n, vec![]);
        let t0 = Instant::now();
        let out = generate(&model, &ids, image, &params, false, |_| Ok(())).expect("generate");
        assert_eq!(out.tokens.len(), n);
        t0.elapsed().as_secs_f64()
    };
    time(1); // warm-up
    let prefill = (0..REPEATS).map(|_| time(1)).fold(f64::INFINITY, f64::min);
    let full = (0..REPEATS)
        .map(|_| time(DECODE_TOKENS + 1))
        .fold(f64::INFINITY, f64::min);
    let decode = (full - prefill).max(1e-9);
    println!(
        "{name}: prompt {} tokens ({} image), prefill {:.1} tok/s ({:.1} ms), decode {:.1} tok/s, peak RSS {:.0} MiB",
        ids.len(),
        grid.merged_tokens(v.spatial_merge_size),
        ids.len() as f64 / prefill,
        prefill * 1e3,
        DECODE_TOKENS as f64 / decode,
        peak_rss_mib()
    );
}

fn main() {
    focusdrive_model::allocator::keep_freed_memory();
    // As the CLI: the work on a thread of rayon's pool (`focusdrive_model::threads`).
    focusdrive_model::threads::on_pool(bench);
}

fn bench() {
    let which: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let want = |n: &str| which.is_empty() || which.iter().any(|w| w == n);
    print_threads();
    if want("tiny") {
        run("tiny", &config("tiny"), (96, 64), 24);
    }
    if want("mid") {
        run("mid", &config("mid"), (512, 288), 24);
    }
    // Only when asked for (the GPU check): the paper's frame on Qwen3-VL-2B's shapes.
    if which.iter().any(|w| w == "2b") {
        run("2b", &config("2b"), (1920, 1088), 64);
    }
}
