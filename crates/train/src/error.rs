//! The error type of the training core.
//!
//! What it is: one enum whose messages name the file, field, parameter and shapes involved and
//! what would have worked. What it is not: a catch-all — candle errors that carry no such
//! context (a failing tensor op) pass through as [`TrainError::Candle`].

use std::path::{Path, PathBuf};

/// Errors of the optimiser, gradient bookkeeping and checkpoints.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A tensor operation failed.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    /// Loading, running, describing or exporting the model failed (Qwen3-VL, its reference
    /// and gaze heads, the model directory).
    #[error(transparent)]
    Model(Box<focusdrive_model::ModelError>),
    /// A run folder that belongs to another run (other data, base model or settings).
    #[error("{}: this folder holds another run: {diff}; use another --out, or the same data, model and settings", path.display())]
    OtherRun {
        /// The recorded identity (`run.json` or a checkpoint's `state.json`).
        path: PathBuf,
        /// The first field that differs.
        diff: Box<crate::identity::Difference>,
    },
    /// A run folder whose run read other files (data or base model) than this one: each file
    /// added, removed or changed, or the combined hashes when the run predates per-file records.
    #[error("{}: this folder holds a run on other files: {change}; use another --out, or the same files", path.display())]
    DataChanged {
        /// The recorded identity (`run.json` or a checkpoint's `state.json`).
        path: PathBuf,
        /// What differs.
        change: Box<crate::identity::DataChange>,
    },
    /// An image that cannot be read or used (the variant names the file).
    #[error(transparent)]
    Image(#[from] focusdrive_imageio::ImageIoError),
    /// A collective of data parallel training failed (a rank failed, left or timed out).
    #[error(transparent)]
    Dist(#[from] crate::dist::DistError),
    /// A planning split or W3DA folder the data crate cannot read (the error names the file,
    /// line and field).
    #[error(transparent)]
    Dataset(#[from] focusdrive_data::DataError),
    /// A data folder that is missing, empty or inconsistent with what it must hold.
    #[error("{}: {message}", path.display())]
    Layout {
        /// The folder or file.
        path: PathBuf,
        /// What is wrong and what was expected.
        message: String,
    },
    /// A field of a planning sample that cannot be used.
    #[error("sample `{token}`: {field}: {message}")]
    Sample {
        /// The sample's token.
        token: String,
        /// The field (`driving_command`, `future`, …).
        field: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// A ground-truth gaze map that cannot be read (with the chain of causes).
    #[error("{}", chain(.0))]
    GazeMap(#[from] focusdrive_metrics::MapReadError),
    /// A gaze map that a metric refuses.
    #[error("{key}: {source}")]
    Metric {
        /// The frame's key.
        key: String,
        /// The metric's error.
        source: focusdrive_metrics::MetricError,
    },
    /// A PDM scene that does not validate.
    #[error("PDM scene `{token}`: {source}")]
    Scene {
        /// The scene's token.
        token: String,
        /// What does not validate.
        source: focusdrive_pdm::scene::FieldError,
    },
    /// `OUT/base` holds a tiny model made from other texts, spec or seed than this run's; with
    /// what differs in the training files from those `OUT/run.json` records, when it does.
    #[error("{}: made for another run ({}){}; use another --out", path.display(), origin_differences(have, want), data.as_ref().map_or(String::new(), |c| format!("; the data differs from {}'s: {c}", crate::fit::RUN_FILE)))]
    OtherBase {
        /// The base folder.
        path: PathBuf,
        /// What it was made from.
        have: Box<focusdrive_model::qwen3vl::TinyOrigin>,
        /// What this run would make it from.
        want: Box<focusdrive_model::qwen3vl::TinyOrigin>,
        /// The training files that differ from the run's `run.json` (`None`: no run recorded
        /// there, or its files are the same).
        data: Option<Box<crate::identity::DataChange>>,
    },
    /// Fewer training items than one optimiser step takes.
    #[error("{items} training items, fewer than one step's {per_step} (batch_size × grad_accum × ranks)")]
    TooFewItems {
        /// Items of the task.
        items: usize,
        /// Items one step takes.
        per_step: usize,
    },
    /// An item that is not what the task took it for when it was built (its data changed).
    #[error("{task} item {index}: {message}")]
    Item {
        /// The task.
        task: &'static str,
        /// The item (a sample index or a frame key).
        index: String,
        /// What does not hold.
        message: String,
    },
    /// Reading or writing a file or directory failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A safetensors file could not be read or written.
    #[error("{}: {source}", path.display())]
    Tensors {
        /// The safetensors file.
        path: PathBuf,
        /// The underlying error.
        source: candle_core::Error,
    },
    /// A `state.json` that does not parse.
    #[error("{}: field `{field}`: {message}", path.display())]
    StateJson {
        /// The file.
        path: PathBuf,
        /// The JSON path of the offending field (`.` for the document itself).
        field: String,
        /// What was wrong.
        message: String,
    },
    /// A `state.json` written by a format this build does not read.
    #[error("{}: field `format_version`: {found} is not supported; expected {expected}", path.display())]
    FormatVersion {
        /// The file.
        path: PathBuf,
        /// The version in the file.
        found: u32,
        /// The version this build reads.
        expected: u32,
    },
    /// A checkpoint directory that lacks one of its files.
    #[error("{}: incomplete checkpoint, `{missing}` is missing", dir.display())]
    Incomplete {
        /// The checkpoint directory.
        dir: PathBuf,
        /// The missing file name.
        missing: String,
    },
    /// A tensor that a parameter (or its optimiser state) needs is absent.
    #[error("{origin}: no tensor `{name}`; it holds {available} tensors")]
    MissingTensor {
        /// Where it was looked for: a file, or `optimizer state`.
        origin: String,
        /// The tensor name that was looked for.
        name: String,
        /// How many tensors the file does hold.
        available: usize,
    },
    /// A tensor that matches no parameter of the run.
    #[error("{origin}: tensor `{name}` matches no parameter of the run")]
    UnexpectedTensor {
        /// Where it was found: a file, or `optimizer state`.
        origin: String,
        /// The unmatched tensor name.
        name: String,
    },
    /// A tensor whose shape differs from the parameter's.
    #[error("`{name}`: shape {found:?} does not match the parameter's {expected:?} ({context})")]
    ShapeMismatch {
        /// The parameter (or state tensor) name.
        name: String,
        /// The parameter's shape.
        expected: Vec<usize>,
        /// The shape seen.
        found: Vec<usize>,
        /// Where the tensor came from.
        context: String,
    },
    /// Two parameters with the same name, or a name the optimiser state reserves.
    #[error("parameter name `{name}` {why}; every parameter needs a distinct name")]
    BadParamName {
        /// The name.
        name: String,
        /// Why it cannot be used.
        why: &'static str,
    },
    /// A setting that another setting makes meaningless (given both, the caller meant something
    /// else): `setting` (a switch when `value` is `None`) with `other` = `other_value`.
    #[error(
        "`{setting}`{} with `{other}` = {other_value}: {reason}; leave out one of them",
        value.as_ref().map(|v| format!(" = {v}")).unwrap_or_default()
    )]
    Meaningless {
        /// The setting that means nothing here.
        setting: &'static str,
        /// Its value (`None`: a switch that is on).
        value: Option<String>,
        /// The setting that makes it meaningless.
        other: &'static str,
        /// That setting's value.
        other_value: String,
        /// Why.
        reason: &'static str,
    },
    /// An out-of-range setting.
    #[error("`{field}` = {value}: {expected}")]
    InvalidSetting {
        /// The setting.
        field: &'static str,
        /// The value seen, as text.
        value: String,
        /// What would work.
        expected: &'static str,
    },
    /// A count beyond its documented upper bound (it would size an allocation).
    #[error("`{field}` = {value}: at most {max}")]
    TooLarge {
        /// The setting.
        field: &'static str,
        /// The value seen, as text.
        value: String,
        /// The bound (the owning library's `MAX_…` constant).
        max: u64,
    },
    /// A step whose loss or gradient norm is NaN or infinite: the run stops before the update,
    /// so the last checkpoint is the last good state.
    #[error("{task} step {step}: the {what} is {value}; the run stops before the update (the last checkpoint is the last good state; check the data, the weights and the learning rate)")]
    NonFiniteStep {
        /// The task (`gaze`, `warmup`, `sft`, `grpo`).
        task: &'static str,
        /// The step (1-based).
        step: u64,
        /// `loss` or `gradient norm`.
        what: &'static str,
        /// The value seen.
        value: f64,
    },
    /// An output path that is an input, lies inside an input folder, or (a run folder) holds
    /// an input.
    #[error("{output_flag} {}: {relation} the input {input_flag} {}; give an output outside the inputs", output.display(), input.display())]
    OutputIsInput {
        /// The output's flag or field.
        output_flag: &'static str,
        /// The output path as given.
        output: PathBuf,
        /// `is`, `lies inside` or `holds`.
        relation: &'static str,
        /// The input's flag or field.
        input_flag: &'static str,
        /// The input path as given.
        input: PathBuf,
    },
    /// The total gradient norm is NaN or infinite, so clipping cannot rescale it.
    #[error("total gradient norm is {norm}; a finite norm is needed to clip (check the loss and learning rate)")]
    NonFiniteNorm {
        /// The norm seen.
        norm: f64,
    },
    /// A step whose items log one name both as a mean and as a pooled ratio
    /// (`crate::fit::Logged`): the two cannot be combined.
    #[error("{task} step {step}: `{key}` is logged both as a mean and as a pooled ratio; a name is logged one way by every item")]
    LoggedKinds {
        /// The task.
        task: &'static str,
        /// The step (1-based).
        step: u64,
        /// The logged name.
        key: String,
    },
    /// `save_checkpoint` called with a step that differs from the state's.
    #[error("checkpoint step {step} differs from the train state's step {state_step}")]
    StepMismatch {
        /// The step passed to the call.
        step: u64,
        /// `TrainState::step`.
        state_step: u64,
    },
}

impl From<focusdrive_model::ModelError> for TrainError {
    fn from(e: focusdrive_model::ModelError) -> Self {
        Self::Model(Box::new(e))
    }
}

/// The fields of two tiny origins that differ, `old → new` each.
fn origin_differences(
    have: &focusdrive_model::qwen3vl::TinyOrigin,
    want: &focusdrive_model::qwen3vl::TinyOrigin,
) -> String {
    let mut out = Vec::new();
    if have.seed != want.seed {
        out.push(format!("seed {} → {}", have.seed, want.seed));
    }
    if have.corpus_texts != want.corpus_texts || have.corpus_fnv1a != want.corpus_fnv1a {
        out.push(format!(
            "corpus {} texts, hash {} → {} texts, hash {}",
            have.corpus_texts, have.corpus_fnv1a, want.corpus_texts, want.corpus_fnv1a
        ));
    }
    if have.spec != want.spec {
        out.push(format!("tiny spec {:?} → {:?}", have.spec, want.spec));
    }
    out.join("; ")
}

impl TrainError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, TrainError>;

/// An error's message followed by those of its causes, `: `-separated.
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cur = c.source();
    }
    s
}
