//! The error type of the FocusDrive model: loading, describing and exporting a model directory.
//!
//! What it is: one enum whose variants carry the file, the field or tensor and the values seen,
//! so a caller can branch on what went wrong (a missing tensor is not a shape mismatch is not a
//! bad `focusdrive.json`). What it is not: the errors of running the network, which stay
//! [`Qwen3VlError`] (wrapped as [`ModelError::Vlm`]).

use crate::qwen3vl::Qwen3VlError;
use std::path::{Path, PathBuf};

/// Everything that can go wrong with a FocusDrive model directory.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// Loading or running Qwen3-VL, the references or the adapter failed.
    #[error(transparent)]
    Vlm(#[from] Qwen3VlError),
    /// A tensor operation failed.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    /// Reading or writing a file or directory failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A safetensors file could not be read or written.
    #[error("{}: {source}", path.display())]
    Tensors {
        /// The safetensors file (or the directory of a sharded set).
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: candle_core::Error,
    },
    /// `focusdrive.json` does not parse, or a field holds an unusable value.
    #[error("{}: field `{field}`: {message}", path.display())]
    Description {
        /// The file.
        path: PathBuf,
        /// The JSON path of the field (`.` for the whole document).
        field: String,
        /// What was wrong and what would work.
        message: String,
    },
    /// A tensor the model needs is absent from the checkpoint.
    #[error("{}: no tensor `{name}` ({why}); the files hold {available} tensors", dir.display())]
    MissingTensor {
        /// The model directory.
        dir: PathBuf,
        /// The tensor name.
        name: String,
        /// Why it is required here.
        why: &'static str,
        /// How many tensors the files hold.
        available: usize,
    },
    /// A checkpoint tensor whose shape differs from the parameter's.
    #[error("{}: tensor `{name}` has shape {found:?}, the model needs {expected:?}", dir.display())]
    ShapeMismatch {
        /// The model directory.
        dir: PathBuf,
        /// The tensor name.
        name: String,
        /// The shape the model needs.
        expected: Vec<usize>,
        /// The shape in the file.
        found: Vec<usize>,
    },
    /// The tokenizer lacks a token the FocusDrive formats need.
    #[error("{}: the tokenizer has no `{token}` ({why})", dir.display())]
    MissingToken {
        /// The model directory.
        dir: PathBuf,
        /// The token text.
        token: &'static str,
        /// What needs it.
        why: &'static str,
    },
    /// An operation that needs trainable parameters was called on a frozen model.
    #[error("the model was loaded frozen (no gradients); {what} needs a trainable load")]
    Frozen {
        /// What was attempted.
        what: &'static str,
    },
    /// A compute dtype mixed-precision training does not support.
    #[error(
        "compute dtype {dtype:?} is not supported: use f32 or bf16 (f16 would need loss scaling, \
         which bf16, with f32's exponent range, does not)"
    )]
    ComputeDtype {
        /// The dtype asked for.
        dtype: candle_core::DType,
    },
    /// The model has no gaze adapter, but a gaze readout was asked for.
    #[error("the model has no gaze adapter (its focusdrive.json has no `gaze_adapter`); train one with `gaze train`")]
    NoGazeAdapter,
}

impl ModelError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// The result type of the model module.
pub type Result<T> = std::result::Result<T, ModelError>;
