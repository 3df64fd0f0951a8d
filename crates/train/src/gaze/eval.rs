//! Gaze evaluation in the paper's Table 1 layout, for the model and for reference maps.
//!
//! What it is: every frame's predicted map (one forward pass, [`GazeModel::predict`]) scored
//! against its ground truth with `focusdrive-metrics` exactly as `focusdrive eval gaze` scores
//! files — the same metrics, frame i's AUC-Borji seeded with `seed + i`, the same dataset
//! means — but on the float prediction (no 8-bit round trip). Rows: `Normal` pools DR(eye)VE
//! and LBW, `Safety` is BDD-A, `Accident` is DADA-2000 (App. A.2.1), any other dataset is its
//! own row (e.g. `SYNTH`), then `All`.
//! The centre-bias baseline is an isotropic-in-normalised-coordinates Gaussian at the image
//! centre, σ = 1/4 of each side (ours; the paper reports no such baseline).
//! What it is not: a file-pairing tool (`focusdrive eval gaze`).

use super::data::{load_example, GazeFrame, GazeSource};
use super::model::GazeModel;
use crate::error::TrainError;
use focusdrive_metrics::{
    evaluate_pair, pair_seed, DatasetMeans, GazeMap, MeanReport, MetricOptions, NumpyLegacyRng,
    Scores,
};

/// Scores of one frame.
#[derive(Debug, Clone)]
pub struct FrameScores {
    /// The frame's key (`<dataset>/<split>/<vid>/gazemap_frames/<frame>`).
    pub key: String,
    /// Its row.
    pub group: String,
    /// The six metrics (NaN = skipped, as the reference).
    pub scores: Scores,
}

/// The result of an evaluation.
#[derive(Debug, Clone)]
pub struct EvalReport {
    /// `(row name, means)`, the Table 1 rows then `All`.
    pub rows: Vec<(String, MeanReport)>,
    /// Every frame.
    pub frames: Vec<FrameScores>,
}

/// The Table 1 row of a W3DA sub-dataset (App. A.2.1); other datasets keep their name.
pub fn table_row(dataset: &str) -> String {
    match dataset {
        "DReyeVE" | "LBW" => "Normal".into(),
        "BDDA" => "Safety".into(),
        "DADA" => "Accident".into(),
        other => other.into(),
    }
}

/// The centre-bias map `(H, W)` (module doc), maximum 1.
pub fn centre_bias((w, h): (usize, usize)) -> Vec<f32> {
    let mut out = Vec::with_capacity(w * h);
    for y in 0..h {
        let dy = ((y as f64 + 0.5) / h as f64 - 0.5) / 0.25;
        for x in 0..w {
            let dx = ((x as f64 + 0.5) / w as f64 - 0.5) / 0.25;
            out.push((-0.5 * (dx * dx + dy * dy)).exp() as f32);
        }
    }
    out
}

/// Scores `frames` with maps from `predict` (given the loaded example) against their ground
/// truth; `on_frame` is called after each frame.
pub fn evaluate_with(
    frames: &[GazeFrame],
    source: &GazeSource,
    frame_size: (u32, u32),
    gaze_size: (usize, usize),
    seed: u32,
    mut predict: impl FnMut(&super::data::GazeExample) -> Result<Vec<f32>, TrainError>,
    mut on_frame: impl FnMut(usize),
) -> Result<EvalReport, TrainError> {
    let options = MetricOptions::default();
    let mut scored = Vec::with_capacity(frames.len());
    for (i, f) in frames.iter().enumerate() {
        let ex = load_example(f, source, frame_size, gaze_size)?;
        let pred = predict(&ex)?;
        let (w, h) = gaze_size;
        let bad = |e: focusdrive_metrics::MetricError| TrainError::Data(format!("{}: {e}", f.key));
        let p = GazeMap::new(w, h, pred).map_err(bad)?;
        let g = GazeMap::new(w, h, ex.gaze).map_err(bad)?;
        let scores = evaluate_pair(
            &p,
            &g,
            &options,
            &mut NumpyLegacyRng::new(pair_seed(seed, i)),
        )
        .map_err(bad)?;
        scored.push(FrameScores {
            key: f.key.clone(),
            group: table_row(&f.dataset),
            scores,
        });
        on_frame(i + 1);
    }
    Ok(report(scored))
}

/// Scores the model on `frames`.
pub fn evaluate(
    model: &GazeModel,
    frames: &[GazeFrame],
    source: &GazeSource,
    seed: u32,
    on_frame: impl FnMut(usize),
) -> Result<EvalReport, TrainError> {
    let frame = (model.config.frame[0], model.config.frame[1]);
    let size = model.config.gaze_adapter.out_size;
    evaluate_with(
        frames,
        source,
        frame,
        (size[1], size[0]),
        seed,
        |ex| model.predict(&ex.image, &ex.scene),
        on_frame,
    )
}

/// Dataset means per row in Table 1 order, then `All`.
fn report(frames: Vec<FrameScores>) -> EvalReport {
    let order = ["Normal", "Safety", "Accident"];
    let mut names: Vec<String> = frames.iter().map(|f| f.group.clone()).collect();
    names.sort_by_key(|n| {
        (
            order.iter().position(|o| o == n).unwrap_or(order.len()),
            n.clone(),
        )
    });
    names.dedup();
    let mut all = DatasetMeans::new();
    let mut rows: Vec<(String, MeanReport)> = names
        .into_iter()
        .map(|name| {
            let mut m = DatasetMeans::new();
            for f in frames.iter().filter(|f| f.group == name) {
                m.add(&f.scores);
            }
            (name, m.report())
        })
        .collect();
    for f in &frames {
        all.add(&f.scores);
    }
    rows.push(("All".into(), all.report()));
    EvalReport { rows, frames }
}
