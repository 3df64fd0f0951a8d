//! The experiment's report: the paper's tables over seeds, paired differences, the claims.
//!
//! What it is: [`Report::new`] reduces the per-seed results to
//! - the claims table (one row per claim and metric: the paper's difference, ours with its
//!   paired bootstrap interval, the verdict — [`crate::claims`]), printed first;
//! - Table 1 (gaze model vs centre bias, the six metrics, mean [95 % t-interval] over seeds);
//! - Tables 2 and 3 (every PDMS and EPDMS column of every row, mean [interval] over seeds);
//! - Table 4 (SFT → RFT per planner, with the paired difference);
//! - Table 5 (the SFT variants);
//! - the GRPO stages' sampled reward (first vs last fifth of the steps) and focus rates;
//!
//! rendered as Markdown ([`Report::markdown`], also what the CLI prints) and JSON
//! ([`Report::json`], every number with the recipe). Scores are printed in per cent (× 100),
//! as the paper's tables.
//! What it is not: the runner ([`crate::runner`]).

use crate::claims::{paper_claims, verdict, ClaimSpec, Metric, Verdict};
use crate::recipe::{PlannerSpec, Recipe};
use crate::runner::{PlanScores, SeedResult};
use crate::stats::{mean_interval, paired_bootstrap, Interval};
use focusdrive_pdm::metrics::Version;
use focusdrive_train::plan::eval::{EPDMS_COLUMNS, PDMS_COLUMNS};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// The bootstrap's seed (fixed: the same results give the same intervals).
const BOOTSTRAP_SEED: u32 = 20_261_224;

/// One claim's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClaimRow {
    /// The claim.
    pub spec: ClaimSpec,
    /// Our difference `better − worse` (scores, not points) with its paired interval.
    pub ours: Interval,
    /// What the interval says.
    pub verdict: Verdict,
}

/// One row of a table over seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableRow {
    /// The row.
    pub row: String,
    /// Per column `(key, mean [interval] over seeds)`.
    pub columns: Vec<(String, Interval)>,
}

/// One planner's SFT → RFT change (Table 4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageChange {
    /// The SFT row.
    pub sft: String,
    /// The RFT row.
    pub rft: String,
    /// `(metric, SFT over seeds, RFT over seeds, paired RFT − SFT)`.
    pub metrics: Vec<(Metric, Interval, Interval, Interval)>,
}

/// One GRPO stage over seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GrpoSummary {
    /// The RFT row.
    pub row: String,
    /// Mean sampled reward of the first fifth of the steps, over seeds.
    pub reward_first: Interval,
    /// Mean sampled reward of the last fifth of the steps, over seeds.
    pub reward_last: Interval,
    /// `last − first` per seed, over seeds.
    pub reward_gain: Interval,
    /// Share of sampled completions that parsed, mean over every step, over seeds.
    pub parse_rate: Interval,
    /// Share of groups skipped, mean over every step, over seeds.
    pub skipped: Interval,
    /// Greedy PDMS on the first training scenes before GRPO (the SFT model), over seeds.
    pub train_before: Interval,
    /// The same after GRPO, over seeds.
    pub train_after: Interval,
    /// navtest focus rate of the SFT model, over seeds.
    pub focus_sft: Interval,
    /// navtest focus rate of the RFT model, over seeds.
    pub focus_rft: Interval,
}

/// The report of an experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// What ran.
    pub recipe: Recipe,
    /// The claims, in order.
    pub claims: Vec<ClaimRow>,
    /// Table 1: the gaze model and the centre bias.
    pub gaze: Vec<TableRow>,
    /// Table 2: PDMS columns.
    pub pdms: Vec<TableRow>,
    /// Table 3: EPDMS columns.
    pub epdms: Vec<TableRow>,
    /// Does a planner read the scene? Displacement from the human trajectory per row
    /// (`ade`, `fde` in metres, `distinct` share of scenes, `final_x_corr`), over seeds.
    pub displacement: Vec<TableRow>,
    /// Table 4: SFT → RFT.
    pub stages: Vec<StageChange>,
    /// Table 5: the SFT variants (rows of Tables 2–3 that are SFT models).
    pub ablation: Vec<String>,
    /// The GRPO stages.
    pub grpo: Vec<GrpoSummary>,
    /// navtest scenes per seed.
    pub test_scenes: Vec<usize>,
    /// Scenes per seed whose EC was measured.
    pub ec_scenes: Vec<usize>,
    /// Every seed's results.
    pub seeds: Vec<SeedResult>,
    /// Seconds the run took (this process).
    pub seconds: f64,
}

/// The six gaze metrics as `(key, label)`.
const GAZE_COLUMNS: [(&str, &str); 6] = [
    ("kld", "KLdiv↓"),
    ("cc", "CC↑"),
    ("sim", "SIM↑"),
    ("auc_j", "AUC-J↑"),
    ("auc_b", "AUC-B↑"),
    ("nss", "NSS↑"),
];

/// The displacement diagnostic's columns as `(key, label)`.
const DISPLACEMENT_COLUMNS: [(&str, &str); 4] = [
    ("ade", "ADE (m)"),
    ("fde", "FDE (m)"),
    ("distinct", "distinct"),
    ("final_x_corr", "r"),
];

fn displacement_value(p: &PlanScores, key: &str) -> f64 {
    let d = &p.displacement;
    let share = |k: usize| {
        if d.scenes == 0 {
            f64::NAN
        } else {
            k as f64 / d.scenes as f64
        }
    };
    match key {
        "ade" => d.ade,
        "fde" => d.fde,
        "distinct" => Some(share(d.distinct)),
        _ => d.final_x_corr,
    }
    .unwrap_or(f64::NAN)
}

fn gaze_value(m: &focusdrive_metrics::MeanReport, key: &str) -> f64 {
    match key {
        "kld" => m.kld,
        "cc" => m.cc,
        "sim" => m.sim,
        "auc_j" => m.auc_j,
        "auc_b" => m.auc_b,
        _ => m.nss,
    }
}

fn find<'a>(seed: &'a SeedResult, row: &str) -> Option<&'a PlanScores> {
    seed.plans.iter().find(|p| p.row == row)
}

/// Per-seed per-scene pairs of `better` and `worse` on `metric`, or `None` when a seed lacks
/// one of the rows.
fn pairs(seeds: &[SeedResult], spec: &ClaimSpec) -> Option<Vec<Vec<(f64, f64)>>> {
    seeds
        .iter()
        .map(|s| match spec.metric {
            Metric::GazeCc => {
                let g = s.gaze.as_ref()?;
                Some(g.per_frame_cc.clone())
            }
            Metric::Pdms | Metric::Epdms => {
                let (a, b) = (find(s, &spec.better)?, find(s, &spec.worse)?);
                let pick = |p: &PlanScores| match spec.metric {
                    Metric::Pdms => p.per_scene_pdms.clone(),
                    _ => p.per_scene_epdms.clone(),
                };
                Some(pick(a).into_iter().zip(pick(b)).collect())
            }
        })
        .collect()
}

/// Mean of a vector's values from `from` to `to` (fractions of its length), NaNs left out.
fn mean_part(v: &[f64], from: f64, to: f64) -> f64 {
    let n = v.len() as f64;
    let (a, b) = (
        (from * n).floor() as usize,
        ((to * n).ceil() as usize).max(1),
    );
    let part: Vec<f64> = v[a.min(v.len())..b.min(v.len())]
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    if part.is_empty() {
        f64::NAN
    } else {
        part.iter().sum::<f64>() / part.len() as f64
    }
}

/// The mean [interval] over seeds of one value per seed.
fn over_seeds(results: &[SeedResult], f: &dyn Fn(&SeedResult) -> f64) -> Interval {
    mean_interval(&results.iter().map(f).collect::<Vec<_>>())
}

/// The claims table: every claim whose rows every seed has, with its paired bootstrap.
fn claim_rows(results: &[SeedResult], reps: usize) -> Vec<ClaimRow> {
    paper_claims()
        .into_iter()
        .filter_map(|spec| {
            let p = pairs(results, &spec)?;
            let ours = paired_bootstrap(&p, reps, BOOTSTRAP_SEED);
            Some(ClaimRow {
                verdict: verdict(&ours),
                spec,
                ours,
            })
        })
        .collect()
}

/// Table 1: the gaze model and the centre bias (empty unless every seed has a gaze stage).
fn gaze_table(results: &[SeedResult]) -> Vec<TableRow> {
    if results.is_empty() || results.iter().any(|s| s.gaze.is_none()) {
        return Vec::new();
    }
    [
        (crate::claims::rows::GAZE_MODEL, true),
        (crate::claims::rows::CENTRE_BIAS, false),
    ]
    .iter()
    .map(|(row, model)| TableRow {
        row: row.to_string(),
        columns: GAZE_COLUMNS
            .iter()
            .map(|(key, _)| {
                let v = over_seeds(results, &|s| {
                    let g = s.gaze.as_ref().expect("checked above");
                    gaze_value(if *model { &g.model } else { &g.centre_bias }, key)
                });
                (key.to_string(), v)
            })
            .collect(),
    })
    .collect()
}

/// The planner rows, in the first seed's order.
fn plan_rows(results: &[SeedResult]) -> Vec<String> {
    results
        .first()
        .map(|s| s.plans.iter().map(|p| p.row.clone()).collect())
        .unwrap_or_default()
}

/// A table of one row per planner row: the column `key`s, each `value(scores, key)` over seeds
/// (NaN for a seed without the row).
fn plan_table<'k>(
    results: &[SeedResult],
    rows: &[String],
    keys: impl Iterator<Item = &'k str> + Clone,
    value: &dyn Fn(&PlanScores, &str) -> f64,
) -> Vec<TableRow> {
    rows.iter()
        .map(|row| TableRow {
            row: row.clone(),
            columns: keys
                .clone()
                .map(|key| {
                    let v = over_seeds(results, &|s| {
                        find(s, row).map_or(f64::NAN, |p| value(p, key))
                    });
                    (key.to_string(), v)
                })
                .collect(),
        })
        .collect()
}

/// Tables 2 and 3: `cols` of `version` for every row.
fn score_table(
    results: &[SeedResult],
    rows: &[String],
    version: Version,
    cols: &[(&str, &str)],
) -> Vec<TableRow> {
    plan_table(
        results,
        rows,
        cols.iter().map(|(_, key)| *key),
        &|p, key| p.mean(version, key),
    )
}

/// Does a planner read the scene: the displacement columns for every row.
fn displacement_table(results: &[SeedResult], rows: &[String]) -> Vec<TableRow> {
    plan_table(
        results,
        rows,
        DISPLACEMENT_COLUMNS.iter().map(|(key, _)| *key),
        &displacement_value,
    )
}

/// Table 4: SFT → RFT of every planner with a GRPO stage, with the paired difference.
fn stage_changes(results: &[SeedResult], specs: &[PlannerSpec], reps: usize) -> Vec<StageChange> {
    specs
        .iter()
        .filter(|s| s.grpo)
        .map(|spec| {
            let (sft, rft) = (spec.row.clone(), spec.rft_row());
            let metrics = [Metric::Pdms, Metric::Epdms]
                .into_iter()
                .map(|metric| {
                    let (version, key) = match metric {
                        Metric::Pdms => (Version::V1, "pdms"),
                        _ => (Version::V2, "epdms"),
                    };
                    let side = |row: &str| {
                        over_seeds(results, &|s| {
                            find(s, row).map_or(f64::NAN, |p| p.mean(version, key))
                        })
                    };
                    let claim = ClaimSpec {
                        claim: String::new(),
                        better: rft.clone(),
                        worse: sft.clone(),
                        metric,
                        paper: None,
                    };
                    let diff = pairs(results, &claim)
                        .map(|p| paired_bootstrap(&p, reps, BOOTSTRAP_SEED))
                        .unwrap_or(Interval {
                            mean: f64::NAN,
                            lo: f64::NAN,
                            hi: f64::NAN,
                            n: 0,
                        });
                    (metric, side(&sft), side(&rft), diff)
                })
                .collect();
            StageChange { sft, rft, metrics }
        })
        .collect()
}

/// The GRPO stages: sampled reward (first vs last fifth), parse and skip rates, greedy training
/// PDMS before and after, and the focus rates.
fn grpo_summaries(results: &[SeedResult], specs: &[PlannerSpec]) -> Vec<GrpoSummary> {
    specs
        .iter()
        .filter(|s| s.grpo)
        .map(|spec| {
            let rft = spec.rft_row();
            let trace = |s: &SeedResult| s.grpo.iter().find(|g| g.row == rft).cloned();
            let by = |f: &dyn Fn(&crate::runner::GrpoTrace) -> f64| {
                over_seeds(results, &|s| trace(s).map_or(f64::NAN, |t| f(&t)))
            };
            let plan = |row: &str, f: &dyn Fn(&PlanScores) -> Option<f64>| {
                over_seeds(results, &|s| find(s, row).and_then(f).unwrap_or(f64::NAN))
            };
            GrpoSummary {
                row: rft.clone(),
                reward_first: by(&|t| mean_part(&t.reward, 0.0, 0.2)),
                reward_last: by(&|t| mean_part(&t.reward, 0.8, 1.0)),
                reward_gain: by(&|t| {
                    mean_part(&t.reward, 0.8, 1.0) - mean_part(&t.reward, 0.0, 0.2)
                }),
                parse_rate: by(&|t| mean_part(&t.parse_rate, 0.0, 1.0)),
                skipped: by(&|t| mean_part(&t.skipped, 0.0, 1.0)),
                train_before: plan(&spec.row, &|p| p.train_pdms),
                train_after: plan(&rft, &|p| p.train_pdms),
                focus_sft: plan(&spec.row, &|p| p.focus_rate),
                focus_rft: plan(&rft, &|p| p.focus_rate),
            }
        })
        .collect()
}

/// Scenes of a seed whose EC was measured (the most of any planner).
fn ec_scenes(s: &SeedResult) -> usize {
    s.plans.iter().map(|p| p.ec_scenes).max().unwrap_or(0)
}

impl Report {
    /// The report of `recipe`'s per-seed `results`.
    pub fn new(recipe: &Recipe, results: Vec<SeedResult>, seconds: f64) -> Self {
        let reps = recipe.bootstrap_replicates;
        let rows = plan_rows(&results);
        let specs = recipe
            .plan
            .as_ref()
            .map_or(&[][..], |p| p.planners.as_slice());
        Self {
            recipe: recipe.clone(),
            claims: claim_rows(&results, reps),
            gaze: gaze_table(&results),
            pdms: score_table(&results, &rows, Version::V1, &PDMS_COLUMNS),
            epdms: score_table(&results, &rows, Version::V2, &EPDMS_COLUMNS),
            displacement: displacement_table(&results, &rows),
            stages: stage_changes(&results, specs, reps),
            ablation: specs.iter().map(|s| s.row.clone()).collect(),
            grpo: grpo_summaries(&results, specs),
            test_scenes: results.iter().map(|s| s.test_scenes).collect(),
            ec_scenes: results.iter().map(ec_scenes).collect(),
            seeds: results,
            seconds,
        }
    }

    /// The report as JSON (every number, with the recipe).
    pub fn json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or_default()
    }

    /// The report as Markdown (module doc).
    pub fn markdown(&self) -> String {
        let mut md = String::new();
        let r = &self.recipe;
        let seeds: Vec<String> = r.seeds.iter().map(u64::to_string).collect();
        let _ = writeln!(md, "# FocusDrive {} report\n", r.name);
        let planners = r.plan.as_ref().map_or(String::new(), |p| {
            format!(
                " ({}-wide, {}-layer planners)",
                p.planner_hidden, p.planner_layers
            )
        });
        let _ = writeln!(
            md,
            "Seeds {} (world and training); {} scenes per world, navtest {} scenes per seed ({} with EC measured); tiny Qwen3-VL models{} trained from noise on CPU with demo budgets (not the paper's); GRPO's rules are the paper's (library presets) except its budgets (steps, G, learning rate). Intervals: 95 % Student-t over seeds for means; paired bootstrap over scenes (stratified by seed, {} replicates) for differences. {:.0} s.\n",
            seeds.join(", "),
            r.world.scenes,
            join(&self.test_scenes),
            join(&self.ec_scenes),
            planners,
            r.bootstrap_replicates,
            self.seconds
        );
        if !self.claims.is_empty() {
            let _ = writeln!(md, "## The paper's claims\n");
            let _ = writeln!(
                md,
                "| claim | metric | paper Δ | ours Δ [95 % CI] | verdict |\n|---|---|---:|---:|---|"
            );
            for c in &self.claims {
                let scale = if c.spec.metric == Metric::GazeCc {
                    1.0
                } else {
                    100.0
                };
                let digits = if c.spec.metric == Metric::GazeCc {
                    3
                } else {
                    1
                };
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | **{}** |",
                    c.spec.claim,
                    c.spec.metric.label(),
                    c.spec.paper.map_or("–".into(), |p| format!("{p:+.1}")),
                    c.ours.display_signed(scale, digits),
                    c.verdict.word()
                );
            }
            md.push('\n');
        }
        if !self.gaze.is_empty() {
            let _ = writeln!(md, "## Table 1 — gaze (test split, All)\n");
            let header: Vec<&str> = GAZE_COLUMNS.iter().map(|c| c.1).collect();
            table(&mut md, &header, &self.gaze, 1.0, 3);
        }
        if !self.pdms.is_empty() {
            let _ = writeln!(md, "## Table 2 — PDMS (NAVSIM v1.1, navtest)\n");
            let header: Vec<&str> = PDMS_COLUMNS.iter().map(|c| c.0).collect();
            table(&mut md, &header, &self.pdms, 100.0, 1);
            let _ = writeln!(md, "## Table 3 — EPDMS (NAVSIM v2, navtest)\n");
            let header: Vec<&str> = EPDMS_COLUMNS.iter().map(|c| c.0).collect();
            table(&mut md, &header, &self.epdms, 100.0, 1);
            let _ = writeln!(
                md,
                "## Does a planner read the scene? Distance from the human trajectory\n"
            );
            let _ = writeln!(
                md,
                "Not a NAVSIM metric: ADE / FDE are the mean L2 distance (m) over the 8 poses and at the 4-s pose of the parsed scenes; *distinct* is the number of distinct trajectories (to the centimetre) per scene compared, 1.00 when every scene has its own; *r* is the correlation of the 4-s forward position with the human's. A planner near r = 0 with few distinct trajectories writes one template whatever the scene.\n"
            );
            let header: Vec<&str> = DISPLACEMENT_COLUMNS.iter().map(|c| c.1).collect();
            table(&mut md, &header, &self.displacement, 1.0, 2);
        }
        if !self.stages.is_empty() {
            let _ = writeln!(md, "## Table 4 — SFT → RFT\n");
            let _ = writeln!(
                md,
                "| planner | metric | SFT | RFT | RFT − SFT [95 % CI] |\n|---|---|---:|---:|---:|"
            );
            for s in &self.stages {
                for (metric, sft, rft, d) in &s.metrics {
                    let _ = writeln!(
                        md,
                        "| {} | {} | {} | {} | {} |",
                        s.sft.trim_end_matches(" SFT"),
                        metric.label(),
                        sft.display(100.0, 1),
                        rft.display(100.0, 1),
                        d.display_signed(100.0, 1)
                    );
                }
            }
            md.push('\n');
        }
        if self.ablation.len() > 2 {
            let _ = writeln!(md, "## Table 5 — focus representations under SFT\n");
            let _ = writeln!(md, "| method | PDMS | EPDMS |\n|---|---:|---:|");
            for row in &self.ablation {
                let get = |t: &[TableRow], key: &str| {
                    t.iter()
                        .find(|r| &r.row == row)
                        .and_then(|r| r.columns.iter().find(|c| c.0 == key))
                        .map_or("–".into(), |c| c.1.display(100.0, 1))
                };
                let _ = writeln!(
                    md,
                    "| {row} | {} | {} |",
                    get(&self.pdms, "pdms"),
                    get(&self.epdms, "epdms")
                );
            }
            md.push('\n');
        }
        if !self.grpo.is_empty() {
            let _ = writeln!(md, "## GRPO\n");
            let _ = writeln!(
                md,
                "| stage | sampled reward, first fifth | last fifth | gain | sampled completions parsed (%) | groups skipped (%) | greedy PDMS on training scenes, before → after | navtest focus rate (%), SFT → RFT |\n|---|---:|---:|---:|---:|---:|---:|---:|"
            );
            for g in &self.grpo {
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {} | {} | {} → {} | {} → {} |",
                    g.row,
                    g.reward_first.display(1.0, 3),
                    g.reward_last.display(1.0, 3),
                    g.reward_gain.display_signed(1.0, 3),
                    g.parse_rate.display(100.0, 0),
                    g.skipped.display(100.0, 0),
                    g.train_before.display(1.0, 3),
                    g.train_after.display(1.0, 3),
                    g.focus_sft.display(100.0, 0),
                    g.focus_rft.display(100.0, 0),
                );
            }
            md.push('\n');
        }
        md
    }
}

fn join(v: &[usize]) -> String {
    v.iter().map(usize::to_string).collect::<Vec<_>>().join("/")
}

fn table(md: &mut String, header: &[&str], rows: &[TableRow], scale: f64, digits: usize) {
    let _ = writeln!(md, "| method | {} |", header.join(" | "));
    let _ = writeln!(md, "|---|{}", "---:|".repeat(header.len()));
    for r in rows {
        let cells: Vec<String> = r
            .columns
            .iter()
            .map(|(_, v)| v.display(scale, digits))
            .collect();
        let _ = writeln!(md, "| {} | {} |", r.row, cells.join(" | "));
    }
    md.push('\n');
}
