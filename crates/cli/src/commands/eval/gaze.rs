//! `focusdrive eval gaze`: pairs prediction and ground-truth maps and scores every pair with
//! `focusdrive_metrics::folders` (the code the Python package's `evaluate_dirs` runs), prints the per-group table (the paper's Table 1
//! layout, rendered by `focusdrive_metrics::table`) and optionally writes JSON.
//! A mean without any value (no pairs, every value NaN) is `–` in the table and `null` in the
//! JSON, with the reason beside it.

use super::super::args::{AucSeedArgs, GazeOutputsArgs};
use crate::output::{counted, write_atomic, Progress};
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use focusdrive_metrics::dataset::Groups;
use focusdrive_metrics::folders::{evaluate_folders_with_progress, FolderOptions};
// `gaze eval` and the demo render their tables through the same library function.
pub(crate) use focusdrive_metrics::table::render_table;
use focusdrive_metrics::table::rows_json;
use focusdrive_metrics::{MetricOptions, Variant};
use serde_json::json;
use std::path::PathBuf;

/// Arguments of `focusdrive eval gaze`.
#[derive(Debug, Args)]
pub struct GazeArgs {
    /// Folder of predicted maps (PNG/JPEG, 8/16-bit gray or RGB), searched recursively.
    #[arg(long)]
    pred: PathBuf,
    /// Folder of ground-truth maps, paired with --pred by relative path without extension.
    #[arg(long)]
    gt: PathBuf,
    /// Scenario groups: `PREFIX GROUP` lines (or a JSON object), e.g. `DADA/ Accident`;
    /// `*` matches everything. Without it, one group `All`.
    #[arg(long)]
    groups: Option<PathBuf>,
    #[command(flatten)]
    outputs: GazeOutputsArgs,
    /// Metric definitions: `benchmark` (W3DA/LLada code, the paper's numbers) or `mit`
    /// (MIT benchmark SIM and properly sorted AUC-Borji).
    #[arg(long, value_enum, default_value_t = VariantArg::Benchmark)]
    variant: VariantArg,
    #[command(flatten)]
    seed: AucSeedArgs,
    /// Evaluation size `WxH`, or `native` to use the maps as they are (then a
    /// prediction and its ground truth must have the same size).
    #[arg(long, default_value_t = size_text(FolderOptions::default().size))]
    size: String,
    /// Skip (and count) files without a counterpart, unreadable images and pairs
    /// whose sizes cannot be paired, instead of failing.
    #[arg(long)]
    allow_missing: bool,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum VariantArg {
    Benchmark,
    Mit,
}

/// Maps are brought to this size before scoring, or used as they are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum EvalSize {
    Fixed(usize, usize),
    Native,
}

/// `--size`'s text of the library's evaluation size.
fn size_text(size: Option<(usize, usize)>) -> String {
    size.map_or_else(|| "native".into(), |(w, h)| format!("{w}x{h}"))
}

fn parse_size(text: &str) -> Result<EvalSize> {
    if text == "native" {
        return Ok(EvalSize::Native);
    }
    let parsed = text
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some((w.parse::<usize>().ok()?, h.parse::<usize>().ok()?)))
        .filter(|&(w, h)| w > 0 && h > 0);
    match parsed {
        Some((w, h)) => Ok(EvalSize::Fixed(w, h)),
        None => bail!("--size: expected WxH (e.g. 256x256) or `native`, got `{text}`"),
    }
}

/// Runs the command.
pub fn run(args: GazeArgs) -> Result<()> {
    let size = parse_size(&args.size)?;
    let mut inputs = vec![("--pred", args.pred.as_path()), ("--gt", args.gt.as_path())];
    inputs.extend(args.groups.as_deref().map(|g| ("--groups", g)));
    args.outputs.check(&inputs)?;
    let options = MetricOptions {
        variant: match args.variant {
            VariantArg::Benchmark => Variant::Benchmark,
            VariantArg::Mit => Variant::Mit,
        },
        ..MetricOptions::default()
    };
    let groups = match &args.groups {
        Some(path) => Groups::read(path)?,
        None => Groups::new(vec![(String::new(), "All".into())]),
    };
    let progress = std::sync::OnceLock::new();
    let report = evaluate_folders_with_progress(
        &args.pred,
        &args.gt,
        &groups,
        &FolderOptions {
            metrics: options,
            seed: args.seed.seed,
            size: match size {
                EvalSize::Fixed(w, h) => Some((w, h)),
                EvalSize::Native => None,
            },
            allow_missing: args.allow_missing,
        },
        &|done, total| {
            progress
                .get_or_init(|| Progress::new(total as u64, "gaze maps"))
                .set_done(done as u64, "");
        },
    )?;
    if let Some(p) = progress.get() {
        p.finish();
    }
    let rows = &report.groups;
    print!("{}", render_table(rows));
    let skipped_pairs = report.pred_only.len() + report.gt_only.len() + report.failures.len();
    if skipped_pairs > 0 {
        println!(
            "skipped: {} without ground truth, {} without prediction, {} unreadable or unpairable",
            counted(report.pred_only.len() as u64, "prediction", "predictions"),
            counted(
                report.gt_only.len() as u64,
                "ground truth map",
                "ground truth maps"
            ),
            counted(report.failures.len() as u64, "pair", "pairs")
        );
    }
    let per_map = args.outputs.write_per_map(
        report
            .pairs
            .iter()
            .map(|p| (p.key.as_str(), p.group.as_str(), &p.scores)),
    )?;
    if let Some(path) = per_map {
        eprintln!("wrote {}", path.display());
    }
    if let Some(path) = &args.outputs.json {
        let doc = json!({
            "groups": rows_json(rows),
            "variant": match options.variant { Variant::Benchmark => "benchmark", Variant::Mit => "mit" },
            "seed": args.seed.seed,
            "size": args.size,
            "pairs": report.paired,
            "missing": {"pred_only": report.pred_only.len(), "gt_only": report.gt_only.len(),
                        "unreadable": report.failures.len()},
        });
        let text = serde_json::to_string_pretty(&doc).context("serialising the results")? + "\n";
        write_atomic(path, text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
