//! FocusDrive training: the optimiser core, the one training loop over tasks, and the tasks and
//! evaluations of the paper (gaze, reference warm-up, planning SFT, GRPO).
//!
//! The reference is PyTorch / transformers as the paper's training runs used them
//! (`../shared/paper/focusdrive.tex`, training details: AdamW, VLM lr 1e-5 and adapter lr
//! 1e-4, cosine schedule with warm-up): `torch.optim.AdamW`, `torch.nn.utils.clip_grad_norm_`
//! and `transformers.get_cosine_schedule_with_warmup`, reproduced operation for operation in
//! f32 (golden test `tools/golden/adamw.py`). The loops (reference warm-up, SFT, GRPO, gaze)
//! are built on top of this.
//!
//! - [`Param`], [`ParamGroup`]: named candle `Var`s sharing an lr and weight decay.
//! - [`Grads`]: gradients summed over micro-batches from `backward()` stores, each scaled
//!   (gradient accumulation); [`clip_grad_norm`] clips them by their global L2 norm.
//! - [`AdamW`]: torch's AdamW, skipping parameters without a gradient as torch does; its
//!   state round-trips through named tensors.
//! - [`Schedule`]: the lr factor of linear warm-up then cosine / linear / constant decay.
//! - [`save_checkpoint`], [`load_checkpoint`], [`latest_checkpoint`]: atomic
//!   `checkpoint-<step>/` directories with parameters, optimiser moments and [`TrainState`],
//!   so that a resumed run continues bit for bit.
//!
//! - [`fit()`]: the one loop over a [`Task`] — order, micro-batches, accumulation, clipping,
//!   schedule, checkpoints, exact resume with a checked run identity ([`identity`]), periodic
//!   evaluation.
//! - [`dist`]: data parallel training — the [`dist::Collective`] trait, its TCP (CPU) and NCCL
//!   (GPU) groups and torchrun's launch environment; [`fit_distributed`] runs the loop on one rank.
//! - [`runs`]: a training run from its description to a finished run folder (base model,
//!   heads, task, loop), shared by the CLI and the experiment runner.
//! - [`paths`]: the check that no output path is an input, shared by every command and run.
//! - [`gaze`]: the gaze task (paper Sec. 3.4, App. A.2) and its Table-1 evaluation.
//!
//! ```
//! use candle_core::{Device, Tensor, Var};
//! use focusdrive_train::{clip_grad_norm, AdamW, AdamWConfig, Schedule, Grads, Param, ParamGroup};
//! # fn main() -> focusdrive_train::Result<()> {
//! let w = Param::new("w", Var::new(&[1.0f32, -2.0], &Device::Cpu)?);
//! let mut opt = AdamW::new(vec![ParamGroup::new("all", vec![w.clone()], 0.25)], AdamWConfig::default())?;
//! let schedule = Schedule::cosine(1, 20);
//! for _ in 0..20 {
//!     let loss = w.var.as_tensor().sqr()?.sum_all()?; // minimum at w = 0
//!     let mut grads = Grads::new();
//!     grads.add(&loss.backward()?, &[&w], 1.0)?;
//!     clip_grad_norm(&mut grads, 1.0)?;
//!     opt.step(&grads, schedule.factor(opt.step_count()))?;
//! }
//! let w_end = w.var.as_tensor().to_vec1::<f32>()?;
//! assert!(w_end.iter().all(|x| x.abs() < 0.5));
//! # Ok(()) }
//! ```
#![deny(missing_docs)]

mod adamw;
mod checkpoint;
pub mod dist;
mod error;
pub mod fit;
pub mod frame;
pub mod gaze;
mod grads;
pub mod identity;
mod param;
pub mod paths;
pub mod plan;
pub mod runs;
mod schedule;

pub use adamw::{AdamW, AdamWConfig, STEP_COUNT_KEY};
pub use checkpoint::{
    latest_checkpoint, load_checkpoint, read_state, save_checkpoint, LogEntry, TrainState,
    FORMAT_VERSION, MODEL_FILE, OPTIMIZER_FILE, STATE_FILE,
};
pub use error::{Result, TrainError};
pub use fit::{
    fit, fit_distributed, Bookkeeping, Contribution, Evaluated, FitSummary, Item, Logged,
    MicroBatch, Part, PartLoss, RunConfig, Sharding, StepContext, StepReport, Task, Warmup,
    MAX_BATCH_SIZE, MAX_GRAD_ACCUM,
};
pub use grads::{clip_grad_norm, Grads};
pub use param::{all_params, decay_groups, decays, Param, ParamGroup, DEFAULT_WEIGHT_DECAY};
pub use schedule::{Decay, Schedule};
