//! The W3DA gaze layout (LLada, `../shared/spec/gaze-metrics-and-data.md` §3.1).
//!
//! ```text
//! <root>/<dataset>/<training|validation|test>/<vid>/
//!     raw_frames/<frame>.<jpg|png>   gazemap_frames/<frame>.<jpg|png>   <frame>.json
//! ```
//!
//! Each `<frame>.json` holds `raw_frames` and `gazemap_frames` (paths relative to the
//! root), `questions` and `answers`. The reader follows `utils/attn_dataset.py`: it walks
//! the videos in sorted order and, per video, `sorted(os.listdir(raw_frames))`, opens the
//! JSON of each frame stem, and — a quirk kept from the loader — drops frames whose answer
//! lacks the substring `Reason`, whose files are missing or whose question or answer is
//! empty. The synthetic world writes PNG frames and maps (lossless, so metrics see exactly
//! the generated map) and two extra keys, which the W3DA loader ignores: `token` (the planning
//! sample) and `boxes` (image boxes of the annotated focus objects, px of the raw frame, the
//! primary one first) — the stage-2 boxes that the gaze training samples its reference from
//! (App. A.2.1). A record without boxes is still read; the gaze trainer then says how it
//! picks the reference.
//! What it is not: a G-W3DA reader (its schema is unpublished, spec §3.2): boxes of another
//! source are accepted in the `boxes` key of each frame's JSON.

use crate::error::DataError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The question template appended to each scene description (ours; W3DA's
/// `BLANK_QUESTION` asks for the same three things, spec §3.1).
pub const QUESTION_TEMPLATE: &str = "Where does the driver look? Answer with Number of regions: [n], then Region k: [name] and Reason k: To ... for up to 3 regions, avoiding mirrors and the dashboard.";

/// One `<frame>.json` record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct W3daRecord {
    /// Image path relative to the root.
    pub raw_frames: String,
    /// Gaze-map path relative to the root.
    pub gazemap_frames: String,
    /// Scene description followed by the question template.
    pub questions: String,
    /// What / why answer (must contain `Reason`).
    pub answers: String,
    /// Our addition: the planning token the frame comes from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub token: Option<String>,
    /// Our addition: focus-object boxes `[u0, v0, u1, v1]`, px of the raw frame, primary first.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub boxes: Vec<[f64; 4]>,
}

/// Paths of one frame, relative to the root: (image, gaze map, json).
pub fn frame_paths(
    dataset: &str,
    split: &str,
    vid: &str,
    frame: &str,
    ext: &str,
) -> (String, String, String) {
    let base = format!("{dataset}/{split}/{vid}");
    (
        format!("{base}/raw_frames/{frame}.{ext}"),
        format!("{base}/gazemap_frames/{frame}.{ext}"),
        format!("{base}/{frame}.json"),
    )
}

/// The scenario description of a question: the text before its question template (App. A.2.1),
/// trimmed. A question without the template is returned whole.
pub fn scene_from_question(question: &str) -> &str {
    scene_before(question, QUESTION_TEMPLATE)
}

/// The text of `question` before the first occurrence of `template_start`, trimmed (whole when
/// absent). Real W3DA questions end with LLada's `BLANK_QUESTION`, whose text is not public:
/// pass its opening words as `template_start`.
pub fn scene_before<'a>(question: &'a str, template_start: &str) -> &'a str {
    if template_start.is_empty() {
        return question.trim();
    }
    question
        .find(template_start)
        .map_or(question, |i| &question[..i])
        .trim()
}

/// A frame as the loader yields it: absolute paths and its record.
#[derive(Debug, Clone, PartialEq)]
pub struct W3daFrame {
    /// The JSON file.
    pub json: PathBuf,
    /// Absolute image path.
    pub image: PathBuf,
    /// Absolute gaze-map path.
    pub gaze_map: PathBuf,
    /// The record.
    pub record: W3daRecord,
}

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>, DataError> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| DataError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    v.sort();
    Ok(v)
}

/// Why the W3DA loader leaves a frame of `raw_frames/` out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum DropReason {
    /// No `<frame>.json` beside the video's `raw_frames/`.
    NoRecord,
    /// The answer lacks the substring `Reason`.
    NoReason,
    /// The question is empty.
    EmptyQuestion,
    /// The record's `raw_frames` file does not exist.
    MissingImage,
    /// The record's `gazemap_frames` file does not exist.
    MissingGazeMap,
}

impl std::fmt::Display for DropReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::NoRecord => "no <frame>.json",
            Self::NoReason => "no `Reason` in the answer",
            Self::EmptyQuestion => "an empty question",
            Self::MissingImage => "the image file is missing",
            Self::MissingGazeMap => "the gaze map file is missing",
        })
    }
}

/// A frame the loader left out, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DroppedFrame {
    /// The file in `raw_frames/`.
    pub frame: PathBuf,
    /// Why.
    pub reason: DropReason,
}

/// What [`read_w3da`] found: the frames the loader yields, in its order, and those it drops.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct W3daSplit {
    /// The frames, in the loader's order.
    pub frames: Vec<W3daFrame>,
    /// The frames of `raw_frames/` it leaves out.
    pub dropped: Vec<DroppedFrame>,
}

/// Reads `<root>/<dataset>/<split>` as the W3DA loader does (quirks in the module doc), keeping
/// count of the frames it drops.
pub fn read_w3da(root: &Path, dataset: &str, split: &str) -> Result<W3daSplit, DataError> {
    let mut out = W3daSplit::default();
    for vid in sorted_entries(&root.join(dataset).join(split))? {
        let raw = vid.join("raw_frames");
        if !raw.is_dir() {
            continue;
        }
        for frame in sorted_entries(&raw)? {
            let Some(stem) = frame.file_stem().map(|s| s.to_string_lossy().to_string()) else {
                continue;
            };
            let mut drop = |reason| {
                out.dropped.push(DroppedFrame {
                    frame: frame.clone(),
                    reason,
                })
            };
            let json = vid.join(format!("{stem}.json"));
            let Ok(text) = std::fs::read_to_string(&json) else {
                drop(DropReason::NoRecord);
                continue;
            };
            // A UTF-8 byte-order mark (Windows editors write one) is not JSON: skip it.
            let body = text.strip_prefix('\u{feff}').unwrap_or(&text);
            let mut de = serde_json::Deserializer::from_str(body);
            let record: W3daRecord =
                serde_path_to_error::deserialize(&mut de).map_err(|e| DataError::Json {
                    path: json.clone(),
                    field: e.path().to_string(),
                    problem: e.inner().to_string(),
                })?;
            let (image, gaze_map) = (
                root.join(&record.raw_frames),
                root.join(&record.gazemap_frames),
            );
            // Quirks of the loader: no "Reason" in the answer, empty text or missing files drop the frame.
            let reason = if !record.answers.contains("Reason") {
                Some(DropReason::NoReason)
            } else if record.questions.is_empty() {
                Some(DropReason::EmptyQuestion)
            } else if !image.is_file() {
                Some(DropReason::MissingImage)
            } else if !gaze_map.is_file() {
                Some(DropReason::MissingGazeMap)
            } else {
                None
            };
            if let Some(reason) = reason {
                drop(reason);
                continue;
            }
            out.frames.push(W3daFrame {
                json,
                image,
                gaze_map,
                record,
            });
        }
    }
    Ok(out)
}

/// The dropped frames counted by reason, in words: ``2 × no `Reason` in the answer, 1 × the
/// gaze map file is missing`` (empty when none was dropped).
pub fn describe_dropped(dropped: &[DroppedFrame]) -> String {
    let mut counts = std::collections::BTreeMap::new();
    for d in dropped {
        *counts.entry(d.reason).or_insert(0usize) += 1;
    }
    counts
        .iter()
        .map(|(reason, n)| format!("{n} × {reason}"))
        .collect::<Vec<_>>()
        .join(", ")
}
