//! One planning SFT step and one GRPO step of the demo's planner shape, timed.
//!
//! What it is: writes a fresh tiny Qwen3-VL (`DIR/model`, the demo's `TinySpec::default()`),
//! loads it as a FocusDrive planner at the demo's planner frame (256×144), and times over N
//! steps (median wall and CPU time, ms):
//! - `sft`: one sample's completion loss (`completion_losses`) + backward, as a demo SFT step
//!   (batch 1);
//! - `grpo`: per scene, the policy's log-probabilities of a group of G completions (with the
//!   graph), the frozen reference's (without), the GRPO loss (`group_loss`) and its backward;
//!   the scenes of a step run through `StepContext::one_by_one` (in parallel threads when
//!   there are several, as the demo's GRPO steps of 2 scenes of a group of 8 do; the gradients'
//!   sum over the scenes, which the training loop adds, is not timed). The completions are the
//!   scenes' SFT target completions (a trained planner's length), row `r` cut by `r` tokens so
//!   that rows differ.
//!
//! What it is not: a training run (no sampling, no reward, no optimiser step: every step sees
//! the same weights) and not a check against another implementation.
//!
//! Run (from the repository root):
//! ```text
//! target/release/focusdrive world generate --scenes 10 --out WORLD
//! RAYON_NUM_THREADS=1 cargo run --release -p focusdrive-train --example plan_step -- \
//!     --data WORLD --out DIR [--steps 10] [--group 8] [--scenes 2] [--seed 0]
//! ```

use candle_core::backprop::GradStore;
use candle_core::Device;
use focusdrive_format::Variant;
use focusdrive_model::model::{ModelDescription, ModelLoadOptions};
use focusdrive_model::padt::PadtConfig;
use focusdrive_model::qwen3vl::{write_tiny_checkpoint, TinySpec};
use focusdrive_model::FocusDriveModel;
use focusdrive_train::dist::Solo;
use focusdrive_train::plan::encode::tokenizer_corpus;
use focusdrive_train::plan::grpo::{group_logprobs, group_loss};
use focusdrive_train::plan::{LmKind, LmSettings, PlanSet, PlanTask};
use focusdrive_train::{Contribution, Item, MicroBatch, StepContext};
use std::path::{Path, PathBuf};

mod common;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// The demo's planner frame (`Recipe::demo`'s `plan.frame`).
const FRAME: [u32; 2] = [256, 144];
/// GRPO's sampling temperature (`GrpoSettings::default`).
const TEMPERATURE: f64 = 1.0;
/// GRPO's KL weight (`GrpoSettings::default`).
const BETA: f64 = 0.04;

struct Args {
    data: PathBuf,
    out: PathBuf,
    steps: usize,
    group: usize,
    scenes: usize,
    seed: u64,
}

const USAGE: &str = "usage: plan_step --data WORLD_ROOT --out DIR [--steps N] [--group G] \
                     [--scenes S] [--seed SEED]";

fn parse_args() -> Result<Args, Error> {
    let mut it = std::env::args().skip(1);
    let (mut data, mut out) = (None, None);
    let (mut steps, mut group, mut scenes, mut seed) = (10, 8, 2, 0);
    while let Some(flag) = it.next() {
        let value = it
            .next()
            .ok_or_else(|| format!("{flag}: missing value; {USAGE}"))?;
        let count = |min: usize| common::count(&flag, &value, min);
        match flag.as_str() {
            "--data" => data = Some(PathBuf::from(&value)),
            "--out" => out = Some(PathBuf::from(&value)),
            "--steps" => steps = count(1)?,
            "--group" => group = count(2)?,
            "--scenes" => scenes = count(1)?,
            "--seed" => seed = common::seed(&value)?,
            _ => return Err(format!("unknown option `{flag}`; {USAGE}").into()),
        }
    }
    Ok(Args {
        data: data.ok_or(USAGE)?,
        out: out.ok_or(USAGE)?,
        steps,
        group,
        scenes,
        seed,
    })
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
    std::fs::create_dir_all(&a.out)?;
    let base = a.out.join("model");
    if base.exists() {
        std::fs::remove_dir_all(&base)?;
    }
    let corpus = tokenizer_corpus(&set.split.samples)?;
    write_tiny_checkpoint(&base, &corpus, &TinySpec::default(), a.seed)?;
    let policy = load(&base, a.seed)?;
    let reference = load(&base, a.seed)?;
    let task = PlanTask::new(&policy, LmKind::Sft, LmSettings::default(), set, None)?;
    let set = PlanSet::read(&a.data, "navtrain")?;
    let encoded = (0..a.scenes)
        .map(|i| {
            task.encode(&policy, &set, i)?
                .ok_or_else(|| format!("sample {i} has no SFT encoding").into())
        })
        .collect::<Result<Vec<_>, Error>>()?;

    // SFT: one sample's completion loss and backward.
    // Each step returns its gradients, dropped after its timing (as the training loop keeps them).
    let sft_step = || -> Result<(f32, GradStore), Error> {
        let loss = policy.completion_losses(&[&encoded[0]])?.1.remove(0);
        let grads = loss.backward()?;
        Ok((loss.to_scalar::<f32>()?, grads))
    };
    let sft_loss = sft_step()?.0;
    let sft = common::Steps::time(a.steps, sft_step)?;
    println!(
        "rust sft: {}; {} ids, {} targets, loss {sft_loss:.6}",
        sft.summary(),
        encoded[0].ids.len(),
        encoded[0].targets.targets.len()
    );

    // GRPO: per scene a group's policy and reference log-probabilities, loss and backward.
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
    let grpo_loss = grpo_step()?.0;
    let grpo = common::Steps::time(a.steps, grpo_step)?;
    println!(
        "rust grpo: {}; {} scenes × group {}, {} completion tokens in the first group, \
         loss {grpo_loss:.6}",
        grpo.summary(),
        a.scenes,
        a.group,
        groups[0].iter().map(Vec::len).sum::<usize>()
    );
    Ok(())
}
