//! Scoring a dataset: parallel per-token scoring, previous-frame pairing for extended comfort,
//! result lines and the dataset table.
//!
//! What it is: the one-stage navtest flow of `run_pdm_score_one_stage.py` — every token scored
//! independently (in parallel with rayon), EC filled in from the previous frame of the same log
//! (`infer_start_adjacent_mapping`: original frames sorted by start time, previous frame within
//! 0.55 s), then the per-column mean over valid rows (failed rows are NaN and skipped, as pandas'
//! `mean(skipna=True)` does). FocusDrive's own [`FailedRows::Zero`] instead counts a failed row
//! as 0, and a pair of consecutive frames with a failed frame as EC 0 ([`counted_value`]).
//! What it is not: the two-stage navhard aggregation.
//! Reference: `../shared/spec/navsim-pdm.md` §2.10 (pairing), §3.2.

use crate::comfort::extended_comfort;
use crate::geometry::Se2;
use crate::metrics::Version;
use crate::scene::SceneType;
use crate::score::{ScoreOptions, ScoreResult, Scorer};
use rayon::prelude::*;
use serde_json::{json, Map, Value};
use std::borrow::Borrow;

/// Largest start-time gap (s) between a frame and its previous frame.
pub(crate) const MAX_PAIR_GAP_S: f64 = 0.55;

/// One token's outcome.
#[derive(Debug, Clone)]
pub enum Row {
    /// Scored.
    Scored(Box<ScoreResult>),
    /// Not scored (missing trajectory or scoring error); counts as a NaN row.
    Failed {
        /// Scene token.
        token: String,
        /// Why.
        reason: String,
        /// v2: the frame has a previous frame in its log ([`previous_frames`]), so it is the
        /// current frame of a pair, which [`FailedRows::Zero`] scores EC 0.
        paired: bool,
    },
}

impl Row {
    /// The token.
    pub fn token(&self) -> &str {
        match self {
            Row::Scored(r) => &r.token,
            Row::Failed { token, .. } => token,
        }
    }
}

/// For each scorer (held as `Scorer`, `&Scorer`, `Arc<Scorer>`, …), the index of its previous
/// frame and the start-time gap (s), if any.
pub(crate) fn previous_frames_of<S: Borrow<Scorer>>(scorers: &[S]) -> Vec<Option<(usize, f64)>> {
    let scene = |i: usize| &scorers[i].borrow().scene().scene;
    let mut order: Vec<usize> = (0..scorers.len())
        .filter(|&i| scene(i).scene_type == SceneType::Original)
        .collect();
    order.sort_by(|&a, &b| {
        let (sa, sb) = (scene(a), scene(b));
        sa.log_name
            .cmp(&sb.log_name)
            .then(sa.timestamp_us.cmp(&sb.timestamp_us))
    });
    let mut prev = vec![None; scorers.len()];
    for w in order.windows(2) {
        let (p, c) = (scene(w[0]), scene(w[1]));
        if p.log_name == c.log_name {
            let gap = (c.timestamp_us - p.timestamp_us) as f64 * 1e-6;
            if gap <= MAX_PAIR_GAP_S {
                prev[w[1]] = Some((w[0], gap));
            }
        }
    }
    prev
}

/// Scores every scene with its trajectory (`None`: missing → failed row), in parallel, then (v2)
/// fills in extended comfort from the previous frame when both frames were scored, and marks
/// the pairs with a failed frame (`Row::Failed::paired`, [`ScoreResult::previous_failed`]).
pub fn score_all(
    scorers: &[Scorer],
    trajectories: &[Option<&[Se2]>],
    opts: ScoreOptions,
) -> Vec<Row> {
    score_all_with_progress(scorers, trajectories, opts, &|| {})
}

/// [`score_all`], calling `done` once per scored token (for a progress bar).
pub fn score_all_with_progress(
    scorers: &[Scorer],
    trajectories: &[Option<&[Se2]>],
    opts: ScoreOptions,
    done: &(dyn Fn() + Sync),
) -> Vec<Row> {
    score_rows(scorers, trajectories, opts, done)
}

/// [`score_all_with_progress`] over scorers held elsewhere (`&Scorer`, `Arc<Scorer>`, …), e.g.
/// scenes prepared once and scored in many batches.
pub fn score_rows<S: Borrow<Scorer> + Sync>(
    scorers: &[S],
    trajectories: &[Option<&[Se2]>],
    opts: ScoreOptions,
    done: &(dyn Fn() + Sync),
) -> Vec<Row> {
    let mut rows: Vec<Row> = scorers
        .par_iter()
        .zip(trajectories.par_iter())
        .map(|(s, t)| {
            let s: &Scorer = s.borrow();
            let token = s.scene().scene.token.clone();
            done();
            match t {
                None => Row::Failed {
                    token,
                    reason: "no trajectory for this token".to_string(),
                    paired: false,
                },
                Some(poses) => match s.score(poses, opts) {
                    Ok(r) => Row::Scored(Box::new(r)),
                    Err(e) => Row::Failed {
                        token,
                        reason: e.to_string(),
                        paired: false,
                    },
                },
            }
        })
        .collect();
    if opts.version == Version::V2 {
        let prev = previous_frames_of(scorers);
        let ecs: Vec<Option<f64>> = (0..rows.len())
            .map(|i| match (&rows[i], prev[i]) {
                (Row::Scored(cur), Some((j, gap))) => match &rows[j] {
                    Row::Scored(p) => extended_comfort(&p.states, &cur.states, gap),
                    Row::Failed { .. } => None,
                },
                _ => None,
            })
            .collect();
        let previous_failed: Vec<bool> = prev
            .iter()
            .map(|p| p.is_some_and(|(j, _)| matches!(rows[j], Row::Failed { .. })))
            .collect();
        for (i, (row, ec)) in rows.iter_mut().zip(ecs).enumerate() {
            match row {
                Row::Scored(r) => {
                    r.set_extended_comfort(ec);
                    r.previous_failed = previous_failed[i];
                }
                Row::Failed { paired, .. } => *paired = prev[i].is_some(),
            }
        }
    }
    rows
}

/// Column names of the result lines, as NAVSIM names them.
pub fn columns(version: Version) -> &'static [&'static str] {
    match version {
        Version::V1 => &["nc", "dac", "ddc", "ttc", "comfort", "ep", "pdms"],
        Version::V2 => &[
            "nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "ec", "epdms",
        ],
    }
}

/// The value of result column `col` ([`columns`]) of a scored row: `None` for `ec` without a
/// previous frame and for names that are no column.
pub fn column_value(r: &ScoreResult, col: &str) -> Option<f64> {
    match col {
        "ec" => r.ec,
        "pdms" | "epdms" => Some(r.score),
        _ => r.scores.get(col),
    }
}

/// The JSON result line of one row: `token`, `valid`, then the version's columns (`null` when
/// failed, and for `ec` without a previous frame).
pub fn result_line(row: &Row, version: Version) -> Value {
    let mut m = Map::new();
    m.insert("token".into(), json!(row.token()));
    m.insert("valid".into(), json!(matches!(row, Row::Scored(_))));
    for col in columns(version) {
        let v = match row {
            Row::Scored(r) => column_value(r, col),
            Row::Failed { .. } => None,
        };
        m.insert((*col).into(), v.map_or(Value::Null, |x| json!(x)));
    }
    if let Row::Failed { reason, .. } = row {
        m.insert("error".into(), json!(reason));
    }
    Value::Object(m)
}

/// How failed rows enter the dataset means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FailedRows {
    /// Left out of every mean (NAVSIM: `mean(skipna=True)` over `valid` rows).
    #[default]
    Skip,
    /// Counted as 0 in every column (a planner that produced no usable trajectory gets no
    /// credit), and a pair of consecutive frames of a log with a failed frame scores EC 0:
    /// in the failed frame's row, and in the next frame's (whose EPDMS then takes that 0).
    /// EC stays undefined for a frame without a previous frame, failed or not.
    Zero,
}

/// The dataset table: mean of every column over the valid rows (EC over the rows that have one).
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Version.
    pub version: Version,
    /// Rows in total.
    pub rows: usize,
    /// Failed rows (skipped in the means, or counted as 0 — see `failed_rows`).
    pub failed: usize,
    /// How failed rows entered the means.
    pub failed_rows: FailedRows,
    /// `(column, mean, count)` in column order; the mean is NaN when no row has the column.
    pub means: Vec<(&'static str, f64, usize)>,
}

impl Summary {
    /// The mean of column `col` (NaN when the table has no such column or no row has it).
    pub fn mean_of(&self, col: &str) -> f64 {
        self.means
            .iter()
            .find(|m| m.0 == col)
            .map_or(f64::NAN, |m| m.1)
    }
}

/// Builds the dataset table, failed rows skipped (NAVSIM's means).
pub fn summarize(rows: &[Row], version: Version) -> Summary {
    summarize_with(rows, version, FailedRows::Skip)
}

/// What `row` contributes to the mean of column `col` under `failed_rows` (`None`: nothing):
/// a scored row its value ([`column_value`]); under [`FailedRows::Zero`] a failed row 0 (in
/// `ec` only when it has a previous frame), and a scored row whose previous frame failed EC 0
/// and its EPDMS with that 0 ([`ScoreResult::score_with_extended_comfort`]).
pub fn counted_value(row: &Row, col: &str, failed_rows: FailedRows) -> Option<f64> {
    match (row, failed_rows) {
        (Row::Scored(s), FailedRows::Zero) if s.previous_failed => match col {
            "ec" => Some(0.0),
            "epdms" => Some(s.score_with_extended_comfort(Some(0.0))),
            _ => column_value(s, col),
        },
        (Row::Scored(s), _) => column_value(s, col),
        (Row::Failed { paired, .. }, FailedRows::Zero) => (col != "ec" || *paired).then_some(0.0),
        (Row::Failed { .. }, FailedRows::Skip) => None,
    }
}

/// Builds the dataset table with failed rows entering the means as `failed_rows` says
/// ([`counted_value`]).
pub fn summarize_with(rows: &[Row], version: Version, failed_rows: FailedRows) -> Summary {
    let failed = rows
        .iter()
        .filter(|r| matches!(r, Row::Failed { .. }))
        .count();
    let means = columns(version)
        .iter()
        .map(|col| {
            let vals: Vec<f64> = rows
                .iter()
                .filter_map(|r| counted_value(r, col, failed_rows))
                .collect();
            let mean = if vals.is_empty() {
                f64::NAN
            } else {
                vals.iter().sum::<f64>() / vals.len() as f64
            };
            (*col, mean, vals.len())
        })
        .collect();
    Summary {
        version,
        rows: rows.len(),
        failed,
        failed_rows,
        means,
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = match self.version {
            Version::V1 => "PDMS (v1.1)",
            Version::V2 => "EPDMS (v2)",
        };
        let counted = match self.failed_rows {
            FailedRows::Skip => "",
            FailedRows::Zero => " (counted as 0)",
        };
        writeln!(
            f,
            "{name}: {} tokens, {} scored, {} failed{counted}",
            self.rows,
            self.rows - self.failed,
            self.failed
        )?;
        writeln!(f, "{:<8} {:>10} {:>7}", "metric", "mean", "n")?;
        for (col, mean, n) in &self.means {
            writeln!(f, "{:<8} {:>10.4} {:>7}", col, mean, n)?;
        }
        Ok(())
    }
}
