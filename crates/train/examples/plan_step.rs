//! One planning SFT step and one GRPO step of the demo's planner, dumped for a side-by-side
//! check against PyTorch and timed.
//!
//! What it is: writes a fresh Qwen3-VL (`DIR/model`) of the demo's tiny shape
//! (`TinySpec::default()`; `--config tiny`, the default) or of the mid shape (`--config mid`:
//! the text and vision sizes of `tools/bench/qwen3vl-mid.json` — text 512 × 8 layers,
//! vocabulary 151 936, vision 256 × 8 — over the tiny checkpoint's tokenizer and token ids,
//! weights drawn as the tiny ones are; `--config FILE` takes them from another Qwen3-VL
//! `config.json`), makes it a FocusDrive planner at the demo's planner frame (256×144) with the
//! projector's LayerNorm weight set to 1 (so that `P ≠ 0`) and exports it (`DIR/plan_model`);
//! loads that twice — the policy and the frozen reference — and times over N steps (median
//! wall and CPU time, ms):
//! - `sft`: one sample's completion loss (`completion_losses`) + backward, as a demo SFT step
//!   (batch 1);
//! - `grpo`: per scene, the policy's log-probabilities of a group of G completions (with the
//!   graph), the frozen reference's (without), the GRPO loss (`group_loss`) and its backward;
//!   the scenes of a step run through `StepContext::one_by_one` (in parallel threads when
//!   there are several, as the demo's GRPO steps of 2 scenes of a group of 8 do; the gradients'
//!   sum over the scenes, which the training loop adds, is not timed). The completions are the
//!   scenes' SFT target completions (a trained planner's length), row `r` cut by `r` tokens so
//!   that rows differ; the advantages alternate +1, −1.
//!
//! Before timing it writes `DIR/step.json` + `DIR/step.safetensors`: the scenes' prompts,
//! completions, grids and pixel values, the settings, both steps' losses and a few gradient
//! norms, and the timings; `tools/bench/plan_step.py` recomputes the same steps in transformers,
//! compares and times them. What it is not: a training run (no sampling, no reward, no
//! optimiser step: every step sees the same weights).
//!
//! Run (from the repository root):
//! ```text
//! target/release/focusdrive world generate --scenes 10 --out WORLD
//! RAYON_NUM_THREADS=1 cargo run --release -p focusdrive-train --example plan_step -- \
//!     --data WORLD --out DIR [--config tiny|mid|FILE] [--steps 10] [--group 8] [--scenes 2] \
//!     [--seed 0]
//! ```

use candle_core::backprop::GradStore;
use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use focusdrive_format::Variant;
use focusdrive_model::model::{ModelDescription, ModelLoadOptions};
use focusdrive_model::padt::PadtConfig;
use focusdrive_model::qwen3vl::{
    reinit_seeded, write_tiny_checkpoint, Config, Qwen3Vl, TinySpec, TINY_ORIGIN_FILE,
};
use focusdrive_model::FocusDriveModel;
use focusdrive_train::dist::Solo;
use focusdrive_train::plan::encode::tokenizer_corpus;
use focusdrive_train::plan::grpo::{group_logprobs, group_loss};
use focusdrive_train::plan::{LmKind, LmSettings, PlanSet, PlanTask};
use focusdrive_train::runs::write_atomic;
use focusdrive_train::{Contribution, Item, MicroBatch, StepContext};
use serde_json::{json, Value};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

mod common;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// The demo's planner frame (`Recipe::demo`'s `plan.frame`).
const FRAME: [u32; 2] = [256, 144];
/// GRPO's sampling temperature (`GrpoSettings::default`).
const TEMPERATURE: f64 = 1.0;
/// GRPO's KL weight (`GrpoSettings::default`).
const BETA: f64 = 0.04;
/// The tiny checkpoint's weight initialisation (`initializer_range`).
const INIT_STD: f64 = 0.02;

/// Parameters whose gradient norms are dumped (one per part of the model).
const GRAD_PARAMS: [&str; 8] = [
    "model.visual.patch_embed.proj.weight",
    "model.visual.merger.linear_fc2.weight",
    "model.language_model.embed_tokens.weight",
    "model.language_model.layers.0.self_attn.q_proj.weight",
    "model.language_model.layers.1.mlp.down_proj.weight",
    "model.language_model.norm.weight",
    "vis_norm.weight",
    "vis_proj.0.weight",
];

/// The model's shape.
enum Shape {
    /// The demo's `TinySpec::default()`.
    Tiny,
    /// The text and vision sizes of a Qwen3-VL `config.json` over the tiny checkpoint.
    Sizes { name: String, file: PathBuf },
}

struct Args {
    data: PathBuf,
    out: PathBuf,
    shape: Shape,
    steps: usize,
    group: usize,
    scenes: usize,
    seed: u64,
}

const USAGE: &str = "usage: plan_step --data WORLD_ROOT --out DIR [--config tiny|mid|FILE] \
                     [--steps N] [--group G] [--scenes S] [--seed SEED]";

fn parse_args() -> Result<Args, Error> {
    let mut it = std::env::args().skip(1);
    let (mut data, mut out) = (None, None);
    let (mut steps, mut group, mut scenes, mut seed) = (10, 8, 2, 0);
    let mut shape = Shape::Tiny;
    while let Some(flag) = it.next() {
        let value = it
            .next()
            .ok_or_else(|| format!("{flag}: missing value; {USAGE}"))?;
        let count = |min: usize| common::count(&flag, &value, min);
        match flag.as_str() {
            "--data" => data = Some(PathBuf::from(&value)),
            "--out" => out = Some(PathBuf::from(&value)),
            "--config" => {
                shape = match value.as_str() {
                    "tiny" => Shape::Tiny,
                    "mid" => Shape::Sizes {
                        name: "mid".into(),
                        file: Path::new(env!("CARGO_MANIFEST_DIR"))
                            .join("../../tools/bench/qwen3vl-mid.json"),
                    },
                    file => Shape::Sizes {
                        name: file.into(),
                        file: PathBuf::from(file),
                    },
                }
            }
            "--steps" => steps = count(1)?,
            "--group" => group = count(2)?,
            "--scenes" => scenes = count(1)?,
            "--seed" => seed = common::seed(&value)?,
            _ => return Err(format!("unknown option `{flag}`; {USAGE}").into()),
        }
    }
    if let Shape::Sizes { file, .. } = &shape {
        if !file.is_file() {
            return Err(format!("--config: {} is not a file", file.display()).into());
        }
    }
    Ok(Args {
        data: data.ok_or(USAGE)?,
        out: out.ok_or(USAGE)?,
        shape,
        steps,
        group,
        scenes,
        seed,
    })
}

fn read_json(path: &Path) -> Result<Value, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?)
}

/// Gives the tiny checkpoint in `dir` the text and vision sizes of the Qwen3-VL config `file`
/// (every key of its `text_config` and `vision_config`; the tokenizer, token ids and processor
/// stay the tiny ones) and fresh weights drawn from `seed` as the tiny ones are.
fn resize(dir: &Path, file: &Path, seed: u64) -> Result<(), Error> {
    let config_path = dir.join("config.json");
    let mut config = read_json(&config_path)?;
    let sizes = read_json(file)?;
    for part in ["text_config", "vision_config"] {
        let from = sizes
            .get(part)
            .and_then(Value::as_object)
            .ok_or_else(|| format!("{}: no `{part}` object", file.display()))?;
        let to = config
            .get_mut(part)
            .and_then(Value::as_object_mut)
            .ok_or_else(|| format!("{}: no `{part}` object", config_path.display()))?;
        for (k, v) in from {
            to.insert(k.clone(), v.clone());
        }
    }
    write_atomic(
        &config_path,
        serde_json::to_string_pretty(&config)?.as_bytes(),
    )?;
    let cfg = Config::from_file(&config_path)?;
    let varmap = VarMap::new();
    Qwen3Vl::new(
        &cfg,
        VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu),
    )?;
    reinit_seeded(&varmap, seed, INIT_STD, |_| true, |_, _| None)?;
    let weights = dir.join("model.safetensors");
    let tmp = dir.join("model.partial.safetensors");
    varmap.save(&tmp)?;
    std::fs::rename(&tmp, &weights).map_err(|e| format!("{}: {e}", weights.display()))?;
    // The recorded origin is the tiny spec's, which these weights no longer are.
    std::fs::remove_file(dir.join(TINY_ORIGIN_FILE))?;
    Ok(())
}

fn load(dir: &Path, seed: u64) -> Result<FocusDriveModel, Error> {
    let description = ModelDescription {
        padt: PadtConfig {
            variant: Variant::FocusDrive,
            ..PadtConfig::default()
        },
        frame: Some(FRAME),
        ..ModelDescription::default()
    };
    Ok(FocusDriveModel::load(
        dir,
        &ModelLoadOptions {
            description: Some(description),
            seed,
            device: Device::Cpu,
        },
    )?)
}

/// The variable `name` of `params`.
fn param<'a>(params: &'a [(String, Var)], name: &str) -> Result<&'a Var, Error> {
    Ok(&params
        .iter()
        .find(|p| p.0 == name)
        .ok_or_else(|| format!("the planner has no parameter `{name}`"))?
        .1)
}

/// The norms of the gradients of [`GRAD_PARAMS`], summed over `stores`.
fn grad_norms(
    params: &[(String, Var)],
    stores: &[&GradStore],
) -> Result<serde_json::Map<String, Value>, Error> {
    let mut norms = serde_json::Map::new();
    for name in GRAD_PARAMS {
        let var = param(params, name)?;
        let mut sum: Option<Tensor> = None;
        for g in stores.iter().filter_map(|s| s.get(var)) {
            sum = Some(match sum {
                Some(s) => (s + g)?,
                None => g.clone(),
            });
        }
        let g = sum.ok_or_else(|| format!("`{name}` received no gradient"))?;
        let norm = g.sqr()?.sum_all()?.sqrt()?.to_scalar::<f32>()?;
        norms.insert(name.into(), json!(norm));
    }
    Ok(norms)
}

fn main() -> Result<(), Error> {
    focusdrive_model::allocator::keep_freed_memory();
    focusdrive_model::threads::on_pool(run)
}

fn run() -> Result<(), Error> {
    let a = parse_args()?;
    let set = PlanSet::read(&a.data, "navtrain")?;
    if set.len() < a.scenes {
        return Err(format!(
            "{}: navtrain has {} scenes, --scenes asks for {}",
            a.data.display(),
            set.len(),
            a.scenes
        )
        .into());
    }
    // 1. A fresh Qwen3-VL of the asked shape, the planner on it (the run's own output directory).
    std::fs::create_dir_all(&a.out)?;
    let (base, exported) = (a.out.join("model"), a.out.join("plan_model"));
    for dir in [&base, &exported] {
        if dir.exists() {
            std::fs::remove_dir_all(dir)?;
        }
    }
    let corpus = tokenizer_corpus(&set.split.samples)?;
    write_tiny_checkpoint(&base, &corpus, &TinySpec::default(), a.seed)?;
    let config_name = match &a.shape {
        Shape::Tiny => "tiny".to_string(),
        Shape::Sizes { name, file } => {
            resize(&base, file, a.seed)?;
            name.clone()
        }
    };
    let fresh = load(&base, a.seed)?;
    let params = fresh.params();
    let ln = param(&params, "vis_norm.weight")?;
    ln.set(&ln.ones_like()?)?;
    fresh.export(&exported)?;
    drop((params, fresh));
    let policy = load(&exported, a.seed)?;
    let reference = load(&exported, a.seed)?;
    let params = policy.params();
    let task = PlanTask::new(&policy, LmKind::Sft, LmSettings::default(), set, None)?;
    let set = PlanSet::read(&a.data, "navtrain")?;
    let encoded = (0..a.scenes)
        .map(|i| {
            task.encode(&policy, &set, i)?
                .ok_or_else(|| format!("sample {i} has no SFT encoding").into())
        })
        .collect::<Result<Vec<_>, Error>>()?;

    // 2. SFT: one sample's completion loss and backward.
    // Each step returns its gradients, dropped after its timing (as the training loop keeps them).
    let sft_step = || -> Result<(f32, GradStore), Error> {
        let loss = policy.completion_losses(&[&encoded[0]])?.1.remove(0);
        let grads = loss.backward()?;
        Ok((loss.to_scalar::<f32>()?, grads))
    };
    let (sft_loss, sft_grads) = sft_step()?;
    let sft_norms = grad_norms(&params, &[&sft_grads])?;
    drop(sft_grads);

    // 3. GRPO: per scene a group's policy and reference log-probabilities, loss and backward.
    let groups: Vec<Vec<Vec<u32>>> = encoded
        .iter()
        .map(|e| {
            let c = e.completion();
            (0..a.group)
                .map(|r| c[..c.len() - r.min(c.len() - 1)].to_vec())
                .collect()
        })
        .collect();
    let advantages: Vec<f64> = (0..a.group)
        .map(|r| if r % 2 == 0 { 1.0 } else { -1.0 })
        .collect();
    let ctx = StepContext {
        model: &policy,
        comm: &Solo,
        padded_batches: false,
        parallel: a.scenes > 1,
    };
    let items: Vec<Item> = (0..a.scenes)
        .map(|index| Item {
            index,
            epoch: 0,
            step: 0,
            seed: a.seed,
        })
        .collect();
    let grpo_step = || -> Result<(f32, MicroBatch), Error> {
        let batch = ctx.one_by_one(&items, |item| {
            let e = &encoded[item.index];
            let prompt = &e.ids[..e.prompt_len];
            let rows = &groups[item.index];
            let lp = group_logprobs(&policy, prompt, &e.image, rows, TEMPERATURE, true)?;
            let lr = group_logprobs(&reference, prompt, &e.image, rows, TEMPERATURE, false)?;
            let tokens = rows.iter().map(Vec::len).sum();
            let (loss, _) = group_loss(&lp, &lr, &advantages, BETA, a.group, tokens)?;
            Ok(Contribution {
                loss: Some(loss),
                logged: Vec::new(),
            })
        })?;
        let mut total = 0.0;
        for part in &batch.parts {
            total += part
                .loss
                .as_ref()
                .ok_or("a GRPO part without a loss")?
                .value;
        }
        Ok((total as f32, batch))
    };
    let (grpo_loss, batch) = grpo_step()?;
    let scene_losses: Vec<f64> = batch
        .parts
        .iter()
        .filter_map(|p| p.loss.as_ref().map(|l| l.value))
        .collect();
    let stores: Vec<&GradStore> = batch
        .parts
        .iter()
        .filter_map(|p| p.loss.as_ref().map(|l| &l.grads))
        .collect();
    let grpo_norms = grad_norms(&params, &stores)?;
    drop(batch);
    // The first scene's per-row log-probability sums, policy and reference.
    let e = &encoded[0];
    let row_sums = |m: &FocusDriveModel| -> Result<Vec<f32>, Error> {
        group_logprobs(
            m,
            &e.ids[..e.prompt_len],
            &e.image,
            &groups[0],
            TEMPERATURE,
            false,
        )?
        .iter()
        .map(|t| Ok(t.sum_all()?.to_scalar::<f32>()?))
        .collect()
    };
    let (logp_sums, ref_logp_sums) = (row_sums(&policy)?, row_sums(&reference)?);

    // 4. The dump (before the timing, so that an agreement check needs no timing run).
    let mut tensors: HashMap<String, Tensor> = HashMap::new();
    let mut scenes = Vec::new();
    for (i, e) in encoded.iter().enumerate() {
        tensors.insert(
            format!("pixel_values.{i}"),
            e.image.pixel_values.to_dtype(DType::F32)?,
        );
        scenes.push(json!({
            "prompt": &e.ids[..e.prompt_len],
            "completion": e.completion(),
            "grid": [e.image.grid.t, e.image.grid.h, e.image.grid.w],
            "target_positions": e.targets.targets.iter().map(|t| t.position).collect::<Vec<_>>(),
            "target_ids": e.targets.targets.iter().map(|t| t.id).collect::<Vec<_>>(),
            "robust_targets": e.targets.targets.iter().filter(|t| !t.object_patches.is_empty()).count(),
            "rows": &groups[i],
        }));
    }
    let tensor_tmp = a.out.join("step.partial.safetensors");
    candle_core::safetensors::save(&tensors, &tensor_tmp)?;
    std::fs::rename(&tensor_tmp, a.out.join("step.safetensors"))?;
    let mut step = json!({
        "config": config_name,
        "vrt_base": policy.codec.vrt_base(),
        "temperature": TEMPERATURE,
        "beta": BETA,
        "group": a.group,
        "advantages": advantages,
        "scenes": scenes,
        "sft": {"loss": sft_loss, "grad_norms": sft_norms},
        "grpo": {
            "loss": grpo_loss,
            "scene_losses": scene_losses,
            "logp_sums": logp_sums,
            "ref_logp_sums": ref_logp_sums,
            "grad_norms": grpo_norms,
        },
        "threads": candle_core::utils::get_num_threads(),
    });
    let json_path = a.out.join("step.json");
    write_atomic(&json_path, serde_json::to_string_pretty(&step)?.as_bytes())?;

    // 5. Timing.
    let sft = common::Steps::time(a.steps, sft_step)?;
    println!(
        "rust sft: {}; {} ids, {} targets, loss {sft_loss:.6}",
        sft.summary(),
        encoded[0].ids.len(),
        encoded[0].targets.targets.len()
    );
    let grpo = common::Steps::time(a.steps, grpo_step)?;
    println!(
        "rust grpo: {}; {} scenes × group {}, {} completion tokens in the first group, \
         loss {grpo_loss:.6}",
        grpo.summary(),
        a.scenes,
        a.group,
        groups[0].iter().map(Vec::len).sum::<usize>()
    );
    for (name, t) in [("sft", &sft), ("grpo", &grpo)] {
        step[name]["step_ms"] = json!(t.wall);
        step[name]["step_cpu_ms"] = json!(t.cpu);
        step[name]["median_ms"] = json!(t.wall_median());
        step[name]["median_cpu_ms"] = json!(t.cpu_median());
    }
    write_atomic(&json_path, serde_json::to_string_pretty(&step)?.as_bytes())?;
    println!("wrote {} and step.safetensors", json_path.display());
    Ok(())
}
