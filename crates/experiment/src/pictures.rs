//! The report's pictures: gaze maps over test frames, planning predictions of test scenes, the
//! claimed differences as bars with their intervals, and the GRPO stages (reward per step and
//! navtest score, per seed).
//!
//! What it is: thin compositions of the library's drawings ([`focusdrive_train::gaze`]'s
//! overlays, [`focusdrive_train::runs::plan_overlay_image`], `focusdrive-draw`'s chart panels).
//! What it is not: new drawing code.

use crate::error::{in_run, Result};
use crate::stats::{mean_interval, Interval};
use focusdrive_draw::chart::{render, Bar, LinePlot, Panel, PanelKind, Series, PALETTE};
use focusdrive_model::FocusDriveModel;
use focusdrive_pdm::metrics::Version;
use focusdrive_train::gaze::{
    centre_bias, gaze_levels, gaze_overlay, load_example, predict, GazeFrame, GazeSource,
    OverlayScale,
};
use focusdrive_train::plan::{PlanEval, PlanSet};
use focusdrive_train::runs::{plan_overlay_image, write_image};
use image::DynamicImage;
use std::path::Path;

/// Written last by [`plan_overlays`], so a resumed run knows they are complete.
pub const PLAN_OVERLAYS_DONE: &str = ".plan-overlays-done";

/// The gaze maps of the first `n` test frames (prediction and ground truth over the frame, the
/// 8-bit prediction) and the centre-bias map, into `dir`.
pub(crate) fn gaze_overlays(
    model: &FocusDriveModel,
    source: &GazeSource,
    frames: &[GazeFrame],
    dir: &Path,
    n: usize,
) -> Result<()> {
    let [h, w] = model
        .description
        .gaze_adapter
        .as_ref()
        .map_or([256, 256], |g| g.out_size);
    let size = (w, h);
    for f in frames.iter().take(n) {
        let ex = in_run(
            dir,
            load_example(
                f,
                source,
                model.description.frame.map(|[w, h]| (w, h)),
                size,
            ),
        )?;
        let pred = in_run(dir, predict(model, &ex.image, &ex.scene))?;
        let stem = f.key.replace(['/', '\\'], "_");
        for (suffix, map) in [("pred", &pred), ("gt", &ex.gaze)] {
            let img = gaze_overlay(&ex.image, map, size, OverlayScale::Stretch);
            let path = dir.join(format!("{stem}_{suffix}.png"));
            in_run(dir, write_image(&path, &img.into()))?;
        }
        let path = dir.join(format!("{stem}_heatmap.png"));
        in_run(dir, write_image(&path, &gaze_levels(&pred, size).into()))?;
    }
    let path = dir.join("centre_bias.png");
    in_run(
        dir,
        write_image(&path, &gaze_levels(&centre_bias(size), size).into()),
    )
}

/// The prediction pictures of the first `n` test scenes of `report` into `dir`.
pub(crate) fn plan_overlays(test: &PlanSet, report: &PlanEval, dir: &Path, n: usize) -> Result<()> {
    for i in 0..n.min(test.len()) {
        let img = in_run(dir, plan_overlay_image(test, i, &report.predictions[i]))?;
        let path = dir.join(format!("plan_{}.png", test.sample(i).token));
        in_run(dir, write_image(&path, &img))?;
    }
    in_run(
        dir,
        focusdrive_train::runs::write_atomic(&dir.join(PLAN_OVERLAYS_DONE), b""),
    )
}

/// One panel of differences (points, scores × 100) with their intervals.
pub struct DeltaPanel {
    /// The title.
    pub title: String,
    /// `(label, difference)`.
    pub bars: Vec<(String, Interval)>,
}

/// The panels side by side, two per row, as a PNG at `path`.
pub(crate) fn delta_bars(panels: &[DeltaPanel], path: &Path) -> Result<()> {
    let drawn: Vec<Panel> = panels
        .iter()
        .map(|p| Panel {
            title: p.title.clone(),
            kind: PanelKind::Bars(
                p.bars
                    .iter()
                    .enumerate()
                    .map(|(i, (label, d))| Bar {
                        label: label.clone(),
                        value: 100.0 * d.mean,
                        lo: 100.0 * d.lo,
                        hi: 100.0 * d.hi,
                        colour: PALETTE[i % PALETTE.len()],
                    })
                    .collect(),
            ),
        })
        .collect();
    let img = DynamicImage::ImageRgb8(render(&drawn, 2));
    in_run(path, write_image(path, &img))
}

/// Per GRPO stage, one row of three panels: the sampled mean reward per step, one line per
/// seed (its moving mean over the raw values), with the SFT model's greedy PDMS on the same
/// training scenes as the reference level (its mean over seeds); then each seed's navtest EPDMS
/// and PDMS of the SFT model and of the RFT model after GRPO (points, per-scene means with
/// their 95 % t intervals over scenes).
pub(crate) fn grpo_rewards(report: &crate::Report, path: &Path) -> Result<()> {
    let mut panels = Vec::new();
    for g in &report.grpo {
        panels.push(reward_panel(report, g));
        let Some(stage) = report.stages.iter().find(|s| s.rft == g.row) else {
            continue;
        };
        for version in [Version::V2, Version::V1] {
            panels.push(navtest_panel(report, &stage.sft, &stage.rft, version));
        }
    }
    let img = DynamicImage::ImageRgb8(render(&panels, 3));
    in_run(path, write_image(path, &img))
}

/// The sampled mean reward of GRPO stage `g` per step, one line per seed, over the SFT
/// model's greedy PDMS on the training scenes.
fn reward_panel(report: &crate::Report, g: &crate::GrpoSummary) -> Panel {
    let series = report
        .seeds
        .iter()
        .enumerate()
        .filter_map(|(i, s)| {
            let t = s.grpo.iter().find(|t| t.row == g.row)?;
            Some(Series {
                label: format!("seed {}", s.seed),
                points: t
                    .reward
                    .iter()
                    .enumerate()
                    .map(|(k, r)| ((k + 1) as f64, *r))
                    .collect(),
                colour: PALETTE[i % PALETTE.len()],
            })
        })
        .collect();
    Panel {
        title: format!("{}: sampled mean reward per step", g.row),
        kind: PanelKind::Lines(LinePlot {
            reference: g
                .train_before
                .mean
                .is_finite()
                .then(|| ("SFT greedy PDMS".to_string(), g.train_before.mean)),
            ..LinePlot::steps(series, "sampled mean reward")
        }),
    }
}

/// The colours of the SFT and the RFT bars: the palette's last two, which the first four seeds'
/// reward lines do not use.
const STAGE_COLOURS: [[u8; 3]; 2] = [PALETTE[4], PALETTE[5]];

/// Each seed's navtest score (`version`: EPDMS or PDMS) of rows `sft` and `rft`, side by
/// side ([`STAGE_COLOURS`]), as points with their intervals over the seed's scenes.
fn navtest_panel(report: &crate::Report, sft: &str, rft: &str, version: Version) -> Panel {
    let metric = match version {
        Version::V1 => "PDMS",
        Version::V2 => "EPDMS",
    };
    let mut bars = Vec::new();
    for s in &report.seeds {
        for (i, (row, stage)) in [(sft, "SFT"), (rft, "RFT")].into_iter().enumerate() {
            let Some(p) = s.plans.iter().find(|p| p.row == row) else {
                continue;
            };
            let scenes = match version {
                Version::V1 => &p.per_scene_pdms,
                Version::V2 => &p.per_scene_epdms,
            };
            let m = mean_interval(scenes);
            bars.push(Bar {
                label: format!("{} {stage}", s.seed),
                value: 100.0 * m.mean,
                lo: 100.0 * m.lo,
                hi: 100.0 * m.hi,
                colour: STAGE_COLOURS[i],
            });
        }
    }
    Panel {
        title: format!("navtest {metric} per seed: {sft} vs RFT"),
        kind: PanelKind::Bars(bars),
    }
}
