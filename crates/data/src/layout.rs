//! The planning layout on disk: what `tools/navsim_export.py` and `focusdrive world
//! generate` write, and what planners read.
//!
//! ```text
//! <root>/<split>/                  e.g. navtrain, navtest
//!     samples.jsonl                one PlanningSample per line (crate::sample)
//!     pdm_scenes.jsonl             one PDM scene per line (../shared/spec/pdm-scene-format.md)
//!     images/<token>.<png|jpg>     front-camera image (NAVSIM CAM_F0)
//! ```
//!
//! Every sample's `image` is relative to its split folder and every sample has exactly one
//! PDM scene with the same token (the scene file may hold no extra tokens).
//! What it is: path conventions, serialisation and validating readers that name the file,
//! line and field of any problem.
//! What it is not: a writer of files (the CLI writes atomically; the Python exporter writes
//! in the user's NAVSIM environment).

use crate::error::DataError;
use crate::sample::PlanningSample;
use focusdrive_pdm::scene::{jsonl_lines, read_scenes, Scene};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// File of the samples in a split folder.
pub const SAMPLES_FILE: &str = "samples.jsonl";
/// File of the PDM scenes in a split folder.
pub const SCENES_FILE: &str = "pdm_scenes.jsonl";
/// Folder of the images in a split folder.
pub const IMAGES_DIR: &str = "images";

/// The image path of `token`, relative to the split folder.
pub fn image_rel_path(token: &str, ext: &str) -> String {
    format!("{IMAGES_DIR}/{token}.{ext}")
}

/// Values as JSON Lines text (one line each, trailing newline).
pub(crate) fn to_jsonl<T: Serialize>(values: &[T]) -> String {
    let mut s = String::new();
    for x in values {
        // Plain data of strings, numbers and vectors always serialises.
        s.push_str(&serde_json::to_string(x).unwrap_or_default());
        s.push('\n');
    }
    s
}

/// Parses JSON Lines of `T` whose `token` must be unique, each line passing `check`
/// (which returns the field and the problem); `path` names the file in errors. A UTF-8
/// byte-order mark at the start of a line is skipped (`focusdrive_pdm::scene::jsonl_lines`).
pub(crate) fn parse_jsonl<T: DeserializeOwned>(
    text: &str,
    path: &Path,
    token: impl Fn(&T) -> &str,
    check: impl Fn(&T) -> Result<(), (String, String)>,
) -> Result<Vec<T>, DataError> {
    let mut out = Vec::new();
    let mut seen: HashMap<String, usize> = HashMap::new();
    for (n, line) in jsonl_lines(text) {
        let err = |field: String, problem: String| DataError::Line {
            path: path.to_path_buf(),
            line: n,
            field,
            problem,
        };
        let mut de = serde_json::Deserializer::from_str(line);
        let value: T = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let bom = if line.contains('\u{feff}') {
                "; the line holds a UTF-8 byte-order mark (U+FEFF), allowed only at its start"
            } else {
                ""
            };
            let parts = focusdrive_pdm::scene::json_error_parts(&e);
            let column = e.inner().column();
            err(
                parts.field,
                format!("{} (column {column}){bom}", parts.problem),
            )
        })?;
        check(&value).map_err(|(f, p)| err(f, p))?;
        if let Some(first) = seen.insert(token(&value).to_string(), n) {
            return Err(err(
                "token".into(),
                format!(
                    "duplicate token `{}` (first on line {first})",
                    token(&value)
                ),
            ));
        }
        out.push(value);
    }
    Ok(out)
}

/// Samples as JSON Lines text (one line each, trailing newline).
pub fn samples_to_jsonl(samples: &[PlanningSample]) -> String {
    to_jsonl(samples)
}

/// Parses and validates samples JSON Lines text; `path` names the file in errors.
pub fn parse_samples(text: &str, path: &Path) -> Result<Vec<PlanningSample>, DataError> {
    parse_jsonl(
        text,
        path,
        |s: &PlanningSample| &s.token,
        PlanningSample::validate,
    )
}

/// One split folder, read and cross-checked.
#[derive(Debug, Clone)]
pub struct Split {
    /// The split folder.
    pub dir: PathBuf,
    /// Samples, in file order.
    pub samples: Vec<PlanningSample>,
    /// PDM scenes, in the samples' order.
    pub scenes: Vec<Scene>,
}

impl Split {
    /// The index of `token`.
    pub fn position(&self, token: &str) -> Option<usize> {
        self.samples.iter().position(|s| s.token == token)
    }

    /// The absolute path of a sample's image.
    pub fn image_path(&self, sample: &PlanningSample) -> PathBuf {
        self.dir.join(&sample.image)
    }
}

/// Reads a split folder: samples, PDM scenes, and that they pair by token and images exist.
pub fn read_split(dir: &Path) -> Result<Split, DataError> {
    let samples_path = dir.join(SAMPLES_FILE);
    let text =
        std::fs::read_to_string(&samples_path).map_err(|e| DataError::io(&samples_path, e))?;
    let samples = parse_samples(&text, &samples_path)?;
    let scenes_path = dir.join(SCENES_FILE);
    let mut by_token: HashMap<String, Scene> = read_scenes(&scenes_path)?
        .into_iter()
        .map(|s| (s.token.clone(), s))
        .collect();
    let mut scenes = Vec::with_capacity(samples.len());
    for s in &samples {
        let scene = by_token.remove(&s.token).ok_or_else(|| DataError::Token {
            path: scenes_path.clone(),
            token: s.token.clone(),
            problem: format!("is in {SAMPLES_FILE} but has no PDM scene"),
        })?;
        let image = dir.join(&s.image);
        if !image.is_file() {
            return Err(DataError::Token {
                path: samples_path.clone(),
                token: s.token.clone(),
                problem: format!("image `{}` does not exist", image.display()),
            });
        }
        scenes.push(scene);
    }
    if let Some(token) = by_token.keys().min() {
        return Err(DataError::Token {
            path: scenes_path,
            token: token.clone(),
            problem: format!("has a PDM scene but no sample in {SAMPLES_FILE}"),
        });
    }
    Ok(Split {
        dir: dir.to_path_buf(),
        samples,
        scenes,
    })
}
