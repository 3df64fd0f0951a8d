//! What the model benchmarks share: random weights held like a loaded checkpoint, the chat
//! prompt around one image, random pixels for a grid, and the peak resident memory.
//! (Each bench uses a subset, hence the `dead_code` allowance.)
#![allow(dead_code)]

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use focusdrive_model::qwen3vl::{Config, GridThw, Qwen3Vl};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The process's peak resident memory (VmHWM) in MiB.
pub fn peak_rss_mib() -> f64 {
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

/// `<|im_start|>user\n<|vision_start|> [image] <|vision_end|> text… <|im_end|>\n<|im_start|>assistant\n`,
/// with text ids folded into the vocabulary (random weights: only the shape matters).
pub fn prompt(cfg: &Config, n_image: usize, n_text: usize) -> Vec<u32> {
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
pub fn random_model(cfg: &Config) -> Qwen3Vl {
    random_model_in(cfg, DType::F32)
}

/// [`random_model`] with its weights drawn and held in `dtype` (bf16: the weights stay bf16 in
/// memory and the model computes in bf16, as `chat --bf16` holds a checkpoint).
pub fn random_model_in(cfg: &Config, dtype: DType) -> Qwen3Vl {
    let device = bench_device();
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, dtype, &device);
    Qwen3Vl::new(cfg, vb).expect("model builds");
    let weights: HashMap<String, Tensor> = varmap
        .data()
        .lock()
        .expect("var map lock")
        .iter()
        .map(|(k, v)| (k.clone(), v.as_tensor().detach()))
        .collect();
    drop(varmap);
    Qwen3Vl::new(cfg, VarBuilder::from_tensors(weights, dtype, &device)).expect("model builds")
}

/// Hands the memory the random draw freed back to the kernel (`keep_freed_memory` keeps it in
/// the heap otherwise: the drawn weights and the transposed copies a checkpoint's f32 weights
/// are held as were alive together) and resets the peak resident memory to the current one
/// (Linux `clear_refs` 5), so that the peak printed later is the run's, not the draw's.
pub fn reset_peak_rss() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: `malloc_trim` only releases free heap pages; it is safe to call at any time.
    unsafe {
        libc::malloc_trim(0);
    }
    // Best effort: without the file the peak includes the set-up.
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// Random pixel rows for a `w`×`h` image and its grid.
pub fn random_image(cfg: &Config, (w, h): (usize, usize)) -> (Tensor, GridThw) {
    let v = &cfg.vision_config;
    let grid = GridThw {
        t: 1,
        h: h / v.patch_size,
        w: w / v.patch_size,
    };
    let row = v.in_channels * v.temporal_patch_size * v.patch_size * v.patch_size;
    let pixels = Tensor::randn(0f32, 1.0, (grid.patches(), row), &bench_device()).unwrap();
    (pixels, grid)
}

/// A benchmark config: `tiny` (the committed golden checkpoint's), `mid`
/// (`tools/bench/qwen3vl-mid.json`) or `2b` (`tools/bench/qwen3vl-2b.json`: the shapes of
/// Qwen3-VL-2B, for the GPU check).
pub fn config(name: &str) -> Config {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path: PathBuf = match name {
        "tiny" => root.join("tests/fixtures/qwen3vl-tiny/model/config.json"),
        "mid" => root.join("../../tools/bench/qwen3vl-mid.json"),
        "2b" => root.join("../../tools/bench/qwen3vl-2b.json"),
        other => panic!("unknown benchmark config {other}; expected tiny, mid or 2b"),
    };
    Config::from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The device of the run: `FOCUSDRIVE_BENCH_DEVICE` (`cpu`, the default, or `cuda:N`, which
/// needs the `cuda` feature).
pub fn bench_device() -> Device {
    let name = std::env::var("FOCUSDRIVE_BENCH_DEVICE").unwrap_or_else(|_| "cpu".into());
    focusdrive_model::parse_device(&name)
        .unwrap_or_else(|e| panic!("FOCUSDRIVE_BENCH_DEVICE={name}: {e}"))
}

/// The thread count line every bench prints first.
pub fn print_threads() {
    println!(
        "threads: {} (RAYON_NUM_THREADS={})",
        candle_core::utils::get_num_threads(),
        std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "unset".into())
    );
}
