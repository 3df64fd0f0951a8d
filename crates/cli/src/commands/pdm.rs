//! `focusdrive pdm …`: the NAVSIM PDM scorer (PDMS v1.1, EPDMS v2) and its reference agents.
//!
//! Glue over `focusdrive-pdm`: parses arguments into validated options, reads the scene and
//! trajectory JSONL files (`../shared/spec/pdm-scene-format.md`), scores in parallel, prints the
//! dataset table and writes result lines atomically. Whenever a token failed, stderr gets the
//! failure reasons with their counts; a run that scored no token at all exits with an error
//! (after writing `--out`, whose rows say why each token failed).

use crate::output::{check_not_input, check_output_file, counted, write_atomic, Progress};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use focusdrive_pdm::baseline::{trajectory, Agent};
use focusdrive_pdm::dataset::{
    result_line, score_all_with_progress, summarize_with, FailedRows, Row,
};
use focusdrive_pdm::geometry::Se2;
use focusdrive_pdm::metrics::Version;
use focusdrive_pdm::prepare::PreparedScene;
use focusdrive_pdm::sampling::{Sampling, NAVSIM_HORIZON_S, NAVSIM_INTERVAL_S};
use focusdrive_pdm::scene::{read_scenes_numbered, read_trajectories};
use focusdrive_pdm::score::{ScoreOptions, Scorer};
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::PathBuf;

/// PDM scorer subcommands.
#[derive(Debug, Subcommand)]
pub enum PdmCommand {
    /// Score trajectories against PDM scenes; prints the dataset table.
    // `--version` selects the scorer here, so the propagated version flag is switched off.
    #[command(disable_version_flag = true)]
    Score(ScoreArgs),
    /// Write the trajectories of a standard reference agent for every scene.
    Baseline(BaselineArgs),
}

/// Scorer version on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum VersionArg {
    /// PDMS (NAVSIM v1.1).
    V1,
    /// EPDMS (NAVSIM v2).
    V2,
}

/// Arguments of `pdm score`.
#[derive(Debug, Args)]
pub struct ScoreArgs {
    /// Scene file (JSONL, one PDM scene per line).
    #[arg(long)]
    scenes: PathBuf,
    /// Trajectory file (JSONL, `{"token", "poses"}` per line).
    #[arg(long)]
    trajectories: PathBuf,
    /// PDMS (v1) or EPDMS (v2).
    #[arg(long, value_enum, default_value = "v2")]
    version: VersionArg,
    /// Seconds between the trajectories' poses (the first lies one interval after t0), as in
    /// NAVSIM's `TrajectorySampling`; they are resampled to the scorer's 0.1 s grid as NAVSIM
    /// does. 0.1 for 10 Hz poses.
    #[arg(long, value_name = "SECONDS", default_value_t = NAVSIM_INTERVAL_S)]
    interval: f64,
    /// Seconds the poses span: every trajectory must have horizon / interval poses (NAVSIM's
    /// `Trajectory`); `any` takes any number, as NAVSIM's `pdm_score` does.
    #[arg(long, value_name = "SECONDS|any", default_value = "4", value_parser = parse_horizon)]
    horizon: Horizon,
    /// v2: aggregate EPDMS as NAVSIM did before issue #151 was fixed (unfiltered final score).
    #[arg(long = "pre-151")]
    pre_151: bool,
    /// Write one JSON result line per token here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Score tokens without a trajectory as failed (NaN) rows instead of stopping.
    #[arg(long)]
    allow_missing: bool,
    /// Count failed rows as 0 in every column of the table, and a pair of consecutive frames with
    /// a failed frame as EC 0, instead of leaving them out of the means (NAVSIM's); `plan eval`
    /// counts unparseable completions this way.
    #[arg(long)]
    failed_as_zero: bool,
}

/// `--horizon`: seconds, or any.
#[derive(Debug, Clone, Copy)]
pub struct Horizon(Option<f64>);

fn parse_horizon(text: &str) -> Result<Horizon, String> {
    if text == "any" {
        return Ok(Horizon(None));
    }
    text.parse::<f64>().map(|h| Horizon(Some(h))).map_err(|_| {
        format!("expected seconds (NAVSIM's: {NAVSIM_HORIZON_S}) or `any`, got `{text}`")
    })
}

/// Reference agent on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum AgentArg {
    /// Constant speed straight ahead.
    ConstantVelocity,
    /// The scene's PDM-Closed reference.
    PdmClosed,
    /// The logged human.
    Human,
}

/// Arguments of `pdm baseline`.
#[derive(Debug, Args)]
pub struct BaselineArgs {
    /// Scene file (JSONL).
    #[arg(long)]
    scenes: PathBuf,
    /// Which agent.
    #[arg(long, value_enum)]
    agent: AgentArg,
    /// Output trajectory file (JSONL).
    #[arg(long)]
    out: PathBuf,
}

/// Runs a `pdm` subcommand.
pub fn run(cmd: PdmCommand) -> Result<()> {
    match cmd {
        PdmCommand::Score(args) => score(args),
        PdmCommand::Baseline(args) => baseline(args),
    }
}

fn score(args: ScoreArgs) -> Result<()> {
    let sampling = Sampling::new(args.interval, args.horizon.0).map_err(|e| {
        anyhow::anyhow!(
            "--interval {} --horizon {}: {e}",
            args.interval,
            args.horizon.0.map_or("any".to_string(), |h| h.to_string())
        )
    })?;
    let opts = ScoreOptions {
        version: match args.version {
            VersionArg::V1 => Version::V1,
            VersionArg::V2 => Version::V2,
        },
        pre_151: args.pre_151,
        sampling,
    };
    if opts.pre_151 && opts.version == Version::V1 {
        bail!("--pre-151 applies to EPDMS (--version v2) only");
    }
    if let Some(out) = &args.out {
        check_output_file(out, "--out")?;
    }
    check_not_input(
        &[("--out", args.out.as_deref())],
        &[
            ("--scenes", args.scenes.as_path()),
            ("--trajectories", args.trajectories.as_path()),
        ],
    )?;
    let scenes = read_scenes_numbered(&args.scenes).context("reading scenes")?;
    let trajs = read_trajectories(&args.trajectories).context("reading trajectories")?;
    for t in &trajs {
        sampling.check(t.poses.len()).map_err(|e| {
            anyhow::anyhow!(
                "{}: token `{}`: {e} (--interval {} --horizon {})",
                args.trajectories.display(),
                t.token,
                args.interval,
                args.horizon.0.map_or("any".to_string(), |h| h.to_string())
            )
        })?;
    }
    let by_token: HashMap<&str, &[Se2]> = trajs
        .iter()
        .map(|t| (t.token.as_str(), t.poses.as_slice()))
        .collect();
    let mut missing = 0usize;
    let mut lookup: Vec<Option<&[Se2]>> = Vec::with_capacity(scenes.len());
    for (line, s) in &scenes {
        let t = by_token.get(s.token.as_str()).copied();
        if t.is_none() {
            if !args.allow_missing {
                bail!(
                    "{} line {line}: field `token`: scene `{}` has no trajectory in {}; pass --allow-missing to score it as failed",
                    args.scenes.display(),
                    s.token,
                    args.trajectories.display()
                );
            }
            missing += 1;
        }
        lookup.push(t);
    }
    let extra = trajs.len() - (scenes.len() - missing);
    if extra > 0 {
        tracing::warn!(
            "{} no scene and {} ignored",
            counted(extra as u64, "trajectory has", "trajectories have"),
            if extra == 1 { "is" } else { "are" }
        );
    }
    let preparing = Progress::new(scenes.len() as u64, "preparing");
    let scenes_path = args.scenes.display().to_string();
    let scorers: Vec<Scorer> = scenes
        .into_par_iter()
        .map(|(line, s)| {
            let prepared = PreparedScene::new(s)
                .map(Scorer::new)
                .with_context(|| format!("{scenes_path} line {line}"));
            preparing.inc();
            prepared
        })
        .collect::<Result<_>>()?;
    preparing.finish();
    let scoring = Progress::new(scorers.len() as u64, "scoring");
    let rows = score_all_with_progress(&scorers, &lookup, opts, &|| scoring.inc());
    scoring.finish();
    for r in &rows {
        if let Row::Failed { token, reason, .. } = r {
            tracing::info!("token {token} failed: {reason}");
        }
    }
    if let Some(out) = &args.out {
        let mut text = String::new();
        for r in &rows {
            text.push_str(&result_line(r, opts.version).to_string());
            text.push('\n');
        }
        write_atomic(out, text.as_bytes())
            .with_context(|| format!("writing results to {}", out.display()))?;
        println!(
            "wrote {} to {}",
            counted(rows.len() as u64, "result line", "result lines"),
            out.display()
        );
    }
    let policy = if args.failed_as_zero {
        FailedRows::Zero
    } else {
        FailedRows::Skip
    };
    let summary = summarize_with(&rows, opts.version, policy);
    if summary.rows > summary.failed {
        print!("{summary}");
    }
    if missing > 0 {
        println!(
            "{} no trajectory and {} scored as failed",
            counted(missing as u64, "token had", "tokens had"),
            if missing == 1 { "was" } else { "were" }
        );
    }
    let reasons = failure_reasons(&rows);
    if !reasons.is_empty() {
        eprintln!(
            "{} of {} failed:",
            counted(summary.failed as u64, "token", "tokens"),
            summary.rows
        );
        for (reason, n) in &reasons {
            eprintln!("  {n} × {reason}");
        }
    }
    if summary.rows == summary.failed {
        bail!(
            "no token was scored ({} in {}){}",
            counted(summary.rows as u64, "scene", "scenes"),
            args.scenes.display(),
            if summary.rows == 0 {
                ": the scene file holds no scene"
            } else {
                ": see the failure reasons above"
            }
        );
    }
    Ok(())
}

/// The distinct failure reasons with their counts, most frequent first (ties in first-seen
/// order).
fn failure_reasons(rows: &[Row]) -> Vec<(String, usize)> {
    let mut counts: Vec<(String, usize)> = Vec::new();
    for r in rows {
        if let Row::Failed { reason, .. } = r {
            match counts.iter_mut().find(|(k, _)| k == reason) {
                Some((_, n)) => *n += 1,
                None => counts.push((reason.clone(), 1)),
            }
        }
    }
    counts.sort_by_key(|c| std::cmp::Reverse(c.1));
    counts
}

fn baseline(args: BaselineArgs) -> Result<()> {
    let agent = match args.agent {
        AgentArg::ConstantVelocity => Agent::ConstantVelocity,
        AgentArg::PdmClosed => Agent::PdmClosed,
        AgentArg::Human => Agent::Human,
    };
    check_output_file(&args.out, "--out")?;
    check_not_input(
        &[("--out", Some(args.out.as_path()))],
        &[("--scenes", args.scenes.as_path())],
    )?;
    let scenes = read_scenes_numbered(&args.scenes).context("reading scenes")?;
    let mut text = String::new();
    for (line, s) in &scenes {
        let t = trajectory(agent, s)
            .with_context(|| format!("{} line {line}", args.scenes.display()))?;
        text.push_str(&t.to_json_line());
        text.push('\n');
    }
    write_atomic(&args.out, text.as_bytes())
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!(
        "wrote {} to {}",
        counted(scenes.len() as u64, "trajectory", "trajectories"),
        args.out.display()
    );
    Ok(())
}
