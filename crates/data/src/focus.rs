//! Focus labels on their own: the category list and the `focus_labels.jsonl` file.
//!
//! What it is: the fixed list of focus categories in the order of the paper's Table 6
//! (App. A.3.1: vehicle, traffic light, stop sign, pedestrian, bicycle, other) with their
//! file names and printed names, and a JSON Lines file of reviewed labels,
//! one `{"token", "focus"[, "extra_foci"]}` object per labelled token (the extra foci, in
//! order, for the multi-focus variant; absent when there are none), that can be applied to any split
//! holding those tokens (the annotation export writes it beside `samples.jsonl`, so labels
//! travel without the NAVSIM data they annotate). Applying labels replaces every sample's
//! focus: labelled tokens get theirs, the others none, as the paper trains (scenes without a
//! focus keep plan and waypoints).
//! What it is not: the review itself (`focusdrive-annotate`).

use crate::error::DataError;
use crate::layout::{parse_jsonl, to_jsonl};
use crate::sample::{FocusCategory, FocusLabel, PlanningSample};
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};
use std::path::Path;

/// File of reviewed focus labels in an exported split folder.
pub const FOCUS_LABELS_FILE: &str = "focus_labels.jsonl";

impl FocusCategory {
    /// Every category, in the order of the paper's Table 6.
    pub const ALL: [FocusCategory; 6] = [
        FocusCategory::Vehicle,
        FocusCategory::TrafficLight,
        FocusCategory::StopSign,
        FocusCategory::Pedestrian,
        FocusCategory::Bicycle,
        FocusCategory::Other,
    ];

    /// The name used in files (`traffic_light`), as serde writes it.
    pub fn name(self) -> &'static str {
        match self {
            FocusCategory::Vehicle => "vehicle",
            FocusCategory::TrafficLight => "traffic_light",
            FocusCategory::StopSign => "stop_sign",
            FocusCategory::Pedestrian => "pedestrian",
            FocusCategory::Bicycle => "bicycle",
            FocusCategory::Other => "other",
        }
    }

    /// The printed name of Table 6 (`Traffic light`).
    pub fn label(self) -> &'static str {
        match self {
            FocusCategory::Vehicle => "Vehicle",
            FocusCategory::TrafficLight => "Traffic light",
            FocusCategory::StopSign => "Stop sign",
            FocusCategory::Pedestrian => "Pedestrian",
            FocusCategory::Bicycle => "Bicycle",
            FocusCategory::Other => "Other",
        }
    }

    /// The category of a file name, if it is one.
    pub fn from_name(name: &str) -> Option<FocusCategory> {
        FocusCategory::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// One reviewed label: the token it belongs to and its focus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FocusRecord {
    /// Sample token.
    pub token: String,
    /// The focus of that sample (the most relevant one).
    pub focus: FocusLabel,
    /// Further reviewed foci, in decreasing relevance (multi-focus; absent when empty).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra_foci: Vec<FocusLabel>,
}

/// Focus records as JSON Lines text (one line each, trailing newline).
pub fn focus_labels_to_jsonl(records: &[FocusRecord]) -> String {
    to_jsonl(records)
}

/// Parses and validates focus-label JSON Lines; `path` names the file in errors.
pub fn parse_focus_labels(text: &str, path: &Path) -> Result<Vec<FocusRecord>, DataError> {
    parse_jsonl(
        text,
        path,
        |r: &FocusRecord| &r.token,
        |r| {
            let all = std::iter::once(("focus", &r.focus))
                .chain(r.extra_foci.iter().map(|f| ("extra_foci[]", f)));
            for (name, f) in all {
                let location = f.object.location;
                if !location.iter().all(|v| (0.0..=1.0).contains(v)) {
                    return Err((
                        format!("{name}.object.location"),
                        format!("expected normalised coordinates in [0, 1], got {location:?}"),
                    ));
                }
            }
            Ok(())
        },
    )
}

/// Reads a focus-label file.
pub fn read_focus_labels(path: &Path) -> Result<Vec<FocusRecord>, DataError> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    parse_focus_labels(&text, path)
}

/// Sets every sample's foci from `records` (none where a token has no record) and returns
/// how many samples got one. A record whose token is not among the samples is an error
/// naming `source` (the label file) and the token; the samples are then left unchanged.
pub fn apply_focus_labels(
    samples: &mut [PlanningSample],
    records: &[FocusRecord],
    source: &Path,
) -> Result<usize, DataError> {
    let by_token: HashMap<&str, &FocusRecord> =
        records.iter().map(|r| (r.token.as_str(), r)).collect();
    let tokens: HashSet<&str> = samples.iter().map(|s| s.token.as_str()).collect();
    if let Some(r) = records.iter().find(|r| !tokens.contains(r.token.as_str())) {
        return Err(DataError::Token {
            path: source.to_path_buf(),
            token: r.token.clone(),
            problem: "has a focus label but no sample in the split".into(),
        });
    }
    let mut labelled = 0;
    for s in samples.iter_mut() {
        let record = by_token.get(s.token.as_str());
        s.focus = record.map(|r| r.focus.clone());
        s.extra_foci = record.map_or_else(Vec::new, |r| r.extra_foci.clone());
        labelled += usize::from(s.focus.is_some());
    }
    Ok(labelled)
}
