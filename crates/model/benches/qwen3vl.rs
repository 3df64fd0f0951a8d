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
//! Run: `RAYON_NUM_THREADS=2 cargo bench -p focusdrive-model --bench qwen3vl -- [tiny|mid|2b]
//! [--bf16] [--image WxH] [--repeats N] [--decode N]`: `--bf16` holds the weights in bf16 and
//! computes in bf16 (as `chat --bf16` does); `--image` replaces each config's image size;
//! best of `--repeats` (3) after one warm-up (none with `--repeats 1`), `--decode` (32) tokens.
//! Prints prompt tokens, prefill tokens/s (vision + decoder prefill + last logits), decode
//! tokens/s, and the peak resident memory (VmHWM) of the runs, the random draw excluded.

mod common;

use candle_core::DType;
use common::{
    config, peak_rss_mib, print_threads, prompt, random_image, random_model_in, reset_peak_rss,
};
use focusdrive_model::qwen3vl::{generate, Config, SamplingOptions};
use std::time::Instant;

/// The command line's settings (module doc).
struct Settings {
    dtype: DType,
    image: Option<(usize, usize)>,
    repeats: usize,
    decode: usize,
}

fn run(name: &str, cfg: &Config, size: (usize, usize), n_text: usize, s: &Settings) {
    let model = random_model_in(cfg, s.dtype);
    let (pixels, grid) = random_image(cfg, s.image.unwrap_or(size));
    reset_peak_rss();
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
    if s.repeats > 1 {
        time(1); // warm-up
    }
    let prefill = (0..s.repeats)
        .map(|_| time(1))
        .fold(f64::INFINITY, f64::min);
    let full = (0..s.repeats)
        .map(|_| time(s.decode + 1))
        .fold(f64::INFINITY, f64::min);
    // The decode time is the difference of two runs: not measured when it is within their noise.
    let decode = if full > prefill {
        format!("{:.1} tok/s", s.decode as f64 / (full - prefill))
    } else {
        "not measured (within the prefill's noise)".to_string()
    };
    println!(
        "{name} {}: prompt {} tokens ({} image), prefill {:.1} tok/s ({:.1} ms), decode {decode}, peak RSS {:.0} MiB",
        s.dtype.as_str(),
        ids.len(),
        grid.merged_tokens(v.spatial_merge_size),
        ids.len() as f64 / prefill,
        prefill * 1e3,
        peak_rss_mib()
    );
}

fn main() {
    focusdrive_model::allocator::keep_freed_memory();
    // As the CLI: the work on a thread of rayon's pool (`focusdrive_model::threads`).
    focusdrive_model::threads::on_pool(bench);
}

fn bench() {
    let mut which = Vec::new();
    let mut s = Settings {
        dtype: DType::F32,
        image: None,
        repeats: 3,
        decode: 32,
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |flag: &str| {
            args.next()
                .unwrap_or_else(|| panic!("{flag} needs a value"))
        };
        match a.as_str() {
            "--bf16" => s.dtype = DType::BF16,
            "--image" => {
                let v = value("--image");
                let (w, h) = v
                    .split_once('x')
                    .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
                    .unwrap_or_else(|| panic!("--image {v}: expected WxH"));
                s.image = Some((w, h));
            }
            "--repeats" => s.repeats = value("--repeats").parse().expect("--repeats N ≥ 1"),
            "--decode" => s.decode = value("--decode").parse().expect("--decode N"),
            // cargo bench's own flags (`--bench`).
            flag if flag.starts_with('-') => {}
            name => which.push(name.to_string()),
        }
    }
    assert!(s.repeats >= 1, "--repeats must be at least 1");
    let want = |n: &str| which.is_empty() || which.iter().any(|w| w == n);
    print_threads();
    if want("tiny") {
        run("tiny", &config("tiny"), (96, 64), 24, &s);
    }
    if want("mid") {
        run("mid", &config("mid"), (512, 288), 24, &s);
    }
    // Only when asked for: the paper's frame on Qwen3-VL-2B's shapes.
    if which.iter().any(|w| w == "2b") {
        run("2b", &config("2b"), (1920, 1088), 64, &s);
    }
}
