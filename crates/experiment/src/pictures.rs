//! The report's pictures: gaze maps over test frames, planning predictions of test scenes, and
//! the claimed differences as bars with their intervals.
//!
//! What it is: thin compositions of the library's drawings ([`focusdrive_train::gaze`]'s
//! overlays, [`focusdrive_train::runs::plan_overlay_image`], `focusdrive-draw`'s chart panels).
//! What it is not: new drawing code.

use crate::error::{in_run, Result};
use crate::stats::Interval;
use focusdrive_draw::chart::{render, Bar, LinePlot, Panel, PanelKind, PALETTE};
use focusdrive_model::FocusDriveModel;
use focusdrive_train::gaze::{
    centre_bias, gaze_levels, gaze_overlay, load_example, predict, GazeFrame, GazeSource,
    OverlayScale,
};
use focusdrive_train::plan::{PlanEval, PlanSet};
use focusdrive_train::runs::{plan_overlay_image, write_png};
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
            in_run(dir, write_png(&path, &img.into()))?;
        }
        let path = dir.join(format!("{stem}_heatmap.png"));
        in_run(dir, write_png(&path, &gaze_levels(&pred, size).into()))?;
    }
    let path = dir.join("centre_bias.png");
    in_run(
        dir,
        write_png(&path, &gaze_levels(&centre_bias(size), size).into()),
    )
}

/// The prediction pictures of the first `n` test scenes of `report` into `dir`.
pub(crate) fn plan_overlays(test: &PlanSet, report: &PlanEval, dir: &Path, n: usize) -> Result<()> {
    for i in 0..n.min(test.len()) {
        let img = in_run(dir, plan_overlay_image(test, i, &report.predictions[i]))?;
        let path = dir.join(format!("plan_{}.png", test.sample(i).token));
        in_run(dir, write_png(&path, &img))?;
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
    in_run(path, write_png(path, &img))
}

/// The sampled mean reward per GRPO step, one line per seed (its moving average over the raw
/// values), one panel per GRPO stage, with the SFT model's greedy PDMS on the same training
/// scenes as the reference level.
pub(crate) fn grpo_rewards(report: &crate::Report, path: &Path) -> Result<()> {
    use focusdrive_draw::chart::Series;
    let panels: Vec<Panel> = report
        .grpo
        .iter()
        .map(|g| Panel {
            title: format!("{}: sampled mean reward per step", g.row),
            kind: PanelKind::Lines(LinePlot {
                reference: g
                    .train_before
                    .mean
                    .is_finite()
                    .then(|| ("SFT greedy PDMS".to_string(), g.train_before.mean)),
                ..LinePlot::steps(
                    report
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
                        .collect(),
                    "sampled mean reward",
                )
            }),
        })
        .collect();
    let img = DynamicImage::ImageRgb8(render(&panels, 2));
    in_run(path, write_png(path, &img))
}
