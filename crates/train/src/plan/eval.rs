//! Plan evaluation: greedy decoding of every scene, parsing, and NAVSIM scoring in process —
//! the PDMS table (Table 2's columns) and the EPDMS table (Table 3's), with reference rows.
//!
//! What it is: App. A.3.3's protocol — deterministic decoding, one trajectory per scene, no
//! sampling, best-of-N or reranking — scored by `focusdrive-pdm` exactly as `focusdrive pdm
//! score` scores a trajectory file: PDMS with NAVSIM v1.1's scorer, EPDMS with v2's, the human
//! filter on and the issue-#151 aggregation, extended comfort paired over consecutive frames of
//! a log. A completion without a single readable waypoint is never dropped: its scene has no
//! trajectory and **counts as 0** in every column of both tables, and a pair of consecutive
//! frames with such a scene scores EC 0 (in both frames' rows; the next frame's EPDMS takes
//! that 0) — [`FailedRows::Zero`]; `pdm score --allow-missing --failed-as-zero` on the
//! written trajectory file prints the same tables. Reference rows (human, constant velocity,
//! PDM-Closed) are scored on the same scenes.
//! What it is not: decoding itself ([`super::predict`]) or file writing (the CLI writes what
//! [`PlanEval`] renders).

use super::data::PlanSet;
use super::displacement::{displacement, Displacement};
use super::predict::{predict_batch, DecodeSettings, ParseOutcome, PlanPrediction};
use crate::error::{Result, TrainError};
use focusdrive_format::Waypoint;
use focusdrive_model::FocusDriveModel;
use focusdrive_pdm::baseline::{trajectory, Agent};
use focusdrive_pdm::dataset::{
    counted_value, result_line, score_all, summarize_with, FailedRows, Row, Summary,
};
use focusdrive_pdm::geometry::Se2;
use focusdrive_pdm::metrics::Version;
use focusdrive_pdm::prepare::PreparedScene;
use focusdrive_pdm::scene::TrajectoryLine;
use focusdrive_pdm::score::{ScoreOptions, Scorer};
use rayon::prelude::*;
use serde::Serialize;
use serde_json::{json, Map, Value};
use std::fmt::Write as _;

/// The columns of the paper's Table 2 (PDMS, NAVSIM v1): label and scorer column.
pub const PDMS_COLUMNS: [(&str, &str); 6] = [
    ("NC", "nc"),
    ("DAC", "dac"),
    ("TTC", "ttc"),
    ("Comf.", "comfort"),
    ("EP", "ep"),
    ("PDMS", "pdms"),
];

/// The columns of the paper's Table 3 (EPDMS, NAVSIM v2): label and scorer column.
pub const EPDMS_COLUMNS: [(&str, &str); 10] = [
    ("NC", "nc"),
    ("DAC", "dac"),
    ("DDC", "ddc"),
    ("TLC", "tlc"),
    ("EP", "ep"),
    ("TTC", "ttc"),
    ("LK", "lk"),
    ("HC", "hc"),
    ("EC", "ec"),
    ("EPDMS", "epdms"),
];

/// How often completions parsed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Rates {
    /// Scenes decoded.
    pub scenes: usize,
    /// All 8 waypoints read.
    pub parsed: usize,
    /// 1–7 waypoints read (padded).
    pub padded: usize,
    /// No waypoint read (scored as 0).
    pub unparseable: usize,
    /// A focus span emitted.
    pub focus: usize,
    /// Focus spans emitted in all (the per-scene counts summed; multi-focus writes several).
    pub foci: usize,
    /// Scenes with more than one focus span.
    pub multi_focus: usize,
}

impl Rates {
    /// Counts the outcomes of `predictions`.
    pub fn of(predictions: &[PlanPrediction]) -> Self {
        let mut r = Rates {
            scenes: predictions.len(),
            ..Rates::default()
        };
        for p in predictions {
            match p.outcome {
                ParseOutcome::Parsed => r.parsed += 1,
                ParseOutcome::Padded { .. } => r.padded += 1,
                ParseOutcome::Unparseable { .. } => r.unparseable += 1,
            }
            let count = p.focus_count();
            r.focus += usize::from(count > 0);
            r.foci += count;
            r.multi_focus += usize::from(count > 1);
        }
        r
    }

    /// Share of scenes with a trajectory (parsed or padded).
    pub fn parse_rate(&self) -> f64 {
        (self.parsed + self.padded) as f64 / self.scenes.max(1) as f64
    }

    /// Share of scenes with a focus span.
    pub fn focus_rate(&self) -> f64 {
        self.focus as f64 / self.scenes.max(1) as f64
    }

    /// Mean focus spans per scene.
    pub fn mean_foci(&self) -> f64 {
        self.foci as f64 / self.scenes.max(1) as f64
    }
}

/// One row of the tables: a method's PDMS and EPDMS summaries.
#[derive(Debug, Clone)]
pub struct MethodRow {
    /// Row label.
    pub label: String,
    /// PDMS (v1) summary.
    pub pdms: Summary,
    /// EPDMS (v2) summary.
    pub epdms: Summary,
    /// Distance of the trajectories from the human's (a diagnostic, not a NAVSIM column).
    pub displacement: Displacement,
}

/// The outcome of a plan evaluation.
#[derive(Debug, Clone)]
pub struct PlanEval {
    /// One prediction per scene, in split order.
    pub predictions: Vec<PlanPrediction>,
    /// Per-scene PDMS rows.
    pub v1: Vec<Row>,
    /// Per-scene EPDMS rows.
    pub v2: Vec<Row>,
    /// The model's row, then the reference rows.
    pub methods: Vec<MethodRow>,
    /// Parse and focus rates.
    pub rates: Rates,
}

/// The scorers of the first `n` scenes of `set` (each prepared once, in parallel).
pub fn scorers(set: &PlanSet, n: usize) -> Result<Vec<Scorer>> {
    set.split.scenes[..n]
        .par_iter()
        .map(|s| {
            PreparedScene::new(s.clone())
                .map(Scorer::new)
                .map_err(|source| TrainError::Scene {
                    token: s.token.clone(),
                    source,
                })
        })
        .collect()
}

/// Greedy predictions of the first `n` samples of `set`, `decode.batch` scenes per batch;
/// `on_scene` is called as each one finishes.
pub fn decode_scenes(
    model: &FocusDriveModel,
    set: &PlanSet,
    n: usize,
    decode: DecodeSettings,
    on_scene: &(dyn Fn() + Sync),
) -> Result<Vec<PlanPrediction>> {
    let indices: Vec<usize> = (0..n).collect();
    let mut out = Vec::with_capacity(n);
    for chunk in indices.chunks(decode.batch.max(1)) {
        out.extend(predict_batch(model, set, chunk, decode)?);
        chunk.iter().for_each(|_| on_scene());
    }
    Ok(out)
}

/// The ego-frame poses of waypoints, as the scorer takes them.
pub fn poses(waypoints: &[Waypoint]) -> Vec<Se2> {
    waypoints
        .iter()
        .map(|w| Se2::new(w.x, w.y, w.heading))
        .collect()
}

fn method_row(
    label: &str,
    set: &PlanSet,
    scorers: &[Scorer],
    trajectories: &[Option<&[Se2]>],
) -> (MethodRow, Vec<Row>, Vec<Row>) {
    let v1 = score_all(scorers, trajectories, ScoreOptions::new(Version::V1));
    let v2 = score_all(scorers, trajectories, ScoreOptions::new(Version::V2));
    let row = MethodRow {
        label: label.to_string(),
        pdms: summarize_with(&v1, Version::V1, FailedRows::Zero),
        epdms: summarize_with(&v2, Version::V2, FailedRows::Zero),
        displacement: displacement(&set.split.scenes[..trajectories.len()], trajectories),
    };
    (row, v1, v2)
}

/// Scores `predictions` (of the first scenes of `set`, in order) as `label`, and with
/// `baselines` the human, constant-velocity and PDM-Closed rows on the same scenes.
pub fn score_predictions(
    set: &PlanSet,
    label: &str,
    predictions: Vec<PlanPrediction>,
    baselines: bool,
) -> Result<PlanEval> {
    let n = predictions.len();
    let scorers = scorers(set, n)?;
    let own: Vec<Option<Vec<Se2>>> = predictions
        .iter()
        .map(|p| p.parsed.as_ref().map(|c| poses(&c.waypoints)))
        .collect();
    let refs: Vec<Option<&[Se2]>> = own.iter().map(|t| t.as_deref()).collect();
    let (model_row, v1, v2) = method_row(label, set, &scorers, &refs);
    let mut methods = vec![model_row];
    if baselines {
        for (name, agent) in [
            ("Human", Agent::Human),
            ("Constant velocity", Agent::ConstantVelocity),
            ("PDM-Closed", Agent::PdmClosed),
        ] {
            let lines: Vec<Option<TrajectoryLine>> = set.split.scenes[..n]
                .iter()
                .map(|s| trajectory(agent, s).ok())
                .collect();
            let refs: Vec<Option<&[Se2]>> = lines
                .iter()
                .map(|l| l.as_ref().map(|l| l.poses.as_slice()))
                .collect();
            methods.push(method_row(name, set, &scorers, &refs).0);
        }
    }
    Ok(PlanEval {
        rates: Rates::of(&predictions),
        predictions,
        v1,
        v2,
        methods,
    })
}

/// Decodes and scores the first `limit` scenes of `set` (all when `None`).
pub fn evaluate_plans(
    model: &FocusDriveModel,
    set: &PlanSet,
    label: &str,
    decode: DecodeSettings,
    limit: Option<usize>,
    baselines: bool,
    on_scene: &(dyn Fn() + Sync),
) -> Result<PlanEval> {
    let n = limit.unwrap_or(set.len()).min(set.len());
    let predictions = decode_scenes(model, set, n, decode, on_scene)?;
    score_predictions(set, label, predictions, baselines)
}

/// A table in the paper's layout: one row per method, values in percent with one decimal
/// (`–` where a column has no value, e.g. EC without consecutive frames).
pub fn render_table(title: &str, columns: &[(&str, &str)], rows: &[(&str, &Summary)]) -> String {
    let width = rows
        .iter()
        .map(|r| r.0.chars().count())
        .max()
        .unwrap_or(6)
        .max(6);
    let mut s = format!("{title}\n{:<width$}", "Method");
    for (label, _) in columns {
        let _ = write!(s, " {label:>6}");
    }
    s.push('\n');
    for (name, summary) in rows {
        let _ = write!(s, "{name:<width$}");
        for (_, col) in columns {
            let v = summary.mean_of(col);
            if v.is_finite() {
                let _ = write!(s, " {:>6.1}", 100.0 * v);
            } else {
                let _ = write!(s, " {:>6}", "–");
            }
        }
        s.push('\n');
    }
    s
}

/// The paper's Table-4 layout: per training stage (`Supervised fine-tuning`, `Reinforcement
/// fine-tuning`), the text-CoT baseline's row and FocusDrive's, PDMS and EPDMS ×100 with
/// FocusDrive's Δ over the baseline of the same stage.
pub fn render_stage_table(stages: &[(&str, &MethodRow, &MethodRow)]) -> String {
    let width = stages
        .iter()
        .flat_map(|(stage, b, f)| {
            [
                stage.chars().count(),
                b.label.chars().count(),
                f.label.chars().count(),
            ]
        })
        .max()
        .unwrap_or(6)
        .max(6);
    let mut s = format!(
        "{:<width$} {:>6} {:>6} {:>6} {:>6}\n",
        "Method", "PDMS", "Δ", "EPDMS", "Δ"
    );
    let cell = |v: f64| {
        if v.is_finite() {
            format!("{:>6.1}", 100.0 * v)
        } else {
            format!("{:>6}", "–")
        }
    };
    let delta = |v: f64| {
        if v.is_finite() {
            format!("{:>+6.1}", 100.0 * v)
        } else {
            format!("{:>6}", "–")
        }
    };
    for (stage, baseline, focus) in stages {
        let _ = writeln!(s, "{stage}");
        let (bp, be) = (
            baseline.pdms.mean_of("pdms"),
            baseline.epdms.mean_of("epdms"),
        );
        let (fp, fe) = (focus.pdms.mean_of("pdms"), focus.epdms.mean_of("epdms"));
        let _ = writeln!(
            s,
            "{:<width$} {} {:>6} {} {:>6}",
            baseline.label,
            cell(bp),
            "–",
            cell(be),
            "–"
        );
        let _ = writeln!(
            s,
            "{:<width$} {} {} {} {}",
            focus.label,
            cell(fp),
            delta(fp - bp),
            cell(fe),
            delta(fe - be)
        );
    }
    s
}

fn summary_json(s: &Summary) -> Value {
    let mut m = Map::new();
    for (col, v, n) in &s.means {
        m.insert(
            (*col).into(),
            json!({"mean": if v.is_finite() { json!(v) } else { Value::Null }, "n": n}),
        );
    }
    json!({"rows": s.rows, "failed": s.failed, "means": m})
}

impl PlanEval {
    fn rows_of(&self, pick: fn(&MethodRow) -> &Summary) -> Vec<(&str, &Summary)> {
        self.methods
            .iter()
            .map(|m| (m.label.as_str(), pick(m)))
            .collect()
    }

    /// The note under both tables: how unparseable completions were counted.
    pub fn note(&self) -> String {
        let r = &self.rates;
        // Only completions with several spans (multi-focus) add the counts.
        let multi = if r.multi_focus > 0 {
            format!(
                " ({} with more than one; {} spans in all, {:.2} per scene)",
                r.multi_focus,
                r.foci,
                r.mean_foci()
            )
        } else {
            String::new()
        };
        format!(
            "{} scenes: {} parsed, {} padded (fewer than 8 waypoints), {} unparseable (counted as 0 in every column), {} with a focus span{multi}\n",
            r.scenes, r.parsed, r.padded, r.unparseable, r.focus
        )
    }

    /// Table 2's layout (PDMS) with the note, then the scorer's own summary of the model row
    /// (what `pdm score --version v1 --allow-missing --failed-as-zero` prints).
    pub fn pdms_text(&self) -> String {
        let table = render_table(
            "PDMS (NAVSIM v1.1)",
            &PDMS_COLUMNS,
            &self.rows_of(|m| &m.pdms),
        );
        format!("{table}{}\n{}", self.note(), self.methods[0].pdms)
    }

    /// Table 3's layout (EPDMS, human filter, #151 aggregation) with the note, then the scorer's
    /// own summary of the model row.
    pub fn epdms_text(&self) -> String {
        let table = render_table(
            "EPDMS (NAVSIM v2, human filter, #151 aggregation)",
            &EPDMS_COLUMNS,
            &self.rows_of(|m| &m.epdms),
        );
        format!("{table}{}\n{}", self.note(), self.methods[0].epdms)
    }

    /// Everything as one JSON document.
    pub fn to_json(&self) -> Value {
        let methods: Vec<Value> = self
            .methods
            .iter()
            .map(|m| json!({"label": m.label, "pdms": summary_json(&m.pdms), "epdms": summary_json(&m.epdms), "displacement": m.displacement}))
            .collect();
        json!({
            "rates": self.rates,
            "parse_rate": self.rates.parse_rate(),
            "focus_rate": self.rates.focus_rate(),
            "mean_foci": self.rates.mean_foci(),
            "unparseable_counted_as": 0,
            "methods": methods,
        })
    }

    /// The model's per-scene values of column `col` under `version`, as the tables count them
    /// ([`counted_value`] under [`FailedRows::Zero`]: a failed or unparseable scene 0, a pair
    /// with one EC 0; NaN where a scene has no such value, e.g. EC without a previous frame).
    pub fn per_scene(&self, version: Version, col: &str) -> Vec<f64> {
        let rows = match version {
            Version::V1 => &self.v1,
            Version::V2 => &self.v2,
        };
        rows.iter()
            .map(|r| counted_value(r, col, FailedRows::Zero).unwrap_or(f64::NAN))
            .collect()
    }

    /// One JSON line per scene: the prediction and both result lines.
    pub fn rows_jsonl(&self) -> String {
        let mut out = String::new();
        for ((p, r1), r2) in self.predictions.iter().zip(&self.v1).zip(&self.v2) {
            let line = json!({
                "token": p.token,
                "completion": p.completion,
                "generated_tokens": p.generated_tokens,
                "outcome": p.outcome,
                "focus": p.parsed.as_ref().and_then(|c| c.focus.as_ref()),
                "extra_foci": p.parsed.as_ref().map_or(&[][..], |c| &c.extra_foci),
                "focus_count": p.focus_count(),
                "focus_cell": p.focus_cell,
                "waypoints": p.parsed.as_ref().map(|c| &c.waypoints),
                "pdms": result_line(r1, Version::V1),
                "epdms": result_line(r2, Version::V2),
            });
            out.push_str(&line.to_string());
            out.push('\n');
        }
        out
    }

    /// The trajectories of the parsed scenes as a `pdm score` input file.
    pub fn trajectories_jsonl(&self) -> String {
        let mut out = String::new();
        for p in &self.predictions {
            if let Some(c) = &p.parsed {
                let line = TrajectoryLine {
                    token: p.token.clone(),
                    poses: poses(&c.waypoints),
                };
                out.push_str(&line.to_json_line());
                out.push('\n');
            }
        }
        out
    }
}
