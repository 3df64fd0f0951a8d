//! The experiment runner's error type: what failed, in which run folder, with what was seen.

use std::path::PathBuf;

/// An experiment that could not run or be reported.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// A recipe setting out of range.
    #[error("recipe: `{field}` = {value}: expected {expected}")]
    Setting {
        /// The recipe field.
        field: &'static str,
        /// The value seen.
        value: String,
        /// What would work.
        expected: &'static str,
    },
    /// A training run or evaluation failed.
    #[error("{}: {source}", dir.display())]
    Train {
        /// The run (or evaluation) folder.
        dir: PathBuf,
        /// What failed.
        source: Box<focusdrive_train::TrainError>,
    },
    /// The synthetic world could not be written.
    #[error("{}: {source}", dir.display())]
    World {
        /// The world folder.
        dir: PathBuf,
        /// What failed.
        source: Box<focusdrive_world::WorldError>,
    },
    /// The output folder holds an experiment of another recipe.
    #[error("{}: holds an experiment of another recipe ({field}: {old} → {new}); use another --out", path.display())]
    OtherRecipe {
        /// The recorded recipe file.
        path: PathBuf,
        /// The first field that differs.
        field: String,
        /// Its recorded value.
        old: String,
        /// This recipe's value.
        new: String,
    },
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A stored result could not be read back.
    #[error("{}: {message}", path.display())]
    Stored {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
}

/// The runner's result type.
pub type Result<T> = std::result::Result<T, ExperimentError>;

/// Attaches the run folder `dir` to a training error.
pub(crate) fn in_run<T>(
    dir: &std::path::Path,
    r: std::result::Result<T, focusdrive_train::TrainError>,
) -> Result<T> {
    r.map_err(|e| ExperimentError::Train {
        dir: dir.to_path_buf(),
        source: Box::new(e),
    })
}
