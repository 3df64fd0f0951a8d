//! Prefill and decode throughput of the Qwen3-VL port on CPU, with random weights.
//!
//! Weights are random and held as constants, as a loaded checkpoint is (see `random_model`).
//! Configs: `tiny` (the committed golden checkpoint's config, its 100×70 image) and `mid`
//! (`tools/bench/qwen3vl-mid.json`: text hidden 512, 8 layers, vocabulary 151936; vision
//! width 256, 8 blocks; a 512×288 image → 144 image tokens). The PyTorch side is
//! `tools/bench/qwen3vl_bench.py` on the same configs and thread count.
//!
//! Run: `RAYON_NUM_THREADS=2 cargo bench -p focusdrive-model --bench qwen3vl -- [tiny|mid]`.
//! Prints prompt tokens, prefill tokens/s (vision + decoder prefill + last logits), decode
//! tokens/s, and the process's peak resident memory (VmHWM).

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use focusdrive_model::qwen3vl::{generate, Config, GridThw, Qwen3Vl, SamplingParams};
use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

const DECODE_TOKENS: usize = 32;
const REPEATS: usize = 3;

fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .map(|v| v.parse::<f64>().unwrap_or(0.0))
            })
        })
        .unwrap_or(0.0)
        / 1024.0
}

fn prompt(cfg: &Config, n_image: usize, n_text: usize) -> Vec<u32> {
    // <|im_start|>user\n<|vision_start|> [image] <|vision_end|> text… <|im_end|>\n<|im_start|>assistant\n,
    // with text ids folded into the vocabulary (random weights: only the shape matters).
    let v = cfg.text_config.vocab_size as u32;
    let text = |ids: &[u32]| ids.iter().map(|&i| i % v).collect::<Vec<_>>();
    let mut ids = text(&[151644, 872, 198]);
    ids.push(cfg.vision_start_token_id);
    ids.extend(std::iter::repeat_n(cfg.image_token_id, n_image));
    ids.push(cfg.vision_end_token_id);
    ids.extend((0..n_text as u32).map(|i| 100 + i));
    ids.extend(text(&[151645, 198, 151644, 77091, 198]));
    ids
}

/// Random weights (the model's own initialisation), then rebuilt from them as constants, the
/// way a loaded checkpoint is held (inference layout; PyTorch's side runs under `no_grad`).
fn random_model(cfg: &Config) -> Qwen3Vl {
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    Qwen3Vl::new(cfg, vb).expect("model builds");
    let weights: HashMap<String, Tensor> = varmap
        .data()
        .lock()
        .expect("var map lock")
        .iter()
        .map(|(k, v)| (k.clone(), v.as_tensor().detach()))
        .collect();
    drop(varmap);
    Qwen3Vl::new(
        cfg,
        VarBuilder::from_tensors(weights, DType::F32, &Device::Cpu),
    )
    .expect("model builds")
}

fn run(name: &str, cfg: &Config, (w, h): (usize, usize), n_text: usize) {
    let model = random_model(cfg);
    let v = &cfg.vision_config;
    let grid = GridThw {
        t: 1,
        h: h / v.patch_size,
        w: w / v.patch_size,
    };
    let row = v.in_channels * v.temporal_patch_size * v.patch_size * v.patch_size;
    let pixels = Tensor::randn(0f32, 1.0, (grid.patches(), row), &Device::Cpu).unwrap();
    let ids = prompt(cfg, grid.merged_tokens(v.spatial_merge_size), n_text);
    let image = Some((&pixels, &[grid][..]));
    let time = |n: usize| {
        let params = SamplingParams::greedy(n, vec![]);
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
    let which: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let want = |n: &str| which.is_empty() || which.iter().any(|w| w == n);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    println!(
        "threads: {} (RAYON_NUM_THREADS={})",
        candle_core::utils::get_num_threads(),
        std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "unset".into())
    );
    if want("tiny") {
        let cfg =
            Config::from_file(&root.join("tests/fixtures/qwen3vl-tiny/model/config.json")).unwrap();
        run("tiny", &cfg, (96, 64), 24);
    }
    if want("mid") {
        let cfg = Config::from_file(&root.join("../../tools/bench/qwen3vl-mid.json")).unwrap();
        run("mid", &cfg, (512, 288), 24);
    }
}
