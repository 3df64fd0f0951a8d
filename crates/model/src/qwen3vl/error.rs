//! The error type of the Qwen3-VL port.
//!
//! What it is: one typed enum whose messages name the file, the field and the values seen.
//! What it is not: a place for panics — every bad input (a config field, a missing weight,
//! an image too small) surfaces as one of these variants.

use std::path::PathBuf;

/// Everything that can go wrong while loading or running Qwen3-VL.
#[derive(Debug, thiserror::Error)]
pub enum Qwen3VlError {
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file that failed.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A JSON file did not parse or a field has the wrong type.
    #[error("{path}: line {line}, column {column}: {message}")]
    Json {
        /// The JSON file.
        path: PathBuf,
        /// 1-based line of the error.
        line: usize,
        /// 1-based column of the error.
        column: usize,
        /// What serde said.
        message: String,
    },
    /// A file the checkpoint directory needs is absent.
    #[error("{dir}: missing {what}")]
    Missing {
        /// The checkpoint directory.
        dir: PathBuf,
        /// What is missing and what would work.
        what: String,
    },
    /// A safetensors file could not be read.
    #[error("{}: cannot read the weights: {message}", path.display())]
    Weights {
        /// The safetensors file.
        path: PathBuf,
        /// What the reader said.
        message: String,
    },
    /// A weight holds a NaN or an infinity (a diverged or damaged checkpoint).
    #[error(
        "{}: tensor `{name}` holds {value} at element {index}; a model with non-finite weights computes nothing meaningful (a diverged run or a damaged file)",
        path.display()
    )]
    NonFinite {
        /// The safetensors file.
        path: PathBuf,
        /// The tensor.
        name: String,
        /// Flat index of the first non-finite element.
        index: usize,
        /// `NaN`, `+inf` or `-inf`.
        value: &'static str,
    },
    /// A config field holds a value this port does not support.
    #[error("{path}: field `{field}`: {message}")]
    Unsupported {
        /// The config file.
        path: PathBuf,
        /// The dotted field name, e.g. `text_config.rope_parameters.mrope_section`.
        field: String,
        /// The value seen and what is expected.
        message: String,
    },
    /// The tokenizer failed to load or to encode/decode.
    #[error("tokenizer {context}: {message}")]
    Tokenizer {
        /// What was being done (the file, or `encode`, `decode`).
        context: String,
        /// The message of the `tokenizers` crate.
        message: String,
    },
    /// An image cannot be processed (too small, extreme aspect ratio, unreadable).
    #[error("image {context}: {message}")]
    Image {
        /// The image (a path or its size).
        context: String,
        /// What is wrong and what would work.
        message: String,
    },
    /// Inputs to a forward pass are inconsistent (token counts, shapes, grids).
    #[error("{0}")]
    Input(String),
    /// An error from candle (a shape mismatch inside the model, a missing tensor).
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

/// The result type of this module.
pub type Result<T> = std::result::Result<T, Qwen3VlError>;

impl Qwen3VlError {
    /// Wraps a serde_json error with the file it came from.
    pub(crate) fn json(path: &std::path::Path, err: serde_json::Error) -> Self {
        Qwen3VlError::Json {
            path: path.to_path_buf(),
            line: err.line(),
            column: err.column(),
            message: err.to_string(),
        }
    }

    /// Wraps an I/O error with the file it came from.
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Qwen3VlError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
