//! Export: the split with its reviewed focus labels, ready for planning SFT.
//!
//! What it is: `ROOT2/<split>/` in the planning layout of `focusdrive-data` — the input
//! split's samples with `focus` set from the accepted reviews and cleared everywhere else
//! (those scenes keep plan and waypoint supervision, as in the paper), its PDM scenes
//! copied byte for byte and its images hard-linked (copied where linking fails), plus
//! `focus_labels.jsonl` (the labels alone, applicable to any copy of the split) and the
//! statistics as `focus_stats.txt`, `.json` and `.png`.
//!
//! A label's location is the centre of the selected cell on the sample's own grid (34×60 at
//! 1920×1080), so `PatchGrid::cell_of_normalised` gives the annotator's cell back; its box
//! is the chosen candidate's, or the cell's when the annotator marked an unproposed
//! object; rule, score, TTC and field come from the candidate (`annotator`, 0 otherwise).
//! A review decides up to K foci per scene in order: the first is the sample's `focus`, the
//! further ones its `extra_foci` (the multi-focus variant's further spans), each made as
//! above; a scene reviewed with one focus has no `extra_foci`, so single-focus exports are
//! byte for byte what they were, and the input split's own extra foci are cleared with its
//! other labels.
//! The folder is built beside the target and renamed into place once complete and read back
//! by the split reader; on any error it is removed and the target is untouched.
//! What it is not: the statistics themselves ([`crate::stats`]).

use crate::error::AnnotateError;
use crate::stats::Statistics;
use crate::store::{ReviewedFocus, Store};
use focusdrive_data::focus::{
    apply_focus_labels, focus_labels_to_jsonl, FocusRecord, FOCUS_LABELS_FILE,
};
use focusdrive_data::layout::{read_split, samples_to_jsonl, SAMPLES_FILE, SCENES_FILE};
use focusdrive_data::sample::{FocusLabel, ObjectLabel};
use focusdrive_data::PlanningSample;
use focusdrive_format::PatchGrid;
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Component, Path, PathBuf};

/// Rule and object token of labels marked without a candidate.
pub const ANNOTATOR_RULE: &str = "annotator";

/// What an export wrote.
#[derive(Debug, Clone, Serialize)]
pub struct ExportReport {
    /// The split folder written.
    pub out_dir: PathBuf,
    /// Samples written.
    pub samples: usize,
    /// Samples with a focus label.
    pub labelled: usize,
    /// The statistics.
    pub stats: Statistics,
}

/// The focus label of one reviewed focus of `sample`.
pub fn focus_label(
    sample: &PlanningSample,
    label: &ReviewedFocus,
) -> Result<FocusLabel, AnnotateError> {
    let bad = |field: &str, problem: String| AnnotateError::Sample {
        token: sample.token.clone(),
        field: field.into(),
        problem,
    };
    let grid = PatchGrid::for_image(sample.image_width, sample.image_height)
        .map_err(|e| bad("image_width", e.to_string()))?;
    let (u, v) = grid.cell_centre_normalised(label.cell).map_err(|e| {
        bad(
            "focus cell",
            format!("{e} (was the image resized since screening?)"),
        )
    })?;
    let candidate = label.candidate.as_ref().map(|c| &c.candidate);
    let image_box = match candidate.and_then(|c| c.image_box) {
        Some(b) => b,
        None => {
            let b = grid
                .cell_box(label.cell)
                .map_err(|e| bad("focus cell", e.to_string()))?;
            [b.x0, b.y0, b.x1, b.y1]
        }
    };
    Ok(FocusLabel {
        object: ObjectLabel {
            token: candidate.map_or(ANNOTATOR_RULE.into(), |c| c.object_key.clone()),
            category: label.category,
            description: label.description.clone(),
            relative_position: candidate.map_or(String::new(), |c| c.relative_position.clone()),
            image_box,
            location: [u, v],
        },
        rule: candidate.map_or(ANNOTATOR_RULE.into(), |c| c.rule.clone()),
        risk: candidate.map_or(0.0, |c| c.score),
        ttc_s: candidate.and_then(|c| c.ttc_s),
        safety_field: candidate.and_then(|c| c.safety_field).unwrap_or(0.0),
    })
}

fn check_relative(token: &str, rel: &str) -> Result<(), AnnotateError> {
    let ok = !rel.is_empty()
        && Path::new(rel)
            .components()
            .all(|c| matches!(c, Component::Normal(_)));
    if ok {
        Ok(())
    } else {
        Err(AnnotateError::Sample {
            token: token.into(),
            field: "image".into(),
            problem: format!("`{rel}` must be a path inside the split folder"),
        })
    }
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), AnnotateError> {
    std::fs::write(path, bytes).map_err(|e| AnnotateError::io(path, e))
}

/// Writes the folder's contents into `dir` (which exists and is empty).
fn fill(
    dir: &Path,
    source: &Path,
    samples: &[PlanningSample],
    records: &[FocusRecord],
    stats: &Statistics,
) -> Result<(), AnnotateError> {
    write_file(
        &dir.join(SAMPLES_FILE),
        samples_to_jsonl(samples).as_bytes(),
    )?;
    let scenes_src = source.join(SCENES_FILE);
    std::fs::copy(&scenes_src, dir.join(SCENES_FILE))
        .map_err(|e| AnnotateError::io(&scenes_src, e))?;
    for s in samples {
        check_relative(&s.token, &s.image)?;
        let (from, to) = (source.join(&s.image), dir.join(&s.image));
        if let Some(parent) = to.parent() {
            std::fs::create_dir_all(parent).map_err(|e| AnnotateError::io(parent, e))?;
        }
        if std::fs::hard_link(&from, &to).is_err() {
            std::fs::copy(&from, &to).map_err(|e| AnnotateError::io(&from, e))?;
        }
    }
    write_file(
        &dir.join(FOCUS_LABELS_FILE),
        focus_labels_to_jsonl(records).as_bytes(),
    )?;
    write_file(&dir.join("focus_stats.txt"), stats.to_text().as_bytes())?;
    // Plain data: the statistics always serialise.
    let json = serde_json::to_string_pretty(stats).unwrap_or_default();
    write_file(&dir.join("focus_stats.json"), json.as_bytes())?;
    write_file(
        &dir.join("focus_stats.png"),
        &crate::chart::render_png(stats),
    )?;
    // The reader's checks (tokens pair, images exist) on what was written.
    read_split(dir)?;
    Ok(())
}

/// Exports `split` of the data root `data` with the accepted labels of `store` to
/// `out/<split>`; an existing target is replaced only when `overwrite` is set.
pub fn export(
    store: &Store,
    data: &Path,
    split: &str,
    out: &Path,
    overwrite: bool,
) -> Result<ExportReport, AnnotateError> {
    store.require_split(split)?;
    let source = data.join(split);
    let target = out.join(split);
    if target.exists() && !overwrite {
        return Err(AnnotateError::Output {
            path: target,
            problem: "already exists (pass --overwrite to replace it)".into(),
        });
    }
    if source.canonicalize().ok() == target.canonicalize().ok() {
        return Err(AnnotateError::Output {
            path: target,
            problem: "is the input split itself; export to another folder".into(),
        });
    }
    let mut input = read_split(&source)?;
    let outcomes = store.scene_outcomes(split)?;
    let positions: HashMap<&str, usize> = input
        .samples
        .iter()
        .enumerate()
        .map(|(i, s)| (s.token.as_str(), i))
        .collect();
    let mut records = Vec::new();
    for o in &outcomes {
        let Some(&i) = positions.get(o.token.as_str()) else {
            return Err(AnnotateError::Sample {
                token: o.token.clone(),
                field: "token".into(),
                problem: format!(
                    "was screened into split `{split}` but is not in {}",
                    source.display()
                ),
            });
        };
        if let Some(label) = &o.label {
            let sample = &input.samples[i];
            records.push(FocusRecord {
                token: o.token.clone(),
                focus: focus_label(sample, &label.focus)?,
                extra_foci: label
                    .extra_foci
                    .iter()
                    .map(|f| focus_label(sample, f))
                    .collect::<Result<_, _>>()?,
            });
        }
    }
    let labels_path = out.join(split).join(FOCUS_LABELS_FILE);
    let labelled = apply_focus_labels(&mut input.samples, &records, &labels_path)?;
    let stats = Statistics::compute(store, split)?;
    std::fs::create_dir_all(out).map_err(|e| AnnotateError::io(out, e))?;
    let partial = out.join(format!(".{split}.partial-{}", std::process::id()));
    if partial.exists() {
        std::fs::remove_dir_all(&partial).map_err(|e| AnnotateError::io(&partial, e))?;
    }
    std::fs::create_dir(&partial).map_err(|e| AnnotateError::io(&partial, e))?;
    if let Err(e) = fill(&partial, &source, &input.samples, &records, &stats) {
        let _ = std::fs::remove_dir_all(&partial);
        return Err(e);
    }
    let replaced = out.join(format!(".{split}.replaced-{}", std::process::id()));
    if target.exists() {
        std::fs::rename(&target, &replaced).map_err(|e| AnnotateError::io(&target, e))?;
    }
    if let Err(e) = std::fs::rename(&partial, &target) {
        let _ = std::fs::rename(&replaced, &target);
        let _ = std::fs::remove_dir_all(&partial);
        return Err(AnnotateError::io(&target, e));
    }
    if replaced.exists() {
        std::fs::remove_dir_all(&replaced).map_err(|e| AnnotateError::io(&replaced, e))?;
    }
    tracing::info!(out = %target.display(), labelled, "exported");
    Ok(ExportReport {
        out_dir: target,
        samples: input.samples.len(),
        labelled,
        stats,
    })
}
