//! The FocusDrive experiment runner: the paper's tables as an experiment over seeds.
//!
//! A [`Recipe`] says what runs — the synthetic world of each seed, the gaze stage (Table 1),
//! the planners of Tables 2–5 (reference warm-up, SFT, GRPO), their budgets and the seeds;
//! [`run`] trains and evaluates everything through the library's one training loop
//! ([`focusdrive_train::runs`]) and one plan / gaze evaluation, reusing finished runs; a
//! [`Report`] reduces the per-seed results to the tables with 95 % intervals over seeds, paired
//! bootstrap intervals of every difference the paper claims, and a verdict per claim
//! ([`claims`]): *holds*, *reversed* or *not resolved*. [`write_report`] writes `report.md`,
//! `report.json` and the pictures. `focusdrive demo` ([`Recipe::demo`]) and `focusdrive
//! reproduce` ([`Recipe::reproduce`]) only build a recipe and print the report.
//!
//! Reference: the paper's Tables 1–5 (`../shared/paper/focusdrive.tex`); the intervals follow
//! SciPy / NumPy ([`stats`], golden-tested by `tools/golden/intervals.py`).
//!
//! ```no_run
//! use focusdrive_experiment::{run, write_report, Quiet, Recipe, Report};
//! # fn main() -> focusdrive_experiment::Result<()> {
//! let mut recipe = Recipe::demo();
//! recipe.seeds = vec![0, 1];
//! let out = std::path::Path::new("experiment");
//! let results = run(&recipe, out, &Quiet)?;
//! let report = Report::new(&recipe, results, 0.0);
//! for claim in &report.claims {
//!     println!("{}: {}", claim.spec.claim, claim.verdict.word());
//! }
//! write_report(&report, out)?;
//! # Ok(()) }
//! ```
#![deny(missing_docs)]

pub mod claims;
mod error;
mod pictures;
pub mod recipe;
mod report;
mod runner;
pub mod stats;

pub use error::{ExperimentError, Result};
pub use recipe::{GazeStage, PlanStages, PlannerSpec, Recipe, WorldSettings};
pub use report::{ClaimRow, GrpoSummary, Report, StageChange, TableRow};
pub use runner::{
    run, GazeScores, GrpoTrace, Observer, PlanScores, Quiet, SeedResult, StageStart, RECIPE_FILE,
};

use std::path::{Path, PathBuf};

/// Writes `report.md`, `report.json`, `deltas.png` (Table 4's and Table 5's differences as bars
/// with their intervals) and, with GRPO stages, `grpo.png` (per stage a row: the sampled reward
/// per step, one line per seed, over the SFT model's greedy PDMS; each seed's navtest EPDMS and
/// PDMS, SFT beside RFT) into `out`; returns the files written.
pub fn write_report(report: &Report, out: &Path) -> Result<Vec<PathBuf>> {
    use focusdrive_train::runs::write_atomic;
    let mut written = Vec::new();
    let md = out.join("report.md");
    error::in_run(out, write_atomic(&md, report.markdown().as_bytes()))?;
    written.push(md);
    let json = out.join("report.json");
    let text = serde_json::to_string_pretty(&report.json()).unwrap_or_default() + "\n";
    error::in_run(out, write_atomic(&json, text.as_bytes()))?;
    written.push(json);
    let mut panels = Vec::new();
    for metric in [claims::Metric::Epdms, claims::Metric::Pdms] {
        let stage_bars: Vec<(String, stats::Interval)> = report
            .stages
            .iter()
            .filter_map(|s| {
                let m = s.metrics.iter().find(|m| m.0 == metric)?;
                Some((s.sft.trim_end_matches(" SFT").to_string(), m.3))
            })
            .collect();
        if !stage_bars.is_empty() {
            panels.push(pictures::DeltaPanel {
                title: format!("Table 4: RFT - SFT, {} points", metric.label()),
                bars: stage_bars,
            });
        }
        let ablation: Vec<(String, stats::Interval)> = report
            .claims
            .iter()
            .filter(|c| c.spec.metric == metric && c.spec.claim.contains("Table 5"))
            .map(|c| (short(&c.spec.claim), c.ours))
            .collect();
        if !ablation.is_empty() {
            panels.push(pictures::DeltaPanel {
                title: format!("Table 5 claims, {} points", metric.label()),
                bars: ablation,
            });
        }
    }
    if !panels.is_empty() {
        let path = out.join("deltas.png");
        pictures::delta_bars(&panels, &path)?;
        written.push(path);
    }
    if !report.grpo.is_empty() {
        let path = out.join("grpo.png");
        pictures::grpo_rewards(report, &path)?;
        written.push(path);
    }
    Ok(written)
}

/// A claim's short label for a bar: its first words.
fn short(claim: &str) -> String {
    claim
        .split(" (")
        .next()
        .unwrap_or(claim)
        .replace("patch references", "patch")
        .replace("reference warm-up helps FocusDrive", "warm-up")
        .replace("patch prototype > learned reference ID", "proto>ID")
}
