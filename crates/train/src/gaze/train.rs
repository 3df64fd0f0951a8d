//! The gaze training loop (App. A.2.1): AdamW with separate learning rates for the VLM and the
//! adapter, micro-batches with gradient accumulation and clipping, linear warm-up + cosine
//! decay, periodic evaluation with `focusdrive-metrics`, atomic checkpoints and exact resume.
//!
//! What it is: one sample per forward pass (the model takes unpadded sequences); a micro-batch
//! of `batch_size` samples and `grad_accum` micro-batches make one optimiser step, every
//! sample's loss scaled by `1 / (batch_size · grad_accum)` (the mean). On the CPU the samples
//! of a micro-batch run in parallel (rayon), so memory holds `batch_size` graphs at once. The epoch's order is a
//! shuffle seeded by `(seed, epoch)` and sample i's reference cell is drawn from
//! `(seed, epoch, i)`, so a resumed run continues bit for bit: the checkpoint stores the step,
//! the epoch and the position in it, the optimiser moments and every parameter.
//! What it is not: data parallel across devices.

use super::data::{list_frames, load_example, GazeFrame, GazeSource};
use super::eval::{evaluate, EvalReport};
use super::model::GazeModel;
use crate::adamw::{AdamW, AdamWConfig};
use crate::checkpoint::{
    latest_checkpoint, load_checkpoint, save_checkpoint, LogEntry, TrainState,
};
use crate::error::TrainError;
use crate::grads::{clip_grad_norm, Grads};
use crate::param::{all_params, Param};
use crate::schedule::CosineSchedule;
use candle_core::backprop::GradStore;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Settings of a gaze run (stored in every checkpoint's `state.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GazeTrainConfig {
    /// Passes over the training frames (paper: 3).
    pub epochs: u64,
    /// Stop after this many optimiser steps (`None`: the epochs decide).
    pub max_steps: Option<u64>,
    /// Samples per micro-batch.
    pub batch_size: usize,
    /// Micro-batches per optimiser step.
    pub grad_accum: usize,
    /// Learning rate of Qwen3-VL and the projector (paper: 1e-5).
    pub lr_vlm: f64,
    /// Learning rate of the gaze adapter (paper: 1e-4).
    pub lr_adapter: f64,
    /// AdamW weight decay (torch's default 0.01).
    pub weight_decay: f64,
    /// Warm-up as a fraction of all steps.
    pub warmup_ratio: f64,
    /// Global gradient-norm clip.
    pub max_grad_norm: f64,
    /// PaDT's robust cross-entropy at the reference target.
    pub robust_ce: bool,
    /// Seed of the shuffle, the reference draws and fresh parameters.
    pub seed: u64,
    /// Save a checkpoint every this many steps (and at the end).
    pub save_every: u64,
    /// Checkpoints kept.
    pub keep: usize,
    /// Evaluate every this many steps (0: only at the end).
    pub eval_every: u64,
    /// Frames of the evaluation split used by the periodic evaluation (0: all).
    pub eval_limit: usize,
}

impl Default for GazeTrainConfig {
    fn default() -> Self {
        Self {
            epochs: 3,
            max_steps: None,
            batch_size: 1,
            grad_accum: 1,
            lr_vlm: 1e-5,
            lr_adapter: 1e-4,
            weight_decay: 0.01,
            warmup_ratio: 0.05,
            max_grad_norm: 1.0,
            robust_ce: false,
            seed: 0,
            save_every: 500,
            keep: 2,
            eval_every: 0,
            eval_limit: 0,
        }
    }
}

/// What the loop reports after each optimiser step.
#[derive(Debug, Clone)]
pub struct StepReport<'a> {
    /// The log entry of the step.
    pub entry: &'a LogEntry,
    /// Total steps of the run.
    pub total_steps: u64,
    /// The evaluation run at this step, if any.
    pub eval: Option<&'a EvalReport>,
}

/// The outcome of a run.
#[derive(Debug, Clone)]
pub struct TrainSummary {
    /// Steps taken in total (a resumed run counts the earlier ones).
    pub steps: u64,
    /// Step the run resumed from (0 for a fresh run).
    pub resumed_from: u64,
    /// The exported model directory (`<out>/model`).
    pub model_dir: PathBuf,
    /// Final evaluation, when an evaluation split was given.
    pub eval: Option<EvalReport>,
    /// The log.
    pub history: Vec<LogEntry>,
}

/// The shuffled order of epoch `epoch`.
fn epoch_order(n: usize, seed: u64, epoch: u64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..n).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ epoch.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    order.shuffle(&mut rng);
    order
}

/// The stream that draws sample `index`'s reference in `epoch`.
fn sample_rng(seed: u64, epoch: u64, index: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(epoch << 32 | index as u64);
    rng
}

/// Trains the gaze model of `model_dir` on `train`, evaluating on `eval`, writing
/// checkpoints and the final model under `out`. A run whose `out` holds a checkpoint
/// resumes from its newest one (its settings, `cfg` and the model's
/// [`GazeModelConfig`](super::GazeModelConfig), must then be the same).
pub fn train_gaze(
    model: &GazeModel,
    model_dir: &Path,
    train: &GazeSource,
    eval: Option<&GazeSource>,
    cfg: &GazeTrainConfig,
    out: &Path,
    mut on_step: impl FnMut(&StepReport<'_>),
) -> Result<TrainSummary, TrainError> {
    validate(cfg)?;
    let frames = list_frames(train)?;
    let eval_frames: Option<Vec<GazeFrame>> = eval.map(list_frames).transpose()?;
    let per_step = cfg.batch_size * cfg.grad_accum;
    if frames.len() < per_step {
        return Err(TrainError::Data(format!(
            "{} training frames, fewer than one step's {per_step} (batch_size × grad_accum)",
            frames.len()
        )));
    }
    let steps_per_epoch = (frames.len() / per_step).max(1) as u64;
    let total_steps = cfg
        .max_steps
        .unwrap_or(steps_per_epoch * cfg.epochs)
        .min(steps_per_epoch * cfg.epochs);
    let schedule = CosineSchedule {
        warmup_steps: (cfg.warmup_ratio * total_steps as f64).ceil() as u64,
        total_steps,
    };
    let groups = model.param_groups(cfg.lr_vlm, cfg.lr_adapter, cfg.weight_decay);
    let mut opt = AdamW::new(groups, AdamWConfig::default())?;
    // The run's identity: the training settings and the model's FocusDrive settings.
    let config_json = serde_json::json!({ "train": cfg, "model": model.config });
    let mut state = TrainState::new(cfg.seed, schedule, config_json.clone());
    let mut resumed_from = 0;
    if let Some(dir) = latest_checkpoint(out)? {
        let groups = opt.groups().to_vec();
        state = load_checkpoint(&dir, &groups, &mut opt)?;
        if state.config != config_json {
            return Err(TrainError::Data(format!(
                "{}: the run was started with other settings ({}); use another --out or the same settings",
                dir.display(),
                state.config
            )));
        }
        resumed_from = state.step;
        tracing::info!(step = state.step, dir = %dir.display(), "resuming");
    }
    let params: Vec<Param> = all_params(opt.groups()).cloned().collect();
    let param_refs: Vec<&Param> = params.iter().collect();
    let frame = (model.config.frame[0], model.config.frame[1]);
    let gaze_size = (
        model.config.gaze_adapter.out_size[1],
        model.config.gaze_adapter.out_size[0],
    );
    let mut last_eval = None;
    let parallel = cfg.batch_size > 1 && model.focus.vlm().device().is_cpu();
    let mut order = epoch_order(frames.len(), cfg.seed, state.epoch);
    while state.step < total_steps {
        if state.cursor as usize + per_step > frames.len() {
            state.epoch += 1;
            state.cursor = 0;
            order = epoch_order(frames.len(), cfg.seed, state.epoch);
        }
        let mut grads = Grads::new();
        let mut sums: BTreeMap<String, f64> = BTreeMap::new();
        for _ in 0..cfg.grad_accum {
            let start = state.cursor as usize;
            let indices = &order[start..start + cfg.batch_size];
            let run = |&index: &usize| -> Result<(GradStore, [f64; 4]), TrainError> {
                let ex = load_example(&frames[index], train, frame, gaze_size)?;
                let mut rng = sample_rng(cfg.seed, state.epoch, index);
                let enc = model.encode(&ex, &mut rng, cfg.robust_ce)?;
                let terms = model.loss(&enc)?;
                let store = terms.total.backward()?;
                let total = terms.total.to_scalar::<f32>()? as f64;
                Ok((store, [total, terms.lm, terms.bce, terms.kl]))
            };
            // The samples of a micro-batch are independent: on the CPU they run side by
            // side; their gradients are summed in sample order, so the result does not
            // depend on the number of threads.
            let results: Vec<_> = if parallel {
                indices.par_iter().map(run).collect()
            } else {
                indices.iter().map(run).collect()
            };
            for result in results {
                let (store, values) = result?;
                grads.add(&store, &param_refs, 1.0 / per_step as f64)?;
                for (k, v) in ["loss", "lm", "bce", "kl"].into_iter().zip(values) {
                    *sums.entry(k.into()).or_default() += v / per_step as f64;
                }
            }
            state.cursor += cfg.batch_size as u64;
        }
        let grad_norm = clip_grad_norm(&mut grads, cfg.max_grad_norm)?;
        let factor = schedule.factor(state.step);
        opt.step(&grads, factor)?;
        state.step += 1;
        let loss = sums.remove("loss").unwrap_or(f64::NAN);
        let mut entry = LogEntry {
            step: state.step,
            epoch: state.epoch,
            loss,
            lr: cfg.lr_vlm * factor,
            grad_norm,
            extra: sums,
        };
        let due = cfg.eval_every > 0 && state.step % cfg.eval_every == 0;
        let eval_now = match (&eval_frames, eval) {
            (Some(ef), Some(src)) if due || state.step == total_steps => {
                let limit = if cfg.eval_limit == 0 || state.step == total_steps {
                    ef.len()
                } else {
                    cfg.eval_limit.min(ef.len())
                };
                let (report, _) =
                    evaluate(model, &ef[..limit], src, cfg.seed as u32, false, |_| {})?;
                if let Some(all) = report.rows.last() {
                    entry.extra.insert("eval_cc".into(), all.1.cc);
                    entry.extra.insert("eval_kld".into(), all.1.kld);
                }
                Some(report)
            }
            _ => None,
        };
        state.history.push(entry.clone());
        on_step(&StepReport {
            entry: &entry,
            total_steps,
            eval: eval_now.as_ref(),
        });
        if eval_now.is_some() {
            last_eval = eval_now;
        }
        if state.step % cfg.save_every == 0 || state.step == total_steps {
            let groups = opt.groups().to_vec();
            let dir = save_checkpoint(out, state.step, &groups, &opt, &state, cfg.keep)?;
            model.write_description(model_dir, &dir)?;
        }
    }
    let model_out = out.join("model");
    model.export(model_dir, &model_out)?;
    Ok(TrainSummary {
        steps: state.step,
        resumed_from,
        model_dir: model_out,
        eval: last_eval,
        history: state.history,
    })
}

fn validate(cfg: &GazeTrainConfig) -> Result<(), TrainError> {
    let bad = |field: &'static str, value: String, expected: &'static str| {
        Err(TrainError::InvalidSetting {
            field,
            value,
            expected,
        })
    };
    if cfg.batch_size == 0 {
        return bad("batch_size", "0".into(), "at least 1");
    }
    if cfg.grad_accum == 0 {
        return bad("grad_accum", "0".into(), "at least 1");
    }
    if cfg.epochs == 0 {
        return bad("epochs", "0".into(), "at least 1");
    }
    if cfg.save_every == 0 {
        return bad("save_every", "0".into(), "at least 1");
    }
    if !(0.0..1.0).contains(&cfg.warmup_ratio) {
        return bad("warmup_ratio", cfg.warmup_ratio.to_string(), "in [0, 1)");
    }
    if cfg.max_grad_norm.is_nan() || cfg.max_grad_norm <= 0.0 {
        return bad(
            "max_grad_norm",
            cfg.max_grad_norm.to_string(),
            "a positive number",
        );
    }
    Ok(())
}
