//! The flags more than one command takes, each declared once and flattened where it is used.
//!
//! What it is: one clap struct per concept — the device, the planning data root, a training
//! run's splits, the base model of a training run, the decoding limit, the evaluation's count,
//! seed and outputs, the annotation database and split — with the help text and, where the
//! library has one, the default of the library's own setting. What it is not: a place for
//! settings: each struct only turns its flags into the library's value (a [`DecodeSettings`], a
//! [`ModelSource`], a [`Device`]) and says a library refusal with the flag that caused it. The
//! run flags every training command shares are in `run.rs`.
//!
//! Flags whose default differs by task (`--lr`, `--weight-decay`: each task's library
//! settings) stay with their command: a struct here is never generic over the task, because
//! clap's derive keeps a `default_value_t` in a static that every instantiation of a generic
//! struct shares, so all of them would show and use the first one's default.

use crate::output::{check_not_input, check_output_file, setting_error, write_atomic};
use anyhow::{bail, Context, Result};
use clap::Args;
use focusdrive_metrics::folders::FolderOptions;
use focusdrive_model::qwen3vl::{DType, Device};
use focusdrive_model::ModelError;
use focusdrive_train::plan::DecodeSettings;
use focusdrive_train::runs::ModelSource;
use std::path::{Path, PathBuf};

/// A count flag's value: a whole number of at least 1 (every `--limit`-like flag means "the
/// first N"; leaving the flag out means all, and 0 is refused rather than read as either).
pub(crate) fn at_least_one(text: &str) -> std::result::Result<usize, String> {
    match text.parse::<usize>() {
        Ok(0) => Err("0 would use nothing; leave the flag out to use all".into()),
        Ok(n) => Ok(n),
        Err(_) => Err(format!(
            "expected a whole number of at least 1, got `{text}`"
        )),
    }
}

/// `--device`.
#[derive(Debug, Args, Clone)]
pub struct DeviceArgs {
    /// `cpu` or `cuda:N`.
    #[arg(long, default_value = "cpu")]
    pub(crate) device: String,
}

/// The dtype an inference command holds Qwen3-VL's weights in and computes in.
#[derive(Debug, Args)]
pub struct PrecisionArgs {
    /// Hold the weights in bf16 and compute in bf16 instead of f32: half the memory (a bf16
    /// checkpoint, as Qwen3-VL-2B's, is read as stored); on the CPU decoding is faster than
    /// f32 and the image prefill slower (docs/benchmarks.md).
    #[arg(long)]
    pub(crate) bf16: bool,
}

impl PrecisionArgs {
    /// bf16 or f32.
    pub(crate) fn dtype(&self) -> DType {
        if self.bf16 {
            DType::BF16
        } else {
            DType::F32
        }
    }
}

impl DeviceArgs {
    /// The device, checked (the CUDA one needs a build with the `cuda` feature).
    pub(crate) fn device(&self) -> Result<Device> {
        parse_device(&self.device)
    }
}

/// `cpu` or `cuda:N` (the latter needs a build with the `cuda` feature).
pub(crate) fn parse_device(text: &str) -> Result<Device> {
    match focusdrive_model::parse_device(text) {
        Ok(device) => Ok(device),
        Err(e @ ModelError::DeviceName { .. }) => bail!("--device: {e}"),
        Err(e @ ModelError::DeviceUnavailable { .. }) => {
            let hint = if cfg!(feature = "cuda") {
                "check the NVIDIA driver (`nvidia-smi`) and CUDA_VISIBLE_DEVICES"
            } else {
                "this build has no CUDA support: `scripts/cuda-toolchain.sh`, then `cargo build --release -p focusdrive-cli --features cuda`"
            };
            Err(anyhow::Error::new(e).context(format!("--device {text} ({hint})")))
        }
        Err(e) => Err(e.into()),
    }
}

/// `--data` of the planning and annotation commands.
#[derive(Debug, Args, Clone)]
pub struct PlanDataArgs {
    /// A planning data root (holds the split folders, e.g. `navtrain/`, `navtest/`; `world
    /// generate` writes one).
    #[arg(long)]
    pub(crate) data: PathBuf,
}

/// The splits of a planner's training run.
#[derive(Debug, Args, Clone)]
pub struct PlanSplitsArgs {
    /// Training split folder.
    #[arg(long, default_value = "navtrain")]
    pub(crate) split: String,
    /// Held-out split evaluated at the end (and every --eval-every steps); `none`: no held-out
    /// split.
    #[arg(long, default_value = "navtest")]
    pub(crate) eval_split: String,
}

/// `--model` of a training run that may start from a fresh tiny model.
#[derive(Debug, Args, Clone)]
pub struct BaseModelArgs {
    /// A FocusDrive model directory (e.g. a warm-up run's `model/`), a Qwen3-VL checkpoint
    /// directory, or `tiny` for a fresh tiny model (written to `OUT/base`).
    #[arg(long, value_parser = model_source)]
    pub(crate) model: ModelSource,
}

/// `--model`'s text as the library reads it.
fn model_source(text: &str) -> std::result::Result<ModelSource, std::convert::Infallible> {
    Ok(ModelSource::parse(text))
}

impl BaseModelArgs {
    /// The run's inputs: `data` (as `--data`) and the model directory, unless a fresh tiny one.
    pub(crate) fn inputs<'a>(&'a self, data: &'a Path) -> Vec<(&'static str, &'a Path)> {
        let mut inputs = vec![("--data", data)];
        inputs.extend(self.model.dir().map(|dir| ("--model", dir)));
        inputs
    }
}

/// `--max-new-tokens` of greedy decoding.
#[derive(Debug, Args, Clone)]
pub struct DecodeArgs {
    /// Generated-token limit of each greedy completion (1 to 32768, the model crate's
    /// `MAX_NEW_TOKENS`): the plan evaluations', the prediction's or the screening model's.
    #[arg(long, default_value_t = DecodeSettings::default().max_new_tokens)]
    pub(crate) max_new_tokens: usize,
}

impl DecodeArgs {
    /// The library's decode settings with the flag, checked (an error names the flag).
    pub(crate) fn settings(&self) -> Result<DecodeSettings> {
        let decode = DecodeSettings {
            max_new_tokens: self.max_new_tokens,
            ..DecodeSettings::default()
        };
        decode
            .validate()
            .map_err(|e| setting_error(e, &[("max_new_tokens", "--max-new-tokens")]))?;
        Ok(decode)
    }
}

/// `--robust-ce`.
#[derive(Debug, Args, Clone)]
pub struct RobustCeArgs {
    /// PaDT's robust cross-entropy at the reference target (the box's other cells masked).
    #[arg(long)]
    pub(crate) robust_ce: bool,
}

/// `--limit` of an evaluation.
#[derive(Debug, Args, Clone)]
pub struct LimitArgs {
    /// Evaluate the first N items (frames or scenes) only (N ≥ 1; default: all).
    #[arg(long, value_parser = at_least_one)]
    pub(crate) limit: Option<usize>,
}

/// `--seed` of a gaze-map evaluation.
#[derive(Debug, Args, Clone)]
pub struct AucSeedArgs {
    /// AUC-Borji seed. Pair i (in key order) uses NumPy's legacy RNG seeded with seed + i, so
    /// `np.random.seed(seed + i)` before the reference's `AUC_B` on that pair gives the same
    /// value. (The reference itself is unseeded.)
    #[arg(long, default_value_t = FolderOptions::default().seed)]
    pub(crate) seed: u32,
}

/// The files a gaze-map evaluation writes beside its table.
#[derive(Debug, Args, Clone)]
pub struct GazeOutputsArgs {
    /// Write the results (the rows and what was scored) as JSON to this file.
    #[arg(long)]
    pub(crate) json: Option<PathBuf>,
    /// Write one JSON line per map pair (key, group, the six values; null = skipped).
    #[arg(long)]
    pub(crate) per_map: Option<PathBuf>,
}

impl GazeOutputsArgs {
    /// Checks before any work that both files can be written and are none of `inputs`.
    pub(crate) fn check(&self, inputs: &[(&'static str, &Path)]) -> Result<()> {
        for (path, flag) in [(&self.json, "--json"), (&self.per_map, "--per-map")] {
            if let Some(p) = path {
                check_output_file(p, flag)?;
            }
        }
        check_not_input(
            &[
                ("--json", self.json.as_deref()),
                ("--per-map", self.per_map.as_deref()),
            ],
            inputs,
        )
    }

    /// Writes `--per-map` (when given) with one line per `(key, group, scores)`; returns the
    /// path written.
    pub(crate) fn write_per_map<'a>(
        &self,
        pairs: impl IntoIterator<Item = (&'a str, &'a str, &'a focusdrive_metrics::Scores)>,
    ) -> Result<Option<&Path>> {
        let Some(path) = &self.per_map else {
            return Ok(None);
        };
        let lines = focusdrive_metrics::table::per_map_jsonl(pairs);
        write_atomic(path, lines.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(Some(path))
    }
}

/// `--db` of the annotation commands.
#[derive(Debug, Args, Clone)]
pub struct DbArgs {
    /// Annotation database (SQLite; `annotate screen` creates it when missing).
    #[arg(long)]
    pub(crate) db: PathBuf,
}

/// `--split` of the annotation commands.
#[derive(Debug, Args, Clone)]
pub struct AnnotateSplitArgs {
    /// The split (a folder of the data root).
    #[arg(long, default_value = "navtrain")]
    pub(crate) split: String,
}
