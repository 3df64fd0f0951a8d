//! Resumable training checkpoints, written atomically.
//!
//! What it is: a directory `<out>/checkpoint-<step>/` holding
//! - `model.safetensors`: every parameter under its name, in its dtype;
//! - `optimizer.safetensors`: [`AdamW::state_tensors`];
//! - `state.json`: [`TrainState`] (step, epoch, cursor in the epoch's sample order, shuffle
//!   seed, schedule, run config, loss history, timestamp, format version).
//!
//! A checkpoint is built in `<out>/.checkpoint-<step>.tmp/`, each file and the directory
//! fsynced, then renamed into place, so a crash leaves either the old set or the new one; only
//! then are older checkpoints beyond the last `keep` deleted, each renamed to
//! `.checkpoint-<step>.deleting.tmp` before its files go, so a crash mid-deletion never leaves
//! a half-deleted `checkpoint-<step>`; the next save removes such leftovers (and incomplete
//! older checkpoints). [`latest_checkpoint`] ignores temp directories and checkpoints missing
//! a file. What it is not: a Hugging Face export — the
//! model file is the run's own parameter set (names as the caller gave them).

use crate::adamw::AdamW;
use crate::error::{Result, TrainError};
use crate::param::{all_params, check_unique_names, ParamGroup};
use crate::schedule::Schedule;
use candle_core::{Device, Tensor};
use focusdrive_model::qwen3vl::checkpoint::set_created_file_mode;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The `state.json` format this build writes and reads.
pub const FORMAT_VERSION: u32 = 2;
/// The parameter file of a checkpoint.
pub const MODEL_FILE: &str = "model.safetensors";
/// The optimiser-state file of a checkpoint.
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";
/// The train-state file of a checkpoint.
pub const STATE_FILE: &str = "state.json";
const FILES: [&str; 3] = [MODEL_FILE, OPTIMIZER_FILE, STATE_FILE];

/// One logged optimiser step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogEntry {
    /// Optimiser step (1-based: the step just taken).
    pub step: u64,
    /// Epoch of the step.
    pub epoch: u64,
    /// Training loss (non-finite values are stored as `null` and read back as NaN).
    #[serde(with = "non_finite_as_null")]
    pub loss: f64,
    /// Learning rate of the first group at that step (after the schedule).
    pub lr: f64,
    /// Total gradient norm before clipping (NaN: not measured).
    #[serde(with = "non_finite_as_null")]
    pub grad_norm: f64,
    /// Further named metrics (reward, accuracy, …); non-finite values are stored as `null` and
    /// read back as NaN.
    #[serde(
        default,
        skip_serializing_if = "BTreeMap::is_empty",
        deserialize_with = "non_finite_as_null::map"
    )]
    pub extra: BTreeMap<String, f64>,
}

impl LogEntry {
    /// The step's loss and further metrics as progress shows them: `loss 0.4121 reward 0.5000 …`.
    pub fn fields(&self) -> String {
        let mut fields = format!("loss {:.4}", self.loss);
        for (k, v) in &self.extra {
            fields.push_str(&format!(" {k} {v:.4}"));
        }
        fields
    }
}

/// Everything besides tensors that a run needs to continue exactly where it stopped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Optimiser steps taken.
    pub step: u64,
    /// Current epoch (0-based).
    pub epoch: u64,
    /// Samples of the current epoch's order already consumed.
    pub cursor: u64,
    /// Seed of the shuffle (the epoch's order derives from it and `epoch`).
    pub seed: u64,
    /// The lr schedule.
    pub schedule: Schedule,
    /// The run's configuration, as the caller serialises it.
    pub config: serde_json::Value,
    /// The log, one entry per logged step.
    pub history: Vec<LogEntry>,
    /// Seconds since the Unix epoch when the checkpoint was written (0 before any save).
    pub timestamp: u64,
    /// [`FORMAT_VERSION`] of the writer.
    pub format_version: u32,
}

impl TrainState {
    /// The state of a run that has not started.
    pub fn new(seed: u64, schedule: Schedule, config: serde_json::Value) -> Self {
        Self {
            step: 0,
            epoch: 0,
            cursor: 0,
            seed,
            schedule,
            config,
            history: Vec::new(),
            timestamp: 0,
            format_version: FORMAT_VERSION,
        }
    }
}

mod non_finite_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }

    /// A map of values (serde_json writes non-finite ones as `null`).
    pub fn map<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<std::collections::BTreeMap<String, f64>, D::Error> {
        let raw = std::collections::BTreeMap::<String, Option<f64>>::deserialize(d)?;
        Ok(raw
            .into_iter()
            .map(|(k, v)| (k, v.unwrap_or(f64::NAN)))
            .collect())
    }
}

/// Suffix of a checkpoint directory being deleted (`.checkpoint-<step>.deleting.tmp`).
const DELETING_SUFFIX: &str = ".deleting.tmp";

fn checkpoint_name(step: u64) -> String {
    format!("checkpoint-{step}")
}

/// The step of a directory named `checkpoint-<step>`.
fn parse_step(name: &str) -> Option<u64> {
    let digits = name.strip_prefix("checkpoint-")?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

fn is_complete(dir: &Path) -> bool {
    FILES.iter().all(|f| dir.join(f).is_file())
}

/// `(step, dir)` of every `checkpoint-<step>` directory under `out`, complete or not.
fn list_checkpoints(out: &Path) -> Result<Vec<(u64, PathBuf)>> {
    let entries = std::fs::read_dir(out).map_err(|e| TrainError::io(out, e))?;
    let mut found = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| TrainError::io(out, e))?;
        let Some(step) = entry.file_name().to_str().and_then(parse_step) else {
            continue;
        };
        let path = entry.path();
        if path.is_dir() {
            found.push((step, path));
        }
    }
    found.sort();
    Ok(found)
}

fn sync_path(path: &Path) -> Result<()> {
    File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(|e| TrainError::io(path, e))
}

fn write_tensors(path: &Path, tensors: &HashMap<String, Tensor>) -> Result<()> {
    candle_core::safetensors::save(tensors, path).map_err(|source| TrainError::Tensors {
        path: path.to_path_buf(),
        source,
    })?;
    set_created_file_mode(path).map_err(|e| TrainError::io(path, e))?;
    sync_path(path)
}

fn read_tensors(path: &Path) -> Result<HashMap<String, Tensor>> {
    candle_core::safetensors::load(path, &Device::Cpu).map_err(|source| TrainError::Tensors {
        path: path.to_path_buf(),
        source,
    })
}

fn remove_dir(path: &Path) -> Result<()> {
    std::fs::remove_dir_all(path).map_err(|e| TrainError::io(path, e))
}

/// Writes `checkpoint-<step>` under `out` (created if needed) atomically, then deletes the
/// oldest other complete checkpoints so that at most `keep` remain (the new one always
/// stays), and the remains of interrupted deletions (incomplete checkpoints newer than
/// `step` are left alone). An existing `checkpoint-<step>` is
/// replaced. `state.step` must equal `step`; the timestamp and format version are set here.
pub fn save_checkpoint(
    out: &Path,
    step: u64,
    groups: &[ParamGroup],
    opt: &AdamW,
    state: &TrainState,
    keep: usize,
) -> Result<PathBuf> {
    if keep == 0 {
        return Err(TrainError::InvalidSetting {
            field: "keep",
            value: "0".into(),
            expected: "at least 1 (the checkpoint being written)",
        });
    }
    if state.step != step {
        return Err(TrainError::StepMismatch {
            step,
            state_step: state.step,
        });
    }
    check_unique_names(groups)?;
    std::fs::create_dir_all(out).map_err(|e| TrainError::io(out, e))?;
    let tmp = out.join(format!(".{}.tmp", checkpoint_name(step)));
    if tmp.exists() {
        remove_dir(&tmp)?;
    }
    std::fs::create_dir(&tmp).map_err(|e| TrainError::io(&tmp, e))?;

    let model: HashMap<String, Tensor> = all_params(groups)
        .map(|p| (p.name.clone(), p.var.as_tensor().clone()))
        .collect();
    write_tensors(&tmp.join(MODEL_FILE), &model)?;
    write_tensors(&tmp.join(OPTIMIZER_FILE), &opt.state_tensors()?)?;
    let mut state = state.clone();
    state.timestamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    state.format_version = FORMAT_VERSION;
    let json = serde_json::to_vec_pretty(&state).map_err(|e| TrainError::StateJson {
        path: tmp.join(STATE_FILE),
        field: ".".into(),
        message: e.to_string(),
    })?;
    let state_path = tmp.join(STATE_FILE);
    File::create(&state_path)
        .and_then(|mut f| f.write_all(&json).and_then(|()| f.sync_all()))
        .map_err(|e| TrainError::io(&state_path, e))?;
    sync_path(&tmp)?;

    let dir = out.join(checkpoint_name(step));
    let rename =
        |from: &Path, to: &Path| std::fs::rename(from, to).map_err(|e| TrainError::io(to, e));
    if dir.exists() {
        // rename(2) cannot replace a non-empty directory: move the old one aside first.
        let old = out.join(format!(".{}.old.tmp", checkpoint_name(step)));
        if old.exists() {
            remove_dir(&old)?;
        }
        rename(&dir, &old)?;
        rename(&tmp, &dir)?;
        remove_dir(&old)?;
    } else {
        rename(&tmp, &dir)?;
    }
    sync_path(out)?;

    prune(out, step, keep).map(|()| dir)
}

/// Deletes a checkpoint directory without ever leaving a half-deleted `checkpoint-<step>`:
/// renamed to `.checkpoint-<step>.deleting.tmp` (and the rename synced) first, then removed.
fn discard(out: &Path, dir: &Path) -> Result<()> {
    let name = dir
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let doomed = out.join(format!(".{name}{DELETING_SUFFIX}"));
    if doomed.exists() {
        remove_dir(&doomed)?;
    }
    std::fs::rename(dir, &doomed).map_err(|e| TrainError::io(dir, e))?;
    sync_path(out)?;
    remove_dir(&doomed)
}

/// Removes what interrupted deletions left (`.…deleting.tmp` directories, and incomplete
/// checkpoints older than `step` from before deletions were atomic), then the oldest
/// complete checkpoints other than `step` beyond the last `keep`.
fn prune(out: &Path, step: u64, keep: usize) -> Result<()> {
    let entries = std::fs::read_dir(out).map_err(|e| TrainError::io(out, e))?;
    for entry in entries {
        let entry = entry.map_err(|e| TrainError::io(out, e))?;
        let leftover = entry
            .file_name()
            .to_str()
            .and_then(|n| n.strip_prefix('.')?.strip_suffix(DELETING_SUFFIX))
            .is_some_and(|n| parse_step(n).is_some());
        if leftover && entry.path().is_dir() {
            tracing::info!(dir = %entry.path().display(), "removing a checkpoint whose deletion was interrupted");
            remove_dir(&entry.path())?;
        }
    }
    let mut complete = Vec::new();
    for (s, p) in list_checkpoints(out)?.into_iter().rev() {
        if s == step {
            continue;
        }
        if is_complete(&p) {
            complete.push(p);
        } else if s < step {
            // Checkpoints appear only by rename, complete: an incomplete older one is the
            // remains of a deletion.
            tracing::info!(dir = %p.display(), "removing an incomplete checkpoint");
            discard(out, &p)?;
        }
    }
    for stale in complete.iter().skip(keep - 1) {
        discard(out, stale)?;
    }
    Ok(())
}

/// Reads and checks a checkpoint's `state.json` (field-level errors, format version, and the
/// step against the directory name when it has one).
pub fn read_state(dir: &Path) -> Result<TrainState> {
    let path = dir.join(STATE_FILE);
    let bytes = std::fs::read(&path).map_err(|e| TrainError::io(&path, e))?;
    let de = &mut serde_json::Deserializer::from_slice(&bytes);
    let state: TrainState =
        serde_path_to_error::deserialize(de).map_err(|e| TrainError::StateJson {
            path: path.clone(),
            field: e.path().to_string(),
            message: e.inner().to_string(),
        })?;
    if state.format_version != FORMAT_VERSION {
        return Err(TrainError::FormatVersion {
            path,
            found: state.format_version,
            expected: FORMAT_VERSION,
        });
    }
    let dir_step = dir
        .file_name()
        .and_then(|n| n.to_str())
        .and_then(parse_step);
    if let Some(dir_step) = dir_step.filter(|s| *s != state.step) {
        return Err(TrainError::StateJson {
            path,
            field: "step".into(),
            message: format!(
                "{} but the directory is `{}`",
                state.step,
                checkpoint_name(dir_step)
            ),
        });
    }
    Ok(state)
}

/// The newest complete checkpoint under `out` (`None` when there is none or `out` does not
/// exist); its `state.json` is checked, so a corrupt one is an error naming file and field.
pub fn latest_checkpoint(out: &Path) -> Result<Option<PathBuf>> {
    if !out.exists() {
        return Ok(None);
    }
    let newest = list_checkpoints(out)?
        .into_iter()
        .rev()
        .find(|(_, p)| is_complete(p));
    match newest {
        Some((_, dir)) => {
            read_state(&dir)?;
            Ok(Some(dir))
        }
        None => Ok(None),
    }
}

/// Loads the checkpoint in `dir`: sets every parameter of `groups` (names and shapes must
/// match the file exactly, values cast to the variable's dtype and device), loads `opt`'s
/// state, and returns the train state. Nothing is changed unless everything checks.
pub fn load_checkpoint(dir: &Path, groups: &[ParamGroup], opt: &mut AdamW) -> Result<TrainState> {
    if let Some(missing) = FILES.iter().find(|f| !dir.join(f).is_file()) {
        return Err(TrainError::Incomplete {
            dir: dir.to_path_buf(),
            missing: (*missing).to_string(),
        });
    }
    check_unique_names(groups)?;
    let state = read_state(dir)?;
    let model_path = dir.join(MODEL_FILE);
    let mut model = read_tensors(&model_path)?;
    let origin = model_path.display().to_string();
    let available = model.len();
    let mut values = Vec::new();
    for p in all_params(groups) {
        let t = model
            .remove(&p.name)
            .ok_or_else(|| TrainError::MissingTensor {
                origin: origin.clone(),
                name: p.name.clone(),
                available,
            })?;
        if t.dims() != p.var.dims() {
            return Err(TrainError::ShapeMismatch {
                name: p.name.clone(),
                expected: p.var.dims().to_vec(),
                found: t.dims().to_vec(),
                context: origin.clone(),
            });
        }
        values.push((p, t.to_dtype(p.var.dtype())?.to_device(p.var.device())?));
    }
    let mut extra: Vec<String> = model.into_keys().collect();
    extra.sort();
    if let Some(name) = extra.into_iter().next() {
        return Err(TrainError::UnexpectedTensor { origin, name });
    }
    let opt_path = dir.join(OPTIMIZER_FILE);
    opt.load_state_from(&read_tensors(&opt_path)?, &opt_path.display().to_string())?;
    for (p, t) in values {
        p.var.set(&t)?;
    }
    Ok(state)
}

#[cfg(test)]
mod tests {
    use super::parse_step;

    #[test]
    fn only_checkpoint_dash_digits_names_a_checkpoint() {
        assert_eq!(parse_step("checkpoint-0"), Some(0));
        assert_eq!(parse_step("checkpoint-120"), Some(120));
        for name in [
            "checkpoint-",
            "checkpoint-+3",
            "checkpoint-3.tmp",
            ".checkpoint-3.tmp",
            "checkpoint-99999999999999999999999",
            "ckpt-3",
        ] {
            assert_eq!(parse_step(name), None, "{name}");
        }
    }
}
