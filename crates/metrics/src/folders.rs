//! Evaluating a folder of predicted maps against a folder of ground truth, per scenario group,
//! as `focusdrive eval gaze` does.
//!
//! What it is: pairing ([`crate::dataset::pair_folders`]), the checks that stop an evaluation
//! before any map is scored (maps without a counterpart, keys no group rule matches), reading
//! and scoring every pair in parallel (pair `i` in key order draws AUC-Borji from
//! `seed + i`, [`crate::pair_seed`]), and the per-group [`DatasetMeans`] plus `All`.
//! What it is not: table rendering or file output (callers print and write).
//! Reference: LLada's `validate()` loop (means per group), `../shared/spec/gaze-metrics-and-data.md` §1.

use crate::dataset::{pair_folders, DatasetError, Groups};
use crate::{evaluate_pair, pair_seed, read_map, DatasetMeans, MeanReport, MetricOptions};
use crate::{NumpyLegacyRng, Scores};
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// How a folder pair is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FolderOptions {
    /// Metric definitions and AUC-Borji splits.
    pub metrics: MetricOptions,
    /// AUC-Borji seed of the first pair (in key order).
    pub seed: u32,
    /// Evaluation size (width, height), or `None` to score maps at their own size.
    pub size: Option<(usize, usize)>,
    /// Skip (and count) unmatched files and unreadable or unpairable maps instead of failing.
    pub allow_missing: bool,
}

impl Default for FolderOptions {
    /// The benchmark metrics at 256×256 (the W3DA loader's size), seed 0, nothing skipped.
    fn default() -> Self {
        Self {
            metrics: MetricOptions::default(),
            seed: 0,
            size: Some((256, 256)),
            allow_missing: false,
        }
    }
}

/// Why a folder evaluation stopped before producing means.
#[derive(Debug, thiserror::Error)]
pub enum FolderError {
    /// A folder could not be listed, or holds no map, or two files share a key.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// Maps without a counterpart (and `allow_missing` is off).
    #[error("{}", unmatched_message(pred_only, gt_only))]
    Unmatched {
        /// Predictions with no ground truth.
        pred_only: Vec<PathBuf>,
        /// Ground-truth maps with no prediction.
        gt_only: Vec<PathBuf>,
    },
    /// No prediction has a ground truth.
    #[error("no prediction in {} has a ground truth in {}", pred.display(), gt.display())]
    NoPairs {
        /// The prediction folder.
        pred: PathBuf,
        /// The ground-truth folder.
        gt: PathBuf,
    },
    /// Pairs whose key no group rule matches.
    #[error("{} map(s) match no prefix of the groups file (add a rule, or `* GROUP` for the rest):{}", files.len(), list_some(files))]
    Ungrouped {
        /// Their prediction files.
        files: Vec<PathBuf>,
    },
    /// Every pair failed to read or pair, so there are no means (even with `allow_missing`).
    #[error("no pair could be scored, so there are no means to report ({} unreadable or unpairable):{}", failures.len(), failures.iter().take(10).map(|e| format!("\n  {e}")).collect::<String>())]
    NothingScored {
        /// One message per pair (file and reason).
        failures: Vec<String>,
    },
    /// Pairs that could not be read or paired (and `allow_missing` is off).
    #[error("{} pair(s) could not be scored (pass --allow-missing to skip them):{}", failures.len(), failures.iter().take(10).map(|e| format!("\n  {e}")).collect::<String>())]
    Unscored {
        /// One message per pair (file and reason).
        failures: Vec<String>,
    },
}

fn list_some(paths: &[PathBuf]) -> String {
    let mut s: String = paths
        .iter()
        .take(10)
        .map(|p| format!("\n  {}", p.display()))
        .collect();
    if paths.len() > 10 {
        let _ = write!(s, "\n  … and {} more", paths.len() - 10);
    }
    s
}

fn unmatched_message(pred_only: &[PathBuf], gt_only: &[PathBuf]) -> String {
    let mut msg = String::from("maps without a counterpart (pass --allow-missing to skip them):");
    if !pred_only.is_empty() {
        let _ = write!(
            msg,
            "\n{} prediction(s) with no ground truth:{}",
            pred_only.len(),
            list_some(pred_only)
        );
    }
    if !gt_only.is_empty() {
        let _ = write!(
            msg,
            "\n{} ground truth map(s) with no prediction:{}",
            gt_only.len(),
            list_some(gt_only)
        );
    }
    msg
}

/// One scored pair.
#[derive(Debug, Clone, PartialEq)]
pub struct ScoredPair {
    /// Relative path without extension.
    pub key: String,
    /// Its group.
    pub group: String,
    /// The six metrics (NaN: left out of that metric's mean).
    pub scores: Scores,
}

/// The outcome of a folder evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct FolderReport {
    /// Scored pairs in key order.
    pub pairs: Vec<ScoredPair>,
    /// Means per group with at least one scored pair, in the groups' order, then `All`
    /// (unless the only group is already `All`).
    pub groups: Vec<(String, MeanReport)>,
    /// Pairs found (scored or not).
    pub paired: usize,
    /// Predictions with no ground truth (skipped with `allow_missing`).
    pub pred_only: Vec<PathBuf>,
    /// Ground-truth maps with no prediction (skipped with `allow_missing`).
    pub gt_only: Vec<PathBuf>,
    /// Pairs that could not be read or paired (skipped with `allow_missing`).
    pub failures: Vec<String>,
}

fn score_pair(
    pred: &Path,
    gt: &Path,
    options: &FolderOptions,
    seed: u32,
) -> Result<Scores, String> {
    let describe = |e: &dyn std::error::Error| {
        let mut text = e.to_string();
        let mut source = e.source();
        while let Some(s) = source {
            let _ = write!(text, ": {s}");
            source = s.source();
        }
        text
    };
    let p = read_map(pred, options.size).map_err(|e| describe(&e))?.0;
    let g = read_map(gt, options.size).map_err(|e| describe(&e))?.0;
    evaluate_pair(&p, &g, &options.metrics, &mut NumpyLegacyRng::new(seed))
        .map_err(|e| format!("{} vs {}: {e}", pred.display(), gt.display()))
}

/// Pairs `pred_root` with `gt_root`, checks the pairing and the groups, scores every pair in
/// parallel and averages per group.
pub fn evaluate_folders(
    pred_root: &Path,
    gt_root: &Path,
    groups: &Groups,
    options: &FolderOptions,
) -> Result<FolderReport, FolderError> {
    evaluate_folders_with_progress(pred_root, gt_root, groups, options, &|_, _| {})
}

/// [`evaluate_folders`], calling `on_pair(done, total)` from the worker threads as each pair is
/// scored (for progress; `total` is the number of pairs found).
pub fn evaluate_folders_with_progress(
    pred_root: &Path,
    gt_root: &Path,
    groups: &Groups,
    options: &FolderOptions,
    on_pair: &(dyn Fn(usize, usize) + Sync),
) -> Result<FolderReport, FolderError> {
    let pairing = pair_folders(pred_root, gt_root)?;
    let unmatched = !pairing.pred_only.is_empty() || !pairing.gt_only.is_empty();
    if unmatched && !options.allow_missing {
        return Err(FolderError::Unmatched {
            pred_only: pairing.pred_only,
            gt_only: pairing.gt_only,
        });
    }
    if pairing.pairs.is_empty() {
        return Err(FolderError::NoPairs {
            pred: pred_root.to_path_buf(),
            gt: gt_root.to_path_buf(),
        });
    }
    let mut group_of = Vec::with_capacity(pairing.pairs.len());
    let mut ungrouped = Vec::new();
    for (key, pred, _) in &pairing.pairs {
        match groups.group_of(key) {
            Some(g) => group_of.push(g.to_string()),
            None => ungrouped.push(pred.clone()),
        }
    }
    if !ungrouped.is_empty() {
        return Err(FolderError::Ungrouped { files: ungrouped });
    }
    let total = pairing.pairs.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let outcomes: Vec<Result<Scores, String>> = pairing
        .pairs
        .par_iter()
        .enumerate()
        .map(|(i, (_, pred, gt))| {
            let out = score_pair(pred, gt, options, pair_seed(options.seed, i));
            on_pair(
                done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1,
                total,
            );
            out
        })
        .collect();
    let failures: Vec<String> = outcomes
        .iter()
        .filter_map(|o| o.as_ref().err().cloned())
        .collect();
    if failures.len() == outcomes.len() {
        return Err(FolderError::NothingScored { failures });
    }
    if !failures.is_empty() && !options.allow_missing {
        return Err(FolderError::Unscored { failures });
    }
    let names = groups.names();
    let mut per_group = vec![DatasetMeans::new(); names.len()];
    let mut all = DatasetMeans::new();
    let mut pairs = Vec::new();
    for (((key, _, _), outcome), group) in pairing.pairs.iter().zip(&outcomes).zip(group_of) {
        let Ok(scores) = outcome else { continue };
        if let Some(gi) = names.iter().position(|n| *n == group) {
            per_group[gi].add(scores);
        }
        all.add(scores);
        pairs.push(ScoredPair {
            key: key.clone(),
            group,
            scores: *scores,
        });
    }
    let mut rows: Vec<(String, MeanReport)> = names
        .iter()
        .cloned()
        .zip(per_group.iter().map(DatasetMeans::report))
        .filter(|(_, r)| r.count > 0)
        .collect();
    if !(rows.len() == 1 && rows[0].0 == "All") {
        rows.push(("All".into(), all.report()));
    }
    Ok(FolderReport {
        pairs,
        groups: rows,
        paired: pairing.pairs.len(),
        pred_only: pairing.pred_only,
        gt_only: pairing.gt_only,
        failures,
    })
}
