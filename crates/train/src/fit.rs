//! The one training loop of FocusDrive, over tasks: gaze, reference warm-up, planning SFT, GRPO.
//!
//! What it is: the Hugging Face Trainer's outer loop as the paper's runs used it (App. A.2.1,
//! A.3.3) — a seeded shuffle per epoch, micro-batches of `batch_size` items and `grad_accum`
//! micro-batches per optimiser step (every item's gradient scaled by `1/(batch_size ·
//! grad_accum)`, the mean), global-norm clipping, AdamW with the task's parameter groups, a
//! linear warm-up (a ratio of all steps or a step count) and a cosine / linear / constant decay,
//! periodic evaluation, atomic checkpoints and exact resume. A [`Task`] says what an item is
//! and what a micro-batch of items contributes to the loss ([`Task::micro_batch`], its one
//! loss entry point); the loop does the rest.
//!
//! Reproducibility: the epoch's order is a shuffle seeded by `(seed, epoch)`; an item's own
//! random draws come from [`Item::rng`] (`(seed, epoch, index)`) or streams the task derives
//! from the item's fields, so a resumed run continues bit for bit — a checkpoint stores the
//! step, the epoch and the position in it, the optimiser moments and every parameter. On the
//! CPU the items of a micro-batch run in parallel (rayon, [`StepContext::one_by_one`]) and
//! their gradients are summed in item order, so the result does not depend on the number of
//! threads. With [`RunConfig::padded_batches`] a micro-batch is one right-padded forward and
//! one backward instead (what a GPU wants; the same step within float rounding), for the tasks
//! that have that form (warm-up, SFT, gaze).
//!
//! Identity: before any work the run's identity — the task's name and settings, the
//! identity of its data ([`crate::identity`]), the base model directory's, the model's heads
//! (`focusdrive.json`, which a run may set other than the directory's) and the run settings
//! that change the result (not `save_every`, `keep`, `eval_every`, `eval_limit`) — is written to
//! `OUT/run.json`; a later run in the same `OUT` (resumed or not) must have the same identity,
//! and a refusal names the field that differs (`old → new`), or for data and model files each
//! file added, removed or changed ([`TrainError::DataChanged`]).
//!
//! Logged values: each item logs named values for its step's `log.jsonl` line, each a
//! [`Logged::Mean`] (the step logs the mean over its items) or a [`Logged::Pooled`] ratio (the
//! step logs the sum of the items' numerators over the sum of their denominators, null when
//! that is 0 — a mean over rows of groups of different sizes, or of which some have none).
//! Skipped items: a task may return no loss for an item (GRPO's groups whose rewards do not
//! vary); it then counts as a zero contribution to the step's mean. A step whose items are all
//! skipped takes no optimiser update (parameters, moments and AdamW's step count unchanged) but
//! counts as a step of the run (the schedule advances; the log says `skipped_update = 1`).
//! Non-finite steps: a step whose loss (over the items that had one) or gradient norm is NaN or
//! infinite stops the run with [`TrainError::NonFiniteStep`] naming the task and the step,
//! before its update, log line or checkpoint, so the newest checkpoint stays the last good state.
//! Data parallel: [`fit_distributed`] runs the same loop on every rank of a [`Collective`]
//! group (its doc); [`fit`] is the one-process run.
//! What it is not: model or pipeline parallel.

use crate::adamw::{AdamW, AdamWConfig};
use crate::checkpoint::{
    latest_checkpoint, load_checkpoint, save_checkpoint, LogEntry, TrainState,
};
use crate::dist::{all_gather_json, all_reduce_buckets, broadcast_buckets, Collective, Solo};
use crate::error::{Result, TrainError};
use crate::grads::{clip_grad_norm, Grads};
use crate::identity::{data_change, dir_identity, first_difference};
use crate::param::{all_params, Param, ParamGroup};
use crate::schedule::{Decay, Schedule};
use candle_core::backprop::GradStore;
use candle_core::Tensor;
use focusdrive_model::FocusDriveModel;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The file in `OUT` that records a run's identity.
pub const RUN_FILE: &str = "run.json";

/// The file in `OUT` with one JSON line per optimiser step (rewritten from the checkpoint's
/// history on resume, so it always matches the run's state).
pub const LOG_FILE: &str = "log.jsonl";

fn log_line(entry: &LogEntry) -> String {
    serde_json::to_string(entry).unwrap_or_default() + "\n"
}

/// Rewrites `OUT/log.jsonl` from `history` (temp + rename).
fn rewrite_log(out: &Path, history: &[LogEntry]) -> Result<()> {
    let path = out.join(LOG_FILE);
    let tmp = out.join(format!(".{LOG_FILE}.tmp"));
    let text: String = history.iter().map(log_line).collect();
    std::fs::write(&tmp, text).map_err(|e| TrainError::io(&tmp, e))?;
    std::fs::rename(&tmp, &path).map_err(|e| TrainError::io(&path, e))
}

/// Appends one entry to `OUT/log.jsonl`.
fn append_log(out: &Path, entry: &LogEntry) -> Result<()> {
    use std::io::Write as _;
    let path = out.join(LOG_FILE);
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .and_then(|mut f| f.write_all(log_line(entry).as_bytes()))
        .map_err(|e| TrainError::io(&path, e))
}

/// Learning-rate warm-up.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Warmup {
    /// A fraction of all steps, rounded up (the Trainer's `warmup_ratio`).
    Ratio(f64),
    /// A number of steps (the Trainer's `warmup_steps`; planning SFT uses 100).
    Steps(u64),
}

/// The largest [`RunConfig::batch_size`]: items a micro-batch holds (and pads into one forward)
/// at once.
pub const MAX_BATCH_SIZE: usize = 1024;

/// The largest [`RunConfig::grad_accum`]: micro-batches per optimiser step.
pub const MAX_GRAD_ACCUM: usize = 65_536;

/// The settings of a run that change its result (stored in `run.json` and every checkpoint).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Passes over the items (`None`: the step count decides).
    pub epochs: Option<u64>,
    /// Optimiser steps (`None`: the epochs decide; with both, the smaller).
    pub steps: Option<u64>,
    /// Items per micro-batch.
    pub batch_size: usize,
    /// Micro-batches per optimiser step.
    pub grad_accum: usize,
    /// Learning-rate warm-up.
    pub warmup: Warmup,
    /// Decay after the warm-up.
    pub decay: Decay,
    /// Global gradient-norm clip.
    pub max_grad_norm: f64,
    /// Seed of the shuffle and of every item's draws.
    pub seed: u64,
    /// Run a micro-batch's items as one right-padded forward (the paper's micro-batch of 2 per
    /// GPU) where the task has that form (warm-up, SFT, gaze), instead of one forward
    /// per item (on the CPU in parallel threads, bit-identical whatever their number). The same
    /// step within float rounding; recorded in `run.json` only when on, so runs without it keep
    /// their identity.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub padded_batches: bool,
}

impl Default for RunConfig {
    /// The Trainer's defaults: 3 epochs, batch 1, no warm-up, cosine decay, clip 1.
    fn default() -> Self {
        Self {
            epochs: Some(3),
            steps: None,
            batch_size: 1,
            grad_accum: 1,
            warmup: Warmup::Ratio(0.0),
            decay: Decay::Cosine,
            max_grad_norm: 1.0,
            seed: 0,
            padded_batches: false,
        }
    }
}

impl RunConfig {
    /// Checks every setting, naming the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &'static str, value: String, expected: &'static str| {
            Err(TrainError::InvalidSetting {
                field,
                value,
                expected,
            })
        };
        if self.batch_size == 0 {
            return bad("batch_size", "0".into(), "at least 1");
        }
        if self.grad_accum == 0 {
            return bad("grad_accum", "0".into(), "at least 1");
        }
        let too_large = |field: &'static str, value: usize, max: usize| {
            Err(TrainError::TooLarge {
                field,
                value: value.to_string(),
                max: max as u64,
            })
        };
        if self.batch_size > MAX_BATCH_SIZE {
            return too_large("batch_size", self.batch_size, MAX_BATCH_SIZE);
        }
        if self.grad_accum > MAX_GRAD_ACCUM {
            return too_large("grad_accum", self.grad_accum, MAX_GRAD_ACCUM);
        }
        match (self.epochs, self.steps) {
            (None, None) => return bad("epochs", "none".into(), "epochs or steps must be given"),
            (Some(0), _) => return bad("epochs", "0".into(), "at least 1"),
            (_, Some(0)) => return bad("steps", "0".into(), "at least 1"),
            _ => {}
        }
        match self.warmup {
            Warmup::Ratio(r) if !(0.0..1.0).contains(&r) => {
                return bad("warmup_ratio", r.to_string(), "in [0, 1)")
            }
            _ => {}
        }
        if !(self.max_grad_norm.is_finite() && self.max_grad_norm > 0.0) {
            return bad(
                "max_grad_norm",
                self.max_grad_norm.to_string(),
                "a finite number > 0",
            );
        }
        Ok(())
    }

    /// Items per optimiser step (saturating; [`RunConfig::validate`] bounds both factors, so a
    /// validated configuration's product is exact).
    pub fn per_step(&self) -> usize {
        self.batch_size.saturating_mul(self.grad_accum)
    }
}

/// Where a run writes and how often (none of it changes the result).
#[derive(Debug, Clone, PartialEq)]
pub struct Bookkeeping {
    /// The run folder: `run.json`, `log.jsonl`, `checkpoint-<step>/`, `model/`.
    pub out: PathBuf,
    /// Save a checkpoint every this many steps (and at the end).
    pub save_every: u64,
    /// Checkpoints kept.
    pub keep: usize,
    /// Evaluate every this many steps (0: only at the end).
    pub eval_every: u64,
    /// Items of the evaluation set used by the periodic evaluations (`None`: all; the final
    /// evaluation always uses all).
    pub eval_limit: Option<usize>,
}

impl Bookkeeping {
    /// Defaults for `out`: save every 500 steps, keep 2, evaluate at the end only.
    pub fn new(out: impl Into<PathBuf>) -> Self {
        Self {
            out: out.into(),
            save_every: 500,
            keep: 2,
            eval_every: 0,
            eval_limit: None,
        }
    }

    /// Checks the counts (at least one step between saves, at least one checkpoint kept).
    pub fn validate(&self) -> Result<()> {
        if self.save_every == 0 {
            return Err(TrainError::InvalidSetting {
                field: "save_every",
                value: "0".into(),
                expected: "at least 1",
            });
        }
        if self.keep == 0 {
            return Err(TrainError::InvalidSetting {
                field: "keep",
                value: "0".into(),
                expected: "at least 1",
            });
        }
        Ok(())
    }
}

/// One training item as the loop hands it to a task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Item {
    /// Index into the task's items.
    pub index: usize,
    /// Epoch (0-based).
    pub epoch: u64,
    /// The optimiser step this item is part of (0-based).
    pub step: u64,
    /// The run's seed.
    pub seed: u64,
}

impl Item {
    /// The item's own random stream in this epoch: ChaCha8 seeded by the run seed, stream
    /// `epoch << 32 | index`.
    pub fn rng(&self) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(self.epoch << 32 | self.index as u64);
        rng
    }
}

/// A value an item (or a part of several items) logs for its step, and how the step combines
/// the values of its items (over every micro-batch and, in a data parallel run, every rank).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Logged {
    /// The item's value; the step logs the mean over its items (a part of several items gives
    /// the sum of theirs).
    Mean(f64),
    /// One item's share of a ratio pooled over the step: the step logs `Σ num / Σ den` over its
    /// items — a mean over rows or tokens when items hold different numbers of them, or some
    /// hold none (GRPO's reward of the parsed rows) — and NaN (`null` in the log) when `Σ den`
    /// is 0.
    Pooled {
        /// The item's numerator (e.g. the sum of its parsed rows' rewards).
        num: f64,
        /// The item's denominator (e.g. its number of parsed rows).
        den: f64,
    },
}

impl From<f64> for Logged {
    /// A value averaged over the step's items.
    fn from(value: f64) -> Self {
        Self::Mean(value)
    }
}

/// What one item contributes to its step (what [`StepContext::one_by_one`] runs per item).
#[derive(Debug, Clone)]
pub struct Contribution {
    /// The item's loss (a scalar carrying gradients), or `None` when the item is left out of
    /// the update (module doc).
    pub loss: Option<Tensor>,
    /// Values to log (`name`, value), each combined over the step's items as [`Logged`] says;
    /// a name is logged the same way by every item.
    pub logged: Vec<(&'static str, Logged)>,
}

/// The backward pass of a part's loss.
#[derive(Debug)]
pub struct PartLoss {
    /// The gradients of the loss.
    pub grads: GradStore,
    /// The loss's value (the sum over the part's items).
    pub value: f64,
    /// How many items the loss sums over.
    pub items: usize,
}

/// One part of a micro-batch: one item, or the whole micro-batch when it ran as one forward.
#[derive(Debug)]
pub struct Part {
    /// The part's loss after its backward pass; `None` when its items are left out of the
    /// update (module doc).
    pub loss: Option<PartLoss>,
    /// Values to log (`name`, value), a [`Logged::Mean`] summed over the part's items, a
    /// [`Logged::Pooled`] its items' summed numerator and denominator.
    pub logged: Vec<(&'static str, Logged)>,
}

impl Part {
    /// The part of `items` items whose summed loss is `loss` (a scalar carrying gradients;
    /// `None`: left out): runs its backward pass.
    pub fn new(
        loss: Option<&Tensor>,
        items: usize,
        logged: Vec<(&'static str, Logged)>,
    ) -> Result<Self> {
        let loss = match loss {
            Some(loss) => Some(PartLoss {
                grads: loss.backward()?,
                value: f64::from(loss.to_scalar::<f32>()?),
                items,
            }),
            None => None,
        };
        Ok(Self { loss, logged })
    }
}

/// What a micro-batch contributes to its step: its parts in item order (the loop sums them in
/// that order).
#[derive(Debug, Default)]
pub struct MicroBatch {
    /// The parts, in item order.
    pub parts: Vec<Part>,
}

/// What a task's [`Task::micro_batch`] works with.
#[derive(Clone, Copy)]
pub struct StepContext<'a> {
    /// The model being trained.
    pub model: &'a FocusDriveModel,
    /// The data parallel group ([`Solo`] in one process).
    pub comm: &'a dyn Collective,
    /// Whether a micro-batch's items run as one right-padded forward where the task has that
    /// form ([`RunConfig::padded_batches`]).
    pub padded_batches: bool,
    /// Whether a micro-batch's items may run in parallel threads (more than one item, on the
    /// CPU).
    pub parallel: bool,
}

impl std::fmt::Debug for StepContext<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StepContext")
            .field("model", &self.model.dir())
            .field("rank", &self.comm.rank())
            .field("world_size", &self.comm.world_size())
            .field("padded_batches", &self.padded_batches)
            .field("parallel", &self.parallel)
            .finish()
    }
}

impl StepContext<'_> {
    /// The micro-batch of `items` run one by one through `contribution`, one part per item —
    /// in parallel threads when [`StepContext::parallel`], the parts in item order either way,
    /// so the step does not depend on the number of threads. The first error in item order is
    /// returned.
    pub fn one_by_one(
        &self,
        items: &[Item],
        contribution: impl Fn(Item) -> Result<Contribution> + Sync,
    ) -> Result<MicroBatch> {
        let one = |item: &Item| -> Result<Part> {
            let c = contribution(*item)?;
            Part::new(c.loss.as_ref(), 1, c.logged)
        };
        let parts: Vec<Result<Part>> = if self.parallel {
            items.par_iter().map(one).collect()
        } else {
            items.iter().map(one).collect()
        };
        Ok(MicroBatch {
            parts: parts.into_iter().collect::<Result<_>>()?,
        })
    }
}

/// Which items the ranks of a data parallel run take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sharding {
    /// Each rank its own: rank `r` takes items `r·batch_size..(r+1)·batch_size` of each
    /// micro-batch window of `batch_size × world_size` items, so `N` ranks of batch `b` take the
    /// steps of one process of batch `N·b`.
    PerRank,
    /// Every rank the same items, each computing its part of every item (GRPO: a share of a
    /// group's completions), so `N` ranks take the steps of one process of the same batch.
    Shared,
}

/// An evaluation's log values and its full report.
#[derive(Debug, Clone)]
pub struct Evaluated<R> {
    /// Values added to the step's log entry (`eval_<name>`).
    pub metrics: Vec<(String, f64)>,
    /// The task's report (tables).
    pub report: R,
}

/// A training task: its items, their losses, its parameter groups, its evaluation and what a
/// resume must match.
pub trait Task: Sync {
    /// The evaluation report.
    type Report;
    /// The task's name (`gaze`, `warmup`, `sft`, `grpo`).
    fn name(&self) -> &'static str;
    /// Number of training items.
    fn len(&self) -> usize;
    /// Whether there are no items.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The optimiser's parameter groups over `model`'s parameters.
    fn param_groups(&self, model: &FocusDriveModel) -> Vec<ParamGroup>;
    /// Which items the ranks of a data parallel run take. Default: each rank its own.
    fn sharding(&self) -> Sharding {
        Sharding::PerRank
    }
    /// The one loss entry point: what the micro-batch `items` contributes to its step on this
    /// rank, its parts' gradients run ([`Part::new`]). Most tasks run their items one by one
    /// ([`StepContext::one_by_one`]); a task with a padded form runs them as one forward when
    /// [`StepContext::padded_batches`]; with [`Sharding::Shared`], each rank's parts over the
    /// ranks sum to what one process computes.
    fn micro_batch(&self, ctx: &StepContext<'_>, items: &[Item]) -> Result<MicroBatch>;
    /// An evaluation on held-out data (`limit` items, `None` = all); `Ok(None)` when the task
    /// has no evaluation set.
    fn evaluate(
        &self,
        model: &FocusDriveModel,
        limit: Option<usize>,
    ) -> Result<Option<Evaluated<Self::Report>>>;
    /// The task's settings and the identity of its data (see [`crate::identity`]).
    fn identity(&self) -> Result<Value>;
}

/// What the loop reports after each optimiser step.
#[derive(Debug)]
pub struct StepReport<'a, R> {
    /// The log entry of the step.
    pub entry: &'a LogEntry,
    /// Total steps of the run.
    pub total_steps: u64,
    /// The evaluation run at this step, if any.
    pub eval: Option<&'a Evaluated<R>>,
}

/// The outcome of a run.
#[derive(Debug)]
pub struct FitSummary<R> {
    /// Steps taken in total (a resumed run counts the earlier ones).
    pub steps: u64,
    /// Step the run resumed from (0 for a fresh run).
    pub resumed_from: u64,
    /// The exported model directory (`OUT/model`).
    pub model_dir: PathBuf,
    /// The last evaluation, when the task has an evaluation set.
    pub eval: Option<Evaluated<R>>,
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

/// The identity of a run of `task` on `model` with `run` on `world_size` ranks (what `run.json`
/// records; the world size only when it is not 1 and the model's compute dtype only when it is
/// not f32, so one-process f32 runs keep their identity).
pub fn run_identity<T: Task>(
    model: &FocusDriveModel,
    task: &T,
    run: &RunConfig,
    world_size: usize,
) -> Result<Value> {
    let mut identity = json!({
        "task": task.name(),
        "run": run,
        "settings": task.identity()?,
        "model": dir_identity(model.dir())?,
        "description": model.description,
    });
    if world_size > 1 {
        identity["world_size"] = json!(world_size);
    }
    if model.compute_dtype() != candle_core::DType::F32 {
        identity["compute_dtype"] = json!(model.compute_dtype().as_str());
    }
    Ok(identity)
}

/// Checks `identity` against `OUT/run.json` (written when absent): the same run, or an error
/// naming the first field that differs.
pub fn check_run_identity(out: &Path, identity: &Value) -> Result<()> {
    let path = out.join(RUN_FILE);
    if let Some(recorded) = recorded_identity(out)? {
        return same_run(path, &recorded, identity);
    }
    std::fs::create_dir_all(out).map_err(|e| TrainError::io(out, e))?;
    let tmp = out.join(format!(".{RUN_FILE}.tmp"));
    let text = serde_json::to_string_pretty(identity).unwrap_or_default() + "\n";
    std::fs::write(&tmp, text).map_err(|e| TrainError::io(&tmp, e))?;
    std::fs::rename(&tmp, &path).map_err(|e| TrainError::io(&path, e))
}

/// The identity `OUT/run.json` records (`None` when there is none).
pub fn recorded_identity(out: &Path) -> Result<Option<Value>> {
    let path = out.join(RUN_FILE);
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| TrainError::io(&path, e))?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| TrainError::StateJson {
            path,
            field: ".".into(),
            message: e.to_string(),
        })
}

/// `Ok` when `identity` is the run `recorded` (read from `path`) records; otherwise the first
/// difference: [`TrainError::DataChanged`] naming the files when it lies in a files identity,
/// [`TrainError::OtherRun`] naming the field otherwise.
fn same_run(path: PathBuf, recorded: &Value, identity: &Value) -> Result<()> {
    let Some(diff) = first_difference(recorded, identity) else {
        return Ok(());
    };
    Err(match data_change(recorded, identity, &diff) {
        Some(change) => TrainError::DataChanged {
            path,
            change: Box::new(change),
        },
        None => TrainError::OtherRun {
            path,
            diff: Box::new(diff),
        },
    })
}

/// The number of optimiser steps of `run` over `items` items on `world_size` ranks (a step
/// takes `batch_size × grad_accum` items on every rank).
pub fn total_steps(run: &RunConfig, items: usize, world_size: usize) -> Result<u64> {
    run.validate()?;
    let per_step = run.per_step().saturating_mul(world_size.max(1));
    if items < per_step {
        return Err(TrainError::TooFewItems { items, per_step });
    }
    let per_epoch = (items / per_step) as u64;
    Ok(match (run.epochs, run.steps) {
        (Some(e), Some(s)) => s.min(per_epoch.saturating_mul(e)),
        (Some(e), None) => per_epoch.saturating_mul(e),
        (None, Some(s)) => s,
        (None, None) => 0,
    })
}

/// Trains `model` on `task` with `run`, writing under `book.out`; a run whose folder holds a
/// checkpoint resumes from its newest one (module doc). Returns the summary; the final model is
/// `OUT/model`.
pub fn fit<T: Task>(
    model: &FocusDriveModel,
    task: &T,
    run: &RunConfig,
    book: &Bookkeeping,
    on_step: impl FnMut(&StepReport<'_, T::Report>),
) -> Result<FitSummary<T::Report>> {
    fit_distributed(model, task, run, book, &Solo, on_step)
}

/// [`fit`] on rank `comm.rank()` of a data parallel group (see [`crate::dist`]). Every rank
/// runs the same step on the items its task's [`Sharding`] gives it — by default its own
/// share of each micro-batch window, so `N` ranks of batch `b` take the steps one process of
/// batch `N·b` takes; with [`Sharding::Shared`] (GRPO) the same items, each rank computing its
/// part of them, so `N` ranks take the steps of one process of the same batch — and the
/// gradients, loss and log values are summed over ranks before the update. Rank 0's weights
/// are broadcast before the first step; rank 0 alone writes `run.json`, the log, checkpoints
/// and the exported model, and runs the evaluations; the others only read a checkpoint to
/// resume. The world size is part of the run's identity: a resume with another one is refused.
pub fn fit_distributed<T: Task>(
    model: &FocusDriveModel,
    task: &T,
    run: &RunConfig,
    book: &Bookkeeping,
    comm: &dyn Collective,
    mut on_step: impl FnMut(&StepReport<'_, T::Report>),
) -> Result<FitSummary<T::Report>> {
    let Prepared {
        total,
        schedule,
        windows,
        mut opt,
        mut state,
        resumed_from,
        params,
    } = prepare(model, task, run, book, comm)?;
    let (world, rank) = (comm.world_size(), comm.rank());
    let lead = rank == 0;
    let ctx = StepContext {
        model,
        comm,
        padded_batches: run.padded_batches,
        parallel: run.batch_size > 1 && model.device().is_cpu(),
    };
    let param_refs: Vec<&Param> = params.iter().collect();
    let per_step = run.per_step() * windows;
    let lr0 = opt.groups().first().map_or(0.0, |g| g.lr);
    let shard = if windows == 1 { 0 } else { rank };
    let mut order = epoch_order(task.len(), run.seed, state.epoch);
    let mut last_eval = None;
    while state.step < total {
        if state.cursor as usize + per_step > task.len() {
            state.epoch += 1;
            state.cursor = 0;
            order = epoch_order(task.len(), run.seed, state.epoch);
        }
        let mut grads = Grads::new();
        let mut local = StepSums::default();
        for _ in 0..run.grad_accum {
            let items = micro_batch_items(&order, &state, run, shard);
            let batch = task.micro_batch(&ctx, &items)?;
            local.add(
                batch,
                &mut grads,
                &param_refs,
                per_step,
                task.name(),
                state.step,
            )?;
            state.cursor += (run.batch_size * windows) as u64;
        }
        let mut sums = if world > 1 {
            reduce_step(comm, &params, &mut grads, local, task.name(), state.step)?
        } else {
            local
        };
        if sums.included > 0 && !sums.loss.is_finite() {
            return Err(non_finite(task.name(), state.step, "loss", sums.loss));
        }
        let factor = schedule.factor(state.step);
        let grad_norm = update(&mut opt, &mut grads, &mut sums, run, factor, state.step).map_err(
            |e| match e {
                TrainError::NonFiniteNorm { norm } => {
                    non_finite(task.name(), state.step, "gradient norm", norm)
                }
                other => other,
            },
        )?;
        state.step += 1;
        let mut entry = LogEntry {
            step: state.step,
            epoch: state.epoch,
            loss: if sums.included > 0 {
                sums.loss
            } else {
                f64::NAN
            },
            lr: lr0 * factor,
            grad_norm,
            extra: sums.values(),
        };
        let eval_now = if lead {
            evaluate_at_step(model, task, book, state.step, total, &mut entry)?
        } else {
            None
        };
        state.history.push(entry.clone());
        if lead {
            append_log(&book.out, &entry)?;
        }
        on_step(&StepReport {
            entry: &entry,
            total_steps: total,
            eval: eval_now.as_ref(),
        });
        last_eval = eval_now.or(last_eval);
        if lead {
            checkpoint_at_step(model, &opt, &state, book, total)?;
        }
    }
    let model_dir = book.out.join("model");
    if lead {
        model.export(&model_dir)?;
    }
    Ok(FitSummary {
        steps: state.step,
        resumed_from,
        model_dir,
        eval: last_eval,
        history: state.history,
    })
}

/// The refusal of step `step` (0-based) of `task` whose `what` is the non-finite `value`.
fn non_finite(task: &'static str, step: u64, what: &'static str, value: f64) -> TrainError {
    tracing::error!(
        task,
        step = step + 1,
        what,
        value,
        "non-finite step: the run stops"
    );
    TrainError::NonFiniteStep {
        task,
        step: step + 1,
        what,
        value,
    }
}

/// What a run has settled before its first step.
struct Prepared {
    /// Steps of the run.
    total: u64,
    schedule: Schedule,
    /// Item windows per micro-batch: one per rank, or one shared by every rank.
    windows: usize,
    opt: AdamW,
    /// The state to go on from (a fresh one, or the newest checkpoint's).
    state: TrainState,
    resumed_from: u64,
    /// The trained parameters, in the optimiser's order.
    params: Vec<Param>,
}

/// A run's preparation, before any step: the settings checked, the steps and the schedule,
/// the run's identity checked against `OUT/run.json` and every rank's, the newest checkpoint
/// (if any) loaded and checked, the log rewritten from it, rank 0's weights broadcast.
fn prepare<T: Task>(
    model: &FocusDriveModel,
    task: &T,
    run: &RunConfig,
    book: &Bookkeeping,
    comm: &dyn Collective,
) -> Result<Prepared> {
    run.validate()?;
    book.validate()?;
    if model.is_frozen() {
        return Err(TrainError::from(focusdrive_model::ModelError::Frozen {
            what: "training",
        }));
    }
    let world = comm.world_size();
    let lead = comm.rank() == 0;
    let windows = match task.sharding() {
        Sharding::Shared if world > 1 => 1,
        _ => world,
    };
    let total = total_steps(run, task.len(), windows)?;
    let schedule = Schedule {
        decay: run.decay,
        warmup_steps: match run.warmup {
            Warmup::Ratio(r) => (r * total as f64).ceil() as u64,
            Warmup::Steps(s) => s,
        },
        total_steps: total,
    };
    let identity = run_identity(model, task, run, world)?;
    if lead {
        check_run_identity(&book.out, &identity)?;
    }
    if world > 1 {
        same_identity_on_every_rank(comm, &identity)?;
    }
    let mut opt = AdamW::new(task.param_groups(model), AdamWConfig::default())?;
    let mut state = TrainState::new(run.seed, schedule, identity.clone());
    let mut resumed_from = 0;
    if let Some(dir) = latest_checkpoint(&book.out)? {
        let groups = opt.groups().to_vec();
        state = load_checkpoint(&dir, &groups, &mut opt)?;
        same_run(
            dir.join(crate::checkpoint::STATE_FILE),
            &state.config,
            &identity,
        )?;
        resumed_from = state.step;
        tracing::info!(step = state.step, dir = %dir.display(), "resuming");
    }
    if lead {
        rewrite_log(&book.out, &state.history)?;
    }
    let params: Vec<Param> = all_params(opt.groups()).cloned().collect();
    if world > 1 {
        broadcast_params(comm, &params)?;
    }
    Ok(Prepared {
        total,
        schedule,
        windows,
        opt,
        state,
        resumed_from,
        params,
    })
}

/// The optimiser update of step `step` (0-based) from its summed gradients at the schedule's
/// `factor`: clipped and taken when an item had a loss; otherwise none, and the log says
/// `skipped_update = 1` (module doc). Returns the gradient norm before clipping (NaN without
/// an update).
fn update(
    opt: &mut AdamW,
    grads: &mut Grads,
    sums: &mut StepSums,
    run: &RunConfig,
    factor: f64,
    step: u64,
) -> Result<f64> {
    if sums.included > 0 {
        let norm = clip_grad_norm(grads, run.max_grad_norm)?;
        opt.step(grads, factor)?;
        return Ok(norm);
    }
    sums.logged
        .insert("skipped_update".into(), Logged::Mean(1.0));
    tracing::info!(
        step = step + 1,
        "every item of the step was skipped: no update"
    );
    Ok(f64::NAN)
}

/// The items of the next micro-batch on shard `shard` (its rank, or 0 when the ranks share
/// their items): `batch_size` items of `order` from the state's cursor on.
fn micro_batch_items(
    order: &[usize],
    state: &TrainState,
    run: &RunConfig,
    shard: usize,
) -> Vec<Item> {
    let start = state.cursor as usize + shard * run.batch_size;
    order[start..start + run.batch_size]
        .iter()
        .map(|&index| Item {
            index,
            epoch: state.epoch,
            step: state.step,
            seed: run.seed,
        })
        .collect()
}

/// The evaluation due after step `step` of `total` (every `eval_every` steps on `eval_limit`
/// items, and at the end on all), its metrics added to `entry` as `eval_<name>`.
fn evaluate_at_step<T: Task>(
    model: &FocusDriveModel,
    task: &T,
    book: &Bookkeeping,
    step: u64,
    total: u64,
    entry: &mut LogEntry,
) -> Result<Option<Evaluated<T::Report>>> {
    let due = book.eval_every > 0 && step % book.eval_every == 0;
    if !(due || step == total) {
        return Ok(None);
    }
    let limit = if step == total { None } else { book.eval_limit };
    let evaluated = task.evaluate(model, limit)?;
    if let Some(e) = &evaluated {
        for (k, v) in &e.metrics {
            entry.extra.insert(format!("eval_{k}"), *v);
        }
    }
    Ok(evaluated)
}

/// The checkpoint due after the state's step (every `save_every` steps and at the end), with
/// the model's description.
fn checkpoint_at_step(
    model: &FocusDriveModel,
    opt: &AdamW,
    state: &TrainState,
    book: &Bookkeeping,
    total: u64,
) -> Result<()> {
    if state.step % book.save_every == 0 || state.step == total {
        let groups = opt.groups().to_vec();
        let dir = save_checkpoint(&book.out, state.step, &groups, opt, state, book.keep)?;
        model.write_description(&dir)?;
    }
    Ok(())
}

/// What one rank's items added to a step: the loss and log sums (the loss and the
/// [`Logged::Mean`] values already divided by the global item count) and how many items had a
/// loss.
#[derive(Debug, Default)]
struct StepSums {
    loss: f64,
    included: usize,
    logged: BTreeMap<String, Logged>,
}

impl StepSums {
    /// Adds a micro-batch's parts in order: each part's gradients scaled by `1/per_step` into
    /// `grads`, its loss and mean values divided by the step's item count `per_step`, its
    /// pooled numerators and denominators as they are. A name logged both ways is refused,
    /// naming `task` and step `step` (0-based).
    fn add(
        &mut self,
        batch: MicroBatch,
        grads: &mut Grads,
        params: &[&Param],
        per_step: usize,
        task: &'static str,
        step: u64,
    ) -> Result<()> {
        for part in batch.parts {
            if let Some(loss) = part.loss {
                grads.add(&loss.grads, params, 1.0 / per_step as f64)?;
                self.loss += loss.value / per_step as f64;
                self.included += loss.items;
            }
            for (k, v) in part.logged {
                let v = match v {
                    Logged::Mean(v) => Logged::Mean(v / per_step as f64),
                    pooled => pooled,
                };
                self.log(k, v, task, step)?;
            }
        }
        Ok(())
    }

    /// Adds `value` to the sum of `key`; a name logged both as a mean and as a pooled ratio
    /// is refused, naming `task` and step `step` (0-based).
    fn log(&mut self, key: &str, value: Logged, task: &'static str, step: u64) -> Result<()> {
        let Some(sum) = self.logged.get_mut(key) else {
            self.logged.insert(key.to_string(), value);
            return Ok(());
        };
        match (sum, value) {
            (Logged::Mean(a), Logged::Mean(b)) => *a += b,
            (Logged::Pooled { num, den }, Logged::Pooled { num: n, den: d }) => {
                *num += n;
                *den += d;
            }
            _ => {
                return Err(TrainError::LoggedKinds {
                    task,
                    step: step + 1,
                    key: key.to_string(),
                })
            }
        }
        Ok(())
    }

    /// The step's logged values: a mean as summed, a pooled ratio as `Σ num / Σ den` (NaN
    /// when `Σ den` is 0).
    fn values(&self) -> BTreeMap<String, f64> {
        self.logged
            .iter()
            .map(|(k, v)| {
                let value = match *v {
                    Logged::Mean(v) => v,
                    Logged::Pooled { den: 0.0, .. } => f64::NAN,
                    Logged::Pooled { num, den } => num / den,
                };
                (k.clone(), value)
            })
            .collect()
    }
}

/// A [`Logged`] sum as ranks exchange it: IEEE bits.
#[derive(Serialize, Deserialize)]
enum WireLogged {
    Mean(u64),
    Pooled(u64, u64),
}

/// [`StepSums`] as ranks exchange them, with which parameters (indices into the optimiser's
/// order) received a gradient. The sums travel as their IEEE bits, so a NaN or infinite loss
/// arrives as it left and every value is exact whatever JSON's float formatting.
#[derive(Serialize, Deserialize)]
struct WireSums {
    loss: u64,
    included: usize,
    logged: BTreeMap<String, WireLogged>,
    with_grad: Vec<usize>,
}

/// Sums step `step` (0-based) of `task` over ranks: the log values (in rank order, f64) and
/// the gradients of every parameter that received one on any rank (zeros where a rank has
/// none), reduced in buckets; `grads` becomes the sum, in the optimiser's parameter order.
fn reduce_step(
    comm: &dyn Collective,
    params: &[Param],
    grads: &mut Grads,
    local: StepSums,
    task: &'static str,
    step: u64,
) -> Result<StepSums> {
    let wire = WireSums {
        loss: local.loss.to_bits(),
        included: local.included,
        logged: local
            .logged
            .into_iter()
            .map(|(k, v)| {
                let v = match v {
                    Logged::Mean(v) => WireLogged::Mean(v.to_bits()),
                    Logged::Pooled { num, den } => WireLogged::Pooled(num.to_bits(), den.to_bits()),
                };
                (k, v)
            })
            .collect(),
        with_grad: (0..params.len())
            .filter(|&i| grads.get(&params[i]).is_some())
            .collect(),
    };
    let mut sum = StepSums::default();
    let mut with_grad = vec![false; params.len()];
    for theirs in all_gather_json(comm, "step sums", &wire)? {
        sum.loss += f64::from_bits(theirs.loss);
        sum.included += theirs.included;
        for (k, v) in theirs.logged {
            sum.log(
                &k,
                match v {
                    WireLogged::Mean(v) => Logged::Mean(f64::from_bits(v)),
                    WireLogged::Pooled(num, den) => Logged::Pooled {
                        num: f64::from_bits(num),
                        den: f64::from_bits(den),
                    },
                },
                task,
                step,
            )?;
        }
        for i in theirs.with_grad {
            if let Some(slot) = with_grad.get_mut(i) {
                *slot = true;
            }
        }
    }
    let reduced: Vec<&Param> = params
        .iter()
        .zip(&with_grad)
        .filter_map(|(p, &has)| has.then_some(p))
        .collect();
    let local_grads = reduced
        .iter()
        .map(|p| match grads.get(p) {
            Some(g) => Ok(g.clone()),
            None => Tensor::zeros(p.var.shape(), candle_core::DType::F32, p.var.device()),
        })
        .collect::<candle_core::Result<Vec<_>>>()?;
    let summed = all_reduce_buckets(comm, &local_grads)?;
    *grads = Grads::new();
    for (p, g) in reduced.into_iter().zip(summed) {
        grads.accumulate(p, g)?;
    }
    Ok(sum)
}

/// Refuses to start when another rank's run identity differs from this rank's (other data,
/// settings or model on one machine of the group), naming the field.
fn same_identity_on_every_rank(comm: &dyn Collective, identity: &Value) -> Result<()> {
    let all: Vec<Value> = all_gather_json(comm, "start", identity)?;
    match first_difference(&all[0], identity) {
        Some(diff) => Err(TrainError::Dist(crate::dist::DistError::Mismatch {
            rank: comm.rank(),
            op: "start",
            peer: 0,
            detail: format!("runs another training: {diff} (rank 0 → this rank)"),
        })),
        None => Ok(()),
    }
}

/// Sets every parameter to rank 0's value.
fn broadcast_params(comm: &dyn Collective, params: &[Param]) -> Result<()> {
    let values: Vec<Tensor> = params
        .iter()
        .map(|p| p.var.as_tensor().to_dtype(candle_core::DType::F32))
        .collect::<candle_core::Result<_>>()?;
    for (p, v) in params.iter().zip(broadcast_buckets(comm, &values)?) {
        p.var.set(&v.to_dtype(p.var.dtype())?)?;
    }
    Ok(())
}
