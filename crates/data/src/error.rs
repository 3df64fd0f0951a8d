//! Errors of the data readers and writers.

use std::path::PathBuf;
use thiserror::Error;

/// What went wrong reading or writing a data folder.
#[derive(Debug, Error)]
pub enum DataError {
    /// A file or folder could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A JSON line is malformed or a field is invalid.
    #[error("{path} line {line}: field `{field}`: {problem}")]
    Line {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// Field path (empty for the whole line).
        field: String,
        /// What is wrong and what was expected.
        problem: String,
    },
    /// The PDM scene file is invalid.
    #[error(transparent)]
    Scene(#[from] focusdrive_pdm::scene::SceneError),
    /// A sample names a token the PDM scene file lacks, or the reverse.
    #[error("{path}: token `{token}` {problem}")]
    Token {
        /// The file that names the token.
        path: PathBuf,
        /// The token.
        token: String,
        /// What is inconsistent.
        problem: String,
    },
    /// A JSON file (not JSON Lines) is malformed.
    #[error("{path}: field `{field}`: {problem}")]
    Json {
        /// The file.
        path: PathBuf,
        /// Field path.
        field: String,
        /// What is wrong.
        problem: String,
    },
}

impl DataError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        DataError::Io {
            path: path.into(),
            source,
        }
    }
}
