//! What every training command shares: the run flags, progress and the closing summary.
//!
//! Glue only: the flags override a preset [`RunConfig`] that the library owns (the paper's
//! defaults for each task live there), so `gaze train`, `plan warmup`, `plan sft` and `plan
//! grpo` read the same way and differ only in their presets.

use super::args::{at_least_one, DeviceArgs};
use crate::output::{check_output_dir, counted, setting_error, Progress};
use anyhow::{Context, Result};
use clap::Args;
use focusdrive_model::qwen3vl::DType;
use focusdrive_train::dist::{self, Collective, LaunchEnv};
use focusdrive_train::fit::StepReport;
use focusdrive_train::paths::{check_outputs, OutputKind};
use focusdrive_train::runs::RunSetup;
use focusdrive_train::{Bookkeeping, Decay, FitSummary, LogEntry, RunConfig, TrainError, Warmup};
use std::path::{Path, PathBuf};

/// The run flags shared by every training command (each overrides the task's preset).
#[derive(Debug, Args, Clone)]
pub struct RunArgs {
    /// Output folder: `run.json`, checkpoints, `model/` and, for `--model tiny`, `base/`; a
    /// folder that holds a checkpoint of the same run resumes from it.
    #[arg(long)]
    pub(crate) out: PathBuf,
    #[command(flatten)]
    pub(crate) device: DeviceArgs,
    /// Passes over the training items.
    #[arg(long)]
    pub(crate) epochs: Option<u64>,
    /// Optimiser steps (with --epochs, the smaller wins).
    #[arg(long, alias = "max-steps")]
    pub(crate) steps: Option<u64>,
    /// Items per micro-batch, at most 1024 (`focusdrive_train::MAX_BATCH_SIZE`; they run in
    /// parallel on the CPU's cores).
    #[arg(long)]
    pub(crate) batch_size: Option<usize>,
    /// Micro-batches per optimiser step, at most 65536 (`focusdrive_train::MAX_GRAD_ACCUM`).
    #[arg(long)]
    pub(crate) grad_accum: Option<usize>,
    /// Run each micro-batch as one right-padded forward (what a GPU wants) instead of one
    /// forward per item; GRPO, whose group is one batch already, runs its scenes one by one.
    #[arg(long)]
    pub(crate) padded_batches: bool,
    /// Compute in bf16 over the f32 weights (mixed precision, the paper's setting on GPUs; on
    /// the CPU it runs, slower than f32).
    #[arg(long)]
    pub(crate) bf16: bool,
    /// Learning-rate warm-up as a fraction of all steps.
    #[arg(long, conflicts_with = "warmup_steps")]
    pub(crate) warmup_ratio: Option<f64>,
    /// Learning-rate warm-up in steps.
    #[arg(long)]
    pub(crate) warmup_steps: Option<u64>,
    /// Decay after the warm-up.
    #[arg(long, value_enum)]
    pub(crate) decay: Option<DecayArg>,
    /// Gradient-norm clip.
    #[arg(long)]
    pub(crate) max_grad_norm: Option<f64>,
    /// Seed of the shuffle, the per-item draws and fresh parameters.
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Checkpoint every N steps (and at the end).
    #[arg(long, default_value_t = Bookkeeping::new(PathBuf::new()).save_every)]
    pub(crate) save_every: u64,
    /// Checkpoints kept.
    #[arg(long, default_value_t = Bookkeeping::new(PathBuf::new()).keep)]
    pub(crate) keep: usize,
    /// Evaluate every N steps (0: at the end only).
    #[arg(long, default_value_t = Bookkeeping::new(PathBuf::new()).eval_every)]
    pub(crate) eval_every: u64,
    /// Items used by the periodic evaluations, at least 1 (default: all; the final one always
    /// uses all).
    #[arg(long, value_parser = at_least_one)]
    pub(crate) eval_limit: Option<usize>,
}

/// The evaluation split of `--eval-split` (`none`: no evaluation; the library refuses
/// `--eval-every` and `--eval-limit` then, [`PAIR_FLAGS`] naming them).
pub(crate) fn eval_split(split: &str) -> Option<String> {
    (split != "none").then(|| split.to_string())
}

/// The flags of the settings a training run refuses in pairs (one makes the other meaningless):
/// `setting_error` names them in the refusal.
pub(crate) const PAIR_FLAGS: [(&str, &str); 5] = [
    ("eval_every", "--eval-every"),
    ("eval_limit", "--eval-limit"),
    ("eval_split", "--eval-split"),
    ("robust_ce", "--robust-ce"),
    ("variant", "--variant"),
];

/// `--decay`.
#[derive(Debug, Clone, Copy, clap::ValueEnum, PartialEq, Eq)]
pub(crate) enum DecayArg {
    /// Half a cosine to 0.
    Cosine,
    /// A straight line to 0.
    Linear,
    /// No decay.
    Constant,
}

/// The run settings' fields and the flags that set them.
const RUN_FLAGS: [(&str, &str); 6] = [
    ("epochs", "--epochs"),
    ("steps", "--steps"),
    ("batch_size", "--batch-size"),
    ("grad_accum", "--grad-accum"),
    ("warmup_ratio", "--warmup-ratio"),
    ("max_grad_norm", "--max-grad-norm"),
];

impl RunArgs {
    /// `preset` with the given flags applied, checked.
    fn config(&self, mut preset: RunConfig) -> Result<RunConfig> {
        if let Some(e) = self.epochs {
            preset.epochs = Some(e);
            if self.steps.is_none() {
                preset.steps = None;
            }
        }
        if let Some(s) = self.steps {
            preset.steps = Some(s);
            if self.epochs.is_none() {
                preset.epochs = None;
            }
        }
        if let Some(b) = self.batch_size {
            preset.batch_size = b;
        }
        if let Some(g) = self.grad_accum {
            preset.grad_accum = g;
        }
        preset.padded_batches |= self.padded_batches;
        if let Some(r) = self.warmup_ratio {
            preset.warmup = Warmup::Ratio(r);
        }
        if let Some(s) = self.warmup_steps {
            preset.warmup = Warmup::Steps(s);
        }
        if let Some(d) = self.decay {
            preset.decay = match d {
                DecayArg::Cosine => Decay::Cosine,
                DecayArg::Linear => Decay::Linear,
                DecayArg::Constant => Decay::Constant,
            };
        }
        if let Some(n) = self.max_grad_norm {
            preset.max_grad_norm = n;
        }
        if let Some(s) = self.seed {
            preset.seed = s;
        }
        preset
            .validate()
            .map_err(|e| setting_error(e, &RUN_FLAGS))?;
        Ok(preset)
    }

    /// What every training command does first, before any work: checks `--out` (also that it
    /// is none of `inputs`, lies inside none and holds none), the device, `preset` with the
    /// flags applied and the bookkeeping, then joins the data parallel group of `focusdrive
    /// launch`'s environment (one process without it; see `launch.rs`).
    pub(crate) fn prepare(
        &self,
        preset: RunConfig,
        inputs: &[(&'static str, &Path)],
    ) -> Result<Prepared> {
        check_outputs(&[(("--out", &self.out), OutputKind::RunFolder)], inputs)?;
        check_output_dir(&self.out, "--out")?;
        let device = self.device.device()?;
        let run = self.config(preset)?;
        let book = self.bookkeeping()?;
        let env = LaunchEnv::from_env().context("the launch environment")?;
        let comm = dist::join(env.as_ref(), &device, dist::DEFAULT_TIMEOUT)
            .context("joining the data parallel group")?;
        Ok(Prepared {
            setup: RunSetup {
                run,
                book,
                device,
                compute_dtype: if self.bf16 { DType::BF16 } else { DType::F32 },
            },
            comm,
        })
    }

    /// Where and how often the run writes, checked by the library (an error names the flag).
    fn bookkeeping(&self) -> Result<Bookkeeping> {
        let book = Bookkeeping {
            out: self.out.clone(),
            save_every: self.save_every,
            keep: self.keep,
            eval_every: self.eval_every,
            eval_limit: self.eval_limit,
        };
        book.validate().map_err(|e| match &e {
            TrainError::InvalidSetting { field, .. } => {
                anyhow::anyhow!("--{}: {e}", field.replace('_', "-"))
            }
            _ => e.into(),
        })?;
        Ok(book)
    }
}

/// A training command's checked settings and its data parallel group.
pub(crate) struct Prepared {
    /// The loop's settings, where it writes, the device and the compute dtype.
    pub(crate) setup: RunSetup,
    /// This process's group: `Solo`, or its rank of a launched run.
    pub(crate) comm: Box<dyn Collective>,
}

impl Prepared {
    /// Whether this process reports (rank 0; the only one without a launch).
    pub(crate) fn lead(&self) -> bool {
        self.comm.rank() == 0
    }

    /// The progress observer of this process (`what` names the run in progress lines).
    pub(crate) fn observer<R>(&self, what: &'static str) -> impl FnMut(&StepReport<'_, R>) {
        observer(what, self.lead())
    }

    /// The context of a training error: the run folder.
    pub(crate) fn context(&self) -> String {
        format!("training into {}", self.setup.book.out.display())
    }
}

/// A progress observer for a run: a bar on a terminal, else a line every few seconds, with the
/// loss and the task's own metrics of the last step (GRPO: reward, skipped groups, KL, completion
/// length, parse and focus rates); every step and evaluation in the log at `info`. Silent unless
/// `lead` (the ranks above 0 of a launched run).
pub(crate) fn observer<R>(what: &'static str, lead: bool) -> impl FnMut(&StepReport<'_, R>) {
    let mut bar: Option<Progress> = None;
    move |r: &StepReport<'_, R>| {
        if !lead {
            return;
        }
        let bar = bar.get_or_insert_with(|| Progress::new(r.total_steps, what));
        bar.set_done(r.entry.step, r.entry.fields());
        if r.entry.step == r.total_steps {
            bar.finish();
        }
        tracing::info!(step = r.entry.step, loss = r.entry.loss, lr = r.entry.lr,
            grad_norm = r.entry.grad_norm, extra = ?r.entry.extra, "{what} step");
        if let Some(e) = r.eval {
            tracing::info!(step = r.entry.step, metrics = ?e.metrics, "{what} evaluation");
        }
    }
}

/// Prints the closing lines of a run.
pub(crate) fn report_summary<R>(summary: &FitSummary<R>) {
    if summary.resumed_from > 0 {
        println!("resumed from step {}", summary.resumed_from);
    }
    println!(
        "trained {}; {}; model in {}",
        counted(summary.steps, "step", "steps"),
        last_loss(&summary.history),
        summary.model_dir.display()
    );
}

/// The last step's loss, or why there is none: a step without an update (every GRPO group of it
/// skipped) has no loss, so the last finite one is named with its step.
fn last_loss(history: &[LogEntry]) -> String {
    let last_step = history.last().map(|e| e.step);
    match history.iter().rev().find(|e| e.loss.is_finite()) {
        Some(e) if Some(e.step) == last_step => format!("last loss {:.4}", e.loss),
        Some(e) => format!(
            "last loss – (step {} took no update); last finite loss {:.4} at step {}",
            last_step.unwrap_or(0),
            e.loss,
            e.step
        ),
        None if last_step.is_some() => "no loss: no step took an update".into(),
        None => "no step logged".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(step: u64, loss: f64) -> LogEntry {
        LogEntry {
            step,
            epoch: 0,
            loss,
            lr: 1e-3,
            grad_norm: f64::NAN,
            extra: Default::default(),
        }
    }

    #[test]
    fn a_step_without_an_update_names_the_last_finite_loss() {
        assert_eq!(
            last_loss(&[entry(1, 2.5), entry(2, 1.25)]),
            "last loss 1.2500"
        );
        assert_eq!(
            last_loss(&[entry(1, 2.5), entry(2, f64::NAN)]),
            "last loss – (step 2 took no update); last finite loss 2.5000 at step 1"
        );
        assert_eq!(
            last_loss(&[entry(1, f64::NAN)]),
            "no loss: no step took an update"
        );
        assert_eq!(last_loss(&[]), "no step logged");
    }
}
