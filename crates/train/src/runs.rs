//! Training runs from settings to a finished run folder: the base model, the model's heads,
//! the task, the one loop — what `focusdrive gaze train`, `plan warmup | sft | grpo`, `demo`
//! and `reproduce` all do, written once.
//!
//! What it is: [`gaze_run`], [`lm_run`] (reference warm-up or planning SFT) and [`grpo_run`]
//! take a typed description of the run ([`GazeRun`], [`LmRun`], [`GrpoRun`]) and a
//! [`RunSetup`] (the loop's settings, where it writes, the device and compute dtype), build
//! the base model ([`ModelSource::Tiny`] writes a fresh tiny Qwen3-VL to `OUT/base`, reused when
//! it was made from the same corpus, spec and seed; a refusal names what differs, and the
//! training files that differ from `OUT/run.json`'s), load it with the run's heads, and train
//! through [`crate::fit_distributed`] on the given collective. They print nothing: progress
//! goes to the caller's `on_step`, the outcome is the returned [`FitSummary`].
//! Also here: what a run leaves beside its model — the plan evaluation's files
//! ([`write_plan_eval`]) and a log's curves ([`write_curves`], [`write_curves_with`] with
//! reference levels such as [`grpo_references`]).
//! What it is not: flag parsing (the CLI's) or the experiment runner (`focusdrive-experiment`),
//! which builds these descriptions from a recipe.

use crate::dist::Collective;
use crate::error::{Result, TrainError};
use crate::fit::{
    fit_distributed, recorded_identity, Bookkeeping, FitSummary, RunConfig, StepReport,
};
use crate::frame::read_rgb;
use crate::gaze::data::frame_files;
use crate::gaze::{list_frames, GazeSource, GazeTask};
use crate::gaze::{tokenizer_corpus as gaze_corpus, EvalReport, GazeEvalSet, GazeSettings};
use crate::identity::{files_identity, recorded_data_change, DataChange};
use crate::paths::{check_outputs, OutputKind};
use crate::plan::encode::tokenizer_corpus as plan_corpus;
use crate::plan::eval::PDMS_COLUMNS;
use crate::plan::PlanPrediction;
use crate::plan::{
    DecodeSettings, GrpoEval, GrpoReport, GrpoSettings, GrpoTask, LmKind, LmReport, LmSettings,
    PdmReward, PlanEval, PlanEvalSet, PlanSet, PlanTask,
};
use crate::LogEntry;
use focusdrive_draw::chart::{render, LinePlot, Panel, PanelKind, Series, PALETTE};
use focusdrive_format::{PatchGrid, Variant};
use focusdrive_model::model::{ModelDescription, ModelLoadOptions};
use focusdrive_model::qwen3vl::{write_tiny_checkpoint, DType, Device, TinyOrigin, TinySpec};
use focusdrive_model::FocusDriveModel;
use focusdrive_pdm::metrics::Version;
use focusdrive_world::plan_plot::plan_overlay;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Where a run's base model comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ModelSource {
    /// A fresh tiny Qwen3-VL written to `OUT/base` (tokenizer trained on the run's texts,
    /// weights from the run's seed).
    Tiny,
    /// A model directory (a Hugging Face Qwen3-VL checkpoint or one of our runs' `model/`).
    Dir(PathBuf),
}

impl ModelSource {
    /// `tiny`, or a directory.
    pub fn parse(text: &str) -> Self {
        if text == "tiny" {
            Self::Tiny
        } else {
            Self::Dir(PathBuf::from(text))
        }
    }
}

impl ModelSource {
    /// The directory of [`ModelSource::Dir`] (`None` for a fresh tiny model).
    pub fn dir(&self) -> Option<&Path> {
        match self {
            Self::Tiny => None,
            Self::Dir(dir) => Some(dir),
        }
    }
}

/// Refuses, before any work, a run folder that is an input, lies inside one or holds one
/// ([`crate::paths::check_outputs`]).
fn check_run_outputs(setup: &RunSetup, inputs: &[(&'static str, &Path)]) -> Result<()> {
    check_outputs(&[(("out", &setup.book.out), OutputKind::RunFolder)], inputs)
}

/// Runs `work` (a run into `setup.book.out`); when it fails before the run recorded its
/// identity (`OUT/run.json`), removes what it created there — a fresh `OUT/base`, and `OUT`
/// itself when it did not exist and is left empty — so that a refusal (a setting, too few
/// items for a step, a model that does not load) leaves the folder as it was. Rank 0 only: it
/// is the one that writes there.
fn leave_as_it_was<T>(
    setup: &RunSetup,
    comm: &dyn Collective,
    work: impl FnOnce() -> Result<T>,
) -> Result<T> {
    let out = &setup.book.out;
    let base = out.join("base");
    let (out_existed, base_existed) = (out.exists(), base.exists());
    let result = work();
    if result.is_err() && comm.rank() == 0 && !out.join(crate::fit::RUN_FILE).exists() {
        if !base_existed && base.exists() {
            if let Err(e) = std::fs::remove_dir_all(&base) {
                tracing::warn!(dir = %base.display(), "could not remove the tiny base this failed run wrote: {e}");
            }
        }
        if !out_existed {
            // Fails, and keeps the folder, when anything else is in it.
            let _ = std::fs::remove_dir(out);
        }
    }
    result
}

/// The loop's settings and where and on what a run computes.
#[derive(Debug, Clone)]
pub struct RunSetup {
    /// The settings that change the result.
    pub run: RunConfig,
    /// Where and how often the run writes.
    pub book: Bookkeeping,
    /// The device.
    pub device: Device,
    /// The dtype the models compute in (f32, or bf16 over f32 weights).
    pub compute_dtype: DType,
}

impl RunSetup {
    /// `run` into `out` on the CPU in f32, with [`Bookkeeping::new`]'s defaults.
    pub fn cpu(run: RunConfig, out: impl Into<PathBuf>) -> Self {
        Self {
            run,
            book: Bookkeeping::new(out),
            device: Device::Cpu,
            compute_dtype: DType::F32,
        }
    }

    fn load(&self, dir: &Path, description: Option<ModelDescription>) -> Result<FocusDriveModel> {
        let model = FocusDriveModel::load(
            dir,
            &ModelLoadOptions {
                description,
                seed: self.run.seed,
                device: self.device.clone(),
            },
        )?;
        Ok(model.with_compute_dtype(self.compute_dtype)?)
    }
}

/// Where [`crate::fit::run_identity`] records a task's training files (the `train.files` of
/// its [`crate::Task::identity`]).
const TRAIN_FILES: &str = "settings.train.files";

/// The base model directory of `source`: the directory itself, or for [`ModelSource::Tiny`] a
/// fresh tiny Qwen3-VL at `out/base` (see [`tiny_base`]). In a data parallel run rank 0 writes
/// it while the others wait, then they check it as a reused one. `data` is the files identity
/// of the run's training files ([`crate::identity::files_identity`]), asked for only when a
/// reused tiny base was made for another run, to name the files that differ from `OUT/run.json`.
pub fn base_model(
    source: &ModelSource,
    out: &Path,
    seed: u64,
    comm: &dyn Collective,
    corpus: impl FnOnce() -> Result<Vec<String>>,
    data: impl FnOnce() -> Result<Value>,
) -> Result<PathBuf> {
    let ModelSource::Dir(dir) = source else {
        if comm.rank() == 0 {
            let written = tiny_base_of_run(out, seed, corpus, data);
            comm.all_gather_bytes(&[u8::from(written.is_ok())])?;
            return written;
        }
        if comm.all_gather_bytes(&[1])?[0] != [1] {
            return Err(TrainError::Layout {
                path: out.join("base"),
                message: "rank 0 could not write the tiny base model (see its error)".into(),
            });
        }
        return tiny_base_of_run(out, seed, corpus, data);
    };
    if !dir.is_dir() {
        return Err(TrainError::Layout {
            path: dir.clone(),
            message: "not a directory (give a model directory, or `tiny`)".into(),
        });
    }
    Ok(dir.clone())
}

/// `out/base`: a tiny Qwen3-VL of `spec` written from `corpus()` and `seed`, or the one already
/// there when it was made from the same corpus, spec and seed ([`TrainError::OtherBase`]
/// otherwise).
pub fn tiny_base(
    out: &Path,
    seed: u64,
    spec: &TinySpec,
    corpus: impl FnOnce() -> Result<Vec<String>>,
) -> Result<PathBuf> {
    tiny_base_with(out, seed, spec, corpus, || None)
}

/// [`tiny_base`] (the default spec, `--model tiny`) of a run in `out`: a refused base also names the training files that differ
/// from those `out/run.json` records (`data()`: their files identity now).
fn tiny_base_of_run(
    out: &Path,
    seed: u64,
    corpus: impl FnOnce() -> Result<Vec<String>>,
    data: impl FnOnce() -> Result<Value>,
) -> Result<PathBuf> {
    tiny_base_with(out, seed, &TinySpec::default(), corpus, || {
        // Best effort: the refusal stands without it when run.json or the files cannot be read.
        let recorded = recorded_identity(out).ok().flatten()?;
        recorded_data_change(&recorded, TRAIN_FILES, &data().ok()?)
    })
}

fn tiny_base_with(
    out: &Path,
    seed: u64,
    spec: &TinySpec,
    corpus: impl FnOnce() -> Result<Vec<String>>,
    data: impl FnOnce() -> Option<DataChange>,
) -> Result<PathBuf> {
    let base = out.join("base");
    let corpus = corpus()?;
    let want = TinyOrigin::new(&corpus, spec, seed);
    if base.exists() {
        return match TinyOrigin::read(&base)? {
            Some(have) if have == want => Ok(base),
            Some(have) => Err(TrainError::OtherBase {
                path: base,
                have: Box::new(have),
                want: Box::new(want),
                data: data().map(Box::new),
            }),
            None => Err(TrainError::Layout {
                path: base,
                message: "exists but is not a tiny model this tool wrote (no tiny.json); use another --out".into(),
            }),
        };
    }
    write_tiny_checkpoint(&base, &corpus, spec, seed)?;
    tracing::info!(dir = %base.display(), "wrote a fresh tiny Qwen3-VL");
    Ok(base)
}

/// A gaze training run (paper Sec. 3.4, App. A.2).
#[derive(Debug, Clone)]
pub struct GazeRun {
    /// The training frames.
    pub train: GazeSource,
    /// The held-out frames evaluated at the end (and periodically).
    pub eval: Option<GazeSource>,
    /// The base model.
    pub base: ModelSource,
    /// The task's settings.
    pub settings: GazeSettings,
    /// The heads the run trains (references, gaze adapter, frame size).
    pub description: ModelDescription,
}

/// Trains a gaze model as `run` says; the model is `setup.book.out/model`.
pub fn gaze_run(
    run: &GazeRun,
    setup: &RunSetup,
    comm: &dyn Collective,
    on_step: impl FnMut(&StepReport<'_, EvalReport>),
) -> Result<FitSummary<EvalReport>> {
    run.settings.validate()?;
    run.description
        .validate(Path::new("the gaze run's model description"))?;
    check_periodic_eval(run.eval.is_some(), &setup.book)?;
    let mut inputs = vec![("train.root", run.train.root.as_path())];
    if let Some(eval) = &run.eval {
        inputs.push(("eval.root", eval.root.as_path()));
    }
    if let Some(base) = run.base.dir() {
        inputs.push(("base", base));
    }
    check_run_outputs(setup, &inputs)?;
    leave_as_it_was(setup, comm, || {
        let dir = base_model(
            &run.base,
            &setup.book.out,
            setup.run.seed,
            comm,
            || gaze_corpus(&run.train),
            || files_identity(&run.train.root, &frame_files(&list_frames(&run.train)?)),
        )?;
        let model = setup.load(&dir, Some(run.description.clone()))?;
        let eval = run
            .eval
            .clone()
            .map(|source| GazeEvalSet { source, seed: 0 });
        let task = GazeTask::new(&model, run.settings.clone(), run.train.clone(), eval)?;
        fit_distributed(&model, &task, &setup.run, &setup.book, comm, on_step)
    })
}

/// Refuses the periodic-evaluation settings of a run without an evaluation set (`eval_every`,
/// `eval_limit` would mean nothing).
fn check_periodic_eval(has_eval: bool, book: &Bookkeeping) -> Result<()> {
    if has_eval {
        return Ok(());
    }
    let meaningless = |setting, value: String, reason| TrainError::Meaningless {
        setting,
        value: Some(value),
        other: "eval_split",
        other_value: "none".into(),
        reason,
    };
    if book.eval_every > 0 {
        return Err(meaningless(
            "eval_every",
            book.eval_every.to_string(),
            "there is no evaluation to repeat",
        ));
    }
    if let Some(n) = book.eval_limit {
        return Err(meaningless(
            "eval_limit",
            n.to_string(),
            "there is no evaluation to limit",
        ));
    }
    Ok(())
}

/// A reference warm-up or planning SFT run (paper Sec. 3.4.1, App. A.3.3).
#[derive(Debug, Clone)]
pub struct LmRun {
    /// Warm-up or SFT.
    pub kind: LmKind,
    /// The planning data root.
    pub data: PathBuf,
    /// The training split's folder.
    pub split: String,
    /// The held-out split evaluated at the end (and periodically).
    pub eval_split: Option<String>,
    /// The base model (a fresh tiny one, the warm-up's `model/`, or a checkpoint).
    pub base: ModelSource,
    /// The completion format trained.
    pub variant: Variant,
    /// The frame size the images are resized to (`None`: the base model's).
    pub frame: Option<[u32; 2]>,
    /// The task's settings.
    pub settings: LmSettings,
    /// Decoding limits of the plan evaluation.
    pub decode: DecodeSettings,
}

/// The heads a planning run trains: the base model's own description with `variant` (its gaze
/// adapter kept only while the variant has references), or the default planner's.
pub fn planner_description(
    base: &Path,
    variant: Variant,
    frame: Option<[u32; 2]>,
) -> Result<ModelDescription> {
    let mut d = ModelDescription::read(base)?.unwrap_or_default();
    d.padt.variant = variant;
    if !variant.has_references() {
        d.gaze_adapter = None;
    }
    if frame.is_some() {
        d.frame = frame;
    }
    Ok(d)
}

/// Trains a warm-up or SFT planner as `run` says; the model is `setup.book.out/model`.
pub fn lm_run(
    run: &LmRun,
    setup: &RunSetup,
    comm: &dyn Collective,
    on_step: impl FnMut(&StepReport<'_, LmReport>),
) -> Result<FitSummary<LmReport>> {
    run.decode.validate()?;
    check_periodic_eval(run.eval_split.is_some(), &setup.book)?;
    if run.settings.robust_ce && !run.variant.has_references() {
        return Err(TrainError::Meaningless {
            setting: "robust_ce",
            value: None,
            other: "variant",
            other_value: run.variant.to_string(),
            reason: "the robust CE masks the focus reference, which this variant has none of",
        });
    }
    let base = run.base.dir();
    check_run_outputs(
        setup,
        &[("data", run.data.as_path())]
            .into_iter()
            .chain(base.map(|b| ("base", b)))
            .collect::<Vec<_>>(),
    )?;
    if run.kind == LmKind::Warmup && !run.variant.has_references() {
        return Err(TrainError::InvalidSetting {
            field: "variant",
            value: run.variant.to_string(),
            expected:
                "focusdrive, learned-id or multi-focus: the reference warm-up trains references",
        });
    }
    leave_as_it_was(setup, comm, || {
        let train = PlanSet::read(&run.data, &run.split)?;
        let eval = run
            .eval_split
            .as_deref()
            .map(|split| PlanSet::read(&run.data, split))
            .transpose()?;
        let dir = base_model(
            &run.base,
            &setup.book.out,
            setup.run.seed,
            comm,
            || plan_corpus(&train.split.samples),
            || files_identity(train.dir(), &train.files()),
        )?;
        let description = planner_description(&dir, run.variant, run.frame)?;
        let model = setup.load(&dir, Some(description))?;
        let eval = eval.map(|set| PlanEvalSet {
            set,
            decode: run.decode,
        });
        let task = PlanTask::new(&model, run.kind, run.settings.clone(), train, eval)?;
        fit_distributed(&model, &task, &setup.run, &setup.book, comm, on_step)
    })
}

/// A GRPO run from an SFT planner (paper Sec. 3.4.2, App. A.3.3).
#[derive(Debug, Clone)]
pub struct GrpoRun {
    /// The planning data root.
    pub data: PathBuf,
    /// The training split's folder.
    pub split: String,
    /// The held-out split evaluated at the end (and periodically).
    pub eval_split: Option<String>,
    /// The SFT planner: the policy's start and the frozen KL reference.
    pub model: PathBuf,
    /// GRPO's settings.
    pub settings: GrpoSettings,
    /// The reward: the completion's PDMS (`V1`, the paper's) or EPDMS (`V2`) on its scene
    /// ([`PdmReward`]).
    pub reward: Version,
    /// The first training scenes decoded greedily at every evaluation.
    pub train_eval_scenes: usize,
}

/// Loads a trained planner (a directory with `focusdrive.json`) frozen, for inference, its
/// Qwen3-VL weights held and computing in `dtype` (f32 or bf16:
/// [`FocusDriveModel::load_frozen_as`]).
pub fn load_planner(dir: &Path, device: &Device, dtype: DType) -> Result<FocusDriveModel> {
    if ModelDescription::read(dir)?.is_none() {
        return Err(TrainError::Layout {
            path: dir.to_path_buf(),
            message:
                "not a FocusDrive model (no focusdrive.json); train one with `focusdrive plan sft`"
                    .into(),
        });
    }
    Ok(FocusDriveModel::load_frozen_as(dir, device, dtype)?)
}

/// Runs GRPO as `run` says; the model is `setup.book.out/model`.
pub fn grpo_run(
    run: &GrpoRun,
    setup: &RunSetup,
    comm: &dyn Collective,
    on_step: impl FnMut(&StepReport<'_, GrpoReport>),
) -> Result<FitSummary<GrpoReport>> {
    run.settings.validate()?;
    check_periodic_eval(run.eval_split.is_some(), &setup.book)?;
    check_run_outputs(
        setup,
        &[("data", run.data.as_path()), ("model", run.model.as_path())],
    )?;
    let train = PlanSet::read(&run.data, &run.split)?;
    let test = run
        .eval_split
        .as_deref()
        .map(|split| PlanSet::read(&run.data, split))
        .transpose()?
        .map(|set| PlanEvalSet {
            set,
            decode: DecodeSettings {
                max_new_tokens: run.settings.max_new_tokens,
                ..DecodeSettings::default()
            },
        });
    let reference = load_planner(&run.model, &setup.device, setup.compute_dtype)?;
    let policy = setup.load(&run.model, None)?;
    let reward = match run.reward {
        Version::V1 => PdmReward::pdms(&train)?,
        Version::V2 => PdmReward::epdms(&train)?,
    };
    let task = GrpoTask::new(
        &policy,
        reference,
        run.settings.clone(),
        reward,
        train,
        GrpoEval {
            train_scenes: run.train_eval_scenes,
            test,
        },
    )?;
    fit_distributed(&policy, &task, &setup.run, &setup.book, comm, on_step)
}

/// The prediction picture of sample `i` of `set`: the front image with the focus cell and the
/// trajectory, beside a bird's-eye view.
pub fn plan_overlay_image(
    set: &PlanSet,
    i: usize,
    p: &PlanPrediction,
) -> Result<image::DynamicImage> {
    let sample = set.sample(i);
    let front = read_rgb(&set.split.image_path(sample))?;
    let grid =
        PatchGrid::for_image(front.width(), front.height()).map_err(|e| TrainError::Sample {
            token: sample.token.clone(),
            field: "image",
            message: e.to_string(),
        })?;
    let waypoints = p
        .parsed
        .as_ref()
        .map_or(&[][..], |c| c.waypoints.as_slice());
    Ok(image::DynamicImage::ImageRgb8(plan_overlay(
        &front,
        sample.intrinsics.as_ref(),
        &grid,
        &set.split.scenes[i],
        waypoints,
        p.focus_cell,
    )))
}

/// The log values GRPO's curves draw, in panel order (after the loss).
pub const GRPO_CURVES: [&str; 9] = [
    "reward",
    "parsed_reward",
    "reward_std",
    "skipped",
    "kl",
    "entropy",
    "completion_tokens",
    "parse_rate",
    "focus_rate",
];

/// A dashed reference level on the curve of one logged value.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveReference {
    /// The logged value whose panel draws it (`loss` or a log key).
    pub metric: &'static str,
    /// Its label, printed over the line.
    pub label: &'static str,
    /// Its level.
    pub level: f64,
}

/// GRPO's reference levels: the SFT model's greedy PDMS on the training scenes (the policy
/// GRPO starts from, decoded greedily), under the sampled `reward` and the `parsed_reward`;
/// none without it.
pub fn grpo_references(sft_greedy_pdms: Option<f64>) -> Vec<CurveReference> {
    let Some(level) = sft_greedy_pdms.filter(|v| v.is_finite()) else {
        return Vec::new();
    };
    ["reward", "parsed_reward"]
        .into_iter()
        .map(|metric| CurveReference {
            metric,
            label: "SFT greedy PDMS",
            level,
        })
        .collect()
}

/// Writes `bytes` to `path` through a temporary sibling renamed into place (removed on failure).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
    }
    let name = path
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    let written = std::fs::File::create(&tmp)
        .and_then(|mut f| {
            use std::io::Write as _;
            f.write_all(bytes)?;
            f.sync_all()
        })
        .and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(TrainError::io(path, e));
    }
    Ok(())
}

/// Writes `img` at `path` atomically, in the format its extension names (PNG or JPEG;
/// `focusdrive_imageio::encode_for_path`).
pub fn write_image(path: &Path, img: &image::DynamicImage) -> Result<()> {
    let bytes = focusdrive_imageio::encode_for_path(img, path)?;
    write_atomic(path, &bytes)
}

/// Writes the outputs of a plan evaluation into `out` (`pdms.txt`, `epdms.txt`, `eval.json`,
/// `rows.jsonl`, `trajectories.jsonl`, `subscores.png`); returns the files written.
pub fn write_plan_eval(report: &PlanEval, out: &Path) -> Result<Vec<PathBuf>> {
    let doc = serde_json::to_string_pretty(&report.to_json()).unwrap_or_default() + "\n";
    let files = [
        ("pdms.txt", report.pdms_text()),
        ("epdms.txt", report.epdms_text()),
        ("eval.json", doc),
        ("rows.jsonl", report.rows_jsonl()),
        ("trajectories.jsonl", report.trajectories_jsonl()),
    ];
    let mut written = Vec::new();
    for (name, text) in files {
        let path = out.join(name);
        write_atomic(&path, text.as_bytes())?;
        written.push(path);
    }
    let path = out.join("subscores.png");
    write_image(
        &path,
        &image::DynamicImage::ImageRgb8(subscore_histograms(report)),
    )?;
    written.push(path);
    Ok(written)
}

/// Histograms of the model's per-scene PDMS sub-scores (NAVSIM v1.1 columns), one panel each.
fn subscore_histograms(report: &PlanEval) -> image::RgbImage {
    let panels: Vec<Panel> = PDMS_COLUMNS
        .iter()
        .enumerate()
        .map(|(i, (label, col))| Panel {
            title: format!("{label} per scene ({})", report.methods[0].label),
            kind: PanelKind::Histogram {
                values: report.per_scene(Version::V1, col),
                bins: 10,
                range: (0.0, 1.0),
                colour: PALETTE[i % PALETTE.len()],
            },
        })
        .collect();
    render(&panels, 3)
}

/// Draws `out/curves.png` from a run's log: [`write_curves_with`] without reference levels.
pub fn write_curves(out: &Path, history: &[LogEntry], metrics: &[&str]) -> Result<PathBuf> {
    write_curves_with(out, history, metrics, &[])
}

/// Draws `out/curves.png` from a run's log: the loss and each of `metrics` (those the log has)
/// per step, one panel each, two wide (x: the step, integer ticks; y: the value, named above
/// the plot; the raw values under their centred moving mean once the run has 10 steps or
/// more, the panel saying its width), with each of `references` as a dashed level on its
/// metric's panel; returns its path.
pub fn write_curves_with(
    out: &Path,
    history: &[LogEntry],
    metrics: &[&str],
    references: &[CurveReference],
) -> Result<PathBuf> {
    let series = |name: &str, pick: &dyn Fn(&LogEntry) -> Option<f64>| {
        let points: Vec<(f64, f64)> = history
            .iter()
            .filter_map(|e| pick(e).map(|v| (e.step as f64, v)))
            .collect();
        (!points.is_empty()).then(|| (name.to_string(), points))
    };
    let mut lines = vec![series("loss", &|e| Some(e.loss))];
    for m in metrics {
        lines.push(series(m, &|e| e.extra.get(*m).copied()));
    }
    let panels: Vec<Panel> = lines
        .into_iter()
        .flatten()
        .enumerate()
        .map(|(i, (name, points))| Panel {
            title: format!("{name} per step"),
            kind: PanelKind::Lines(LinePlot {
                reference: references
                    .iter()
                    .find(|r| r.metric == name)
                    .map(|r| (r.label.to_string(), r.level)),
                ..LinePlot::steps(
                    vec![Series {
                        label: name.clone(),
                        points,
                        colour: PALETTE[i % PALETTE.len()],
                    }],
                    &name,
                )
            }),
        })
        .collect();
    let path = out.join("curves.png");
    write_image(&path, &image::DynamicImage::ImageRgb8(render(&panels, 2)))?;
    Ok(path)
}
