//! Errors of the annotation pipeline.
//!
//! [`AnnotateError`] is what the screening, the store, the export and the server's start-up
//! return; [`ReviewError`] is what one review request can run into (the server maps each
//! variant to an HTTP status, callers branch on variants, never on text).

use crate::store::ItemView;
use std::path::PathBuf;
use thiserror::Error;

/// A failure of a whole job: screening, opening the database, exporting, serving.
#[derive(Debug, Error)]
pub enum AnnotateError {
    /// A file or folder could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The data folder is invalid.
    #[error(transparent)]
    Data(#[from] focusdrive_data::DataError),
    /// A sample cannot be annotated as it is (e.g. an image too small for a patch grid).
    #[error("sample `{token}`: field `{field}`: {problem}")]
    Sample {
        /// The sample token.
        token: String,
        /// The offending field.
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// A candidate source failed on a sample (e.g. a model that cannot read its image).
    #[error("{source_name} source on sample `{token}`: {problem}")]
    Source {
        /// The source's name ([`crate::screen::Source::name`]).
        source_name: &'static str,
        /// The sample token.
        token: String,
        /// What went wrong.
        problem: String,
    },
    /// The screening configuration is invalid.
    #[error("{path}: field `{field}`: {problem}")]
    Config {
        /// The configuration file.
        path: PathBuf,
        /// Field path.
        field: String,
        /// What is wrong and what was expected.
        problem: String,
    },
    /// A SQLite call failed.
    #[error("database {path}: {source}")]
    Database {
        /// The database file.
        path: PathBuf,
        /// The SQLite error.
        source: rusqlite::Error,
    },
    /// The database does not exist (serving and exporting never create one).
    #[error("database {path} does not exist; `focusdrive annotate screen` creates it")]
    MissingDatabase {
        /// The path given.
        path: PathBuf,
    },
    /// The database was written by a newer version of this tool.
    #[error(
        "database {path} has schema version {found}; this build knows versions up to {supported}"
    )]
    SchemaTooNew {
        /// The database file.
        path: PathBuf,
        /// Its `user_version`.
        found: i64,
        /// The newest migration here.
        supported: i64,
    },
    /// The file is a SQLite database of something else: nothing was written to it.
    #[error("{path} is not a FocusDrive annotation database ({problem}); nothing was changed in it — pass a new path or one `annotate screen` made")]
    NotOurs {
        /// The database file.
        path: PathBuf,
        /// What tells it apart.
        problem: String,
    },
    /// The database was screened from another data root.
    #[error(
        "database {path} was screened from data root {} and cannot take splits from {} too (its items would not match one data folder); use another database",
        recorded.display(),
        given.display()
    )]
    OtherDataRoot {
        /// The database file.
        path: PathBuf,
        /// The data root it records.
        recorded: PathBuf,
        /// The data root given now.
        given: PathBuf,
    },
    /// The database holds something the store cannot read back.
    #[error("database {path}: table `{table}`: {problem}")]
    Corrupt {
        /// The database file.
        path: PathBuf,
        /// The table.
        table: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// An annotator account request is invalid (unknown, duplicate or bad name).
    #[error("annotator `{name}`: {problem}")]
    Annotator {
        /// The name given.
        name: String,
        /// What is wrong.
        problem: String,
    },
    /// The database holds no screened scenes of the split asked for.
    #[error("split `{split}` was never screened into this database (screened: {available})")]
    UnknownSplit {
        /// The split asked for.
        split: String,
        /// The splits it has, comma-separated.
        available: String,
    },
    /// The data folder lacks something the database refers to.
    #[error("data folder {path}: {problem}")]
    DataFolder {
        /// The folder expected.
        path: PathBuf,
        /// What is missing.
        problem: String,
    },
    /// The export target already exists or cannot be used.
    #[error("output {path}: {problem}")]
    Output {
        /// The target.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// The server could not bind or run.
    #[error("server on {addr}: {source}")]
    Serve {
        /// The address asked for.
        addr: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A server setting is out of range.
    #[error("server setting `{field}`: {problem}")]
    ServerSetting {
        /// The setting.
        field: &'static str,
        /// What is wrong and what would work.
        problem: String,
    },
}

impl AnnotateError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        AnnotateError::Io {
            path: path.into(),
            source,
        }
    }
}

/// Why one review request was refused.
#[derive(Debug, Error)]
pub enum ReviewError {
    /// No review item for this token and pass.
    #[error("no review item for token `{token}` pass {pass}")]
    NotFound {
        /// The token.
        token: String,
        /// The pass.
        pass: u8,
    },
    /// Someone changed the item since the version the request was based on.
    #[error("item `{}` pass {} is at version {}, the request was based on version {expected}", current.token, current.pass, current.version)]
    Conflict {
        /// The version the request named.
        expected: i64,
        /// The item as it is now.
        current: Box<ItemView>,
    },
    /// A field of the request is invalid.
    #[error("field `{field}`: {problem}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// What is wrong and what would work.
        problem: String,
    },
    /// An accept named more foci than the annotation allows (K, `max_foci`).
    #[error("item `{token}` pass {pass}: {given} foci given, at most {max_foci} allowed (the first and {} further ones)", max_foci.saturating_sub(1))]
    TooManyFoci {
        /// Scene token.
        token: String,
        /// The pass.
        pass: u8,
        /// Foci in the request (the first and the further ones).
        given: usize,
        /// The most allowed.
        max_foci: usize,
    },
    /// A further focus of an accept is invalid.
    #[error("item `{token}` pass {pass}: extra_foci[{index}].{field}: {problem}")]
    InvalidExtraFocus {
        /// Scene token.
        token: String,
        /// The pass.
        pass: u8,
        /// Its index in `extra_foci` (0: the second focus).
        index: usize,
        /// The field.
        field: &'static str,
        /// What is wrong and what would work.
        problem: String,
    },
    /// The annotator already decided the other pass of this scene (double review is blind).
    #[error("you reviewed pass {other_pass} of `{token}`; its other pass needs another annotator")]
    OtherPass {
        /// The token.
        token: String,
        /// The pass this annotator decided.
        other_pass: u8,
    },
    /// Blind double review hides this pass from the annotator for now.
    #[error("blind double review: pass {pass} of `{token}` was decided by another annotator; it opens to you once both passes are decided")]
    Blind {
        /// Scene token.
        token: String,
        /// The pass asked for.
        pass: u8,
    },
    /// Undo was asked for an item with no decision to undo.
    #[error("item `{token}` pass {pass} has no change to undo")]
    NothingToUndo {
        /// The token.
        token: String,
        /// The pass.
        pass: u8,
    },
    /// Undo was asked for a change someone else made.
    #[error("the last change of `{token}` pass {pass} was made by {by}; only they can undo it")]
    NotYourChange {
        /// The token.
        token: String,
        /// The pass.
        pass: u8,
        /// Who made it.
        by: String,
    },
    /// The store failed.
    #[error(transparent)]
    Store(#[from] AnnotateError),
}
