//! One gaze training step, dumped for a side-by-side check against PyTorch and timed.
//!
//! What it is: writes a fresh tiny Qwen3-VL (`DIR/model`) and a gaze model on it
//! (`DIR/gaze_model`: the default gaze heads at the given frame size, the projector's
//! LayerNorm weight set to 1 so that `P ≠ 0`), encodes the first training frame of a
//! W3DA-layout root, and writes the example, the Rust loss terms and a few gradient norms to
//! `DIR/step.safetensors` + `DIR/step.json`; then times `loss` + `backward` over N steps
//! (median wall and CPU time, ms). `tools/bench/gaze_step.py` recomputes the same step in
//! transformers and compares. With `--bf16` the model computes in bf16 over its f32 weights
//! (`FocusDriveModel::with_compute_dtype`; the dump is then that step's, to set beside the f32
//! one). What it is not: a training run (no optimiser step; every step sees the same weights).
//!
//! Run (from the repository root):
//! ```text
//! target/release/focusdrive world generate --scenes 10 --out /tmp/world
//! RAYON_NUM_THREADS=1 cargo run --release -p focusdrive-train --example gaze_step -- \
//!     --data /tmp/world/w3da --out /tmp/gaze-step [--frame 512x288] [--steps 10] [--seed 0] \
//!     [--bf16]
//! ```

use candle_core::{DType, Device, Tensor};
use focusdrive_data::w3da::QUESTION_TEMPLATE;
use focusdrive_model::gaze::GazeAdapterConfig;
use focusdrive_model::model::{ModelDescription, ModelLoadOptions};
use focusdrive_model::qwen3vl::{write_tiny_checkpoint, TinySpec};
use focusdrive_model::FocusDriveModel;
use focusdrive_train::gaze::{
    encode_example, list_frames, load_example, tokenizer_corpus, GazeSettings, GazeSource,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use std::collections::HashMap;
use std::path::PathBuf;

mod common;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// Parameters whose gradient norms are dumped (one per part of the model).
const GRAD_PARAMS: [&str; 8] = [
    "model.visual.patch_embed.proj.weight",
    "model.visual.merger.linear_fc2.weight",
    "model.language_model.embed_tokens.weight",
    "model.language_model.layers.0.self_attn.q_proj.weight",
    "model.language_model.layers.1.mlp.down_proj.weight",
    "vis_norm.weight",
    "vis_proj.0.weight",
    "gaze_adapter.input.weight",
];

struct Args {
    data: PathBuf,
    out: PathBuf,
    frame: [u32; 2],
    steps: usize,
    seed: u64,
    compute: DType,
}

const USAGE: &str =
    "usage: gaze_step --data W3DA_ROOT --out DIR [--frame WxH] [--steps N] [--seed S] [--bf16]";

fn parse_args() -> Result<Args, Error> {
    let mut it = std::env::args().skip(1);
    let (mut data, mut out) = (None, None);
    let (mut frame, mut steps, mut seed) = ([512, 288], 10, 0);
    let mut compute = DType::F32;
    while let Some(flag) = it.next() {
        if flag == "--bf16" {
            compute = DType::BF16;
            continue;
        }
        let value = it
            .next()
            .ok_or_else(|| format!("{flag}: missing value; {USAGE}"))?;
        match flag.as_str() {
            "--data" => data = Some(PathBuf::from(value)),
            "--out" => out = Some(PathBuf::from(value)),
            "--frame" => {
                frame = match value.split_once('x').map(|(w, h)| (w.parse(), h.parse())) {
                    Some((Ok(w), Ok(h))) if w >= 32 && h >= 32 => [w, h],
                    _ => {
                        return Err(format!(
                            "--frame: expected WxH, both ≥ 32 (e.g. 512x288), got `{value}`"
                        )
                        .into())
                    }
                }
            }
            "--steps" => steps = common::count(&flag, &value, 1)?,
            "--seed" => seed = common::seed(&value)?,
            _ => return Err(format!("unknown option `{flag}`; {USAGE}").into()),
        }
    }
    Ok(Args {
        data: data.ok_or(USAGE)?,
        out: out.ok_or(USAGE)?,
        frame,
        steps,
        seed,
        compute,
    })
}

fn main() -> Result<(), Error> {
    focusdrive_model::allocator::keep_freed_memory();
    focusdrive_model::threads::on_pool(run)
}

fn run() -> Result<(), Error> {
    let a = parse_args()?;
    let source = GazeSource {
        root: a.data.clone(),
        split: "training".into(),
        datasets: Vec::new(),
        template_start: QUESTION_TEMPLATE.into(),
    };
    let frames = list_frames(&source)?;
    let first = frames
        .first()
        .ok_or_else(|| format!("{}: no training frames", a.data.display()))?;
    // 1. A fresh tiny model and the gaze model on it (the run's own output directory).
    std::fs::create_dir_all(&a.out)?;
    let base = a.out.join("model");
    if base.exists() {
        std::fs::remove_dir_all(&base)?;
    }
    write_tiny_checkpoint(
        &base,
        &tokenizer_corpus(&source)?,
        &TinySpec::default(),
        a.seed,
    )?;
    let description = ModelDescription {
        gaze_adapter: Some(GazeAdapterConfig::default()),
        frame: Some(a.frame),
        ..ModelDescription::default()
    };
    let model = FocusDriveModel::load(
        &base,
        &ModelLoadOptions {
            description: Some(description),
            seed: a.seed,
            device: Device::Cpu,
        },
    )?;
    let params = model.params();
    let (_, ln) = params
        .iter()
        .find(|p| p.0 == "vis_norm.weight")
        .ok_or("the gaze model has no `vis_norm.weight`")?;
    ln.set(&ln.ones_like()?)?;
    model.export(&a.out.join("gaze_model"))?;
    let model = model.with_compute_dtype(a.compute)?;
    // 2. The first training frame, encoded.
    let [gh, gw] = GazeAdapterConfig::default().out_size;
    let ex = load_example(first, &source, Some((a.frame[0], a.frame[1])), (gw, gh))?;
    let enc = encode_example(&model, &ex, &mut ChaCha8Rng::seed_from_u64(a.seed), false)?;
    let settings = GazeSettings::default();
    // 3. Loss and gradients.
    let terms = settings.loss(&model, &enc)?;
    let grads = terms.total.backward()?;
    let mut grad_norms = serde_json::Map::new();
    for name in GRAD_PARAMS {
        let (_, var) = params
            .iter()
            .find(|p| p.0 == name)
            .ok_or_else(|| format!("no parameter `{name}`"))?;
        let g = grads
            .get(var)
            .ok_or_else(|| format!("`{name}` received no gradient"))?;
        let norm = g.sqr()?.sum_all()?.sqrt()?.to_scalar::<f32>()?;
        grad_norms.insert(name.into(), json!(norm));
    }
    // 4. Timing: loss + backward, N times.
    let steps = common::Steps::time(a.steps, || -> Result<_, Error> {
        let terms = settings.loss(&model, &enc)?;
        Ok(terms.total.backward()?)
    })?;
    let median = steps.wall_median();
    let threads = candle_core::utils::get_num_threads();
    println!(
        "rust: loss+backward {} ({:?} compute); lm {:.6} bce {:.6} kl {:.6} total {:.6}",
        steps.summary(),
        a.compute,
        terms.lm,
        terms.bce,
        terms.kl,
        terms.total.to_scalar::<f32>()?
    );
    // 5. The dump.
    let dev = Device::Cpu;
    let e = &enc.encoded;
    let ids: Vec<i64> = e.ids.iter().map(|&i| i as i64).collect();
    let tensors: HashMap<String, Tensor> = [
        ("ids", Tensor::from_slice(&ids, ids.len(), &dev)?),
        ("pixel_values", e.image.pixel_values.to_dtype(DType::F32)?),
        ("gaze", enc.gaze.to_dtype(DType::F32)?),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    candle_core::safetensors::save(&tensors, a.out.join("step.safetensors"))?;
    let step = json!({
        "frame": first.key,
        "ids": e.ids,
        "prompt_len": e.prompt_len,
        "t_star": enc.t_star,
        "grid": [e.image.grid.t, e.image.grid.h, e.image.grid.w],
        "cells": [e.image.cells.rows, e.image.cells.cols],
        "reference": enc.reference,
        "vrt_base": model.codec.vrt_base(),
        "target_positions": e.targets.targets.iter().map(|t| t.position).collect::<Vec<_>>(),
        "target_ids": e.targets.targets.iter().map(|t| t.id).collect::<Vec<_>>(),
        "gaze_weight": settings.gaze_weight,
        "kl_weight": settings.kl_weight,
        "loss": {
            "lm": terms.lm,
            "bce": terms.bce,
            "kl": terms.kl,
            "total": terms.total.to_scalar::<f32>()?,
        },
        "grad_norms": grad_norms,
        "threads": threads,
        "compute_dtype": format!("{:?}", a.compute),
        "step_ms": steps.wall,
        "step_cpu_ms": steps.cpu,
        "median_ms": median,
    });
    let path = a.out.join("step.json");
    std::fs::write(&path, serde_json::to_string_pretty(&step)?)?;
    println!("wrote {} and step.safetensors", path.display());
    Ok(())
}
