//! Gaze evaluation in the paper's Table 1 layout, for the model and for reference maps.
//!
//! What it is: every frame's predicted map (one forward pass, [`predict`]) scored
//! against its ground truth with `focusdrive-metrics` exactly as `focusdrive eval gaze` scores
//! files — the same metrics, frame i's AUC-Borji seeded with `seed + i`, the same dataset
//! means — but on the float prediction (no 8-bit round trip). Rows: `Normal` pools DR(eye)VE
//! and LBW, `Safety` is BDD-A, `Accident` is DADA-2000 (App. A.2.1), any other dataset is its
//! own row (e.g. `SYNTH`), then `All`.
//! The centre-bias baseline is an isotropic-in-normalised-coordinates Gaussian at the image
//! centre, σ = 1/4 of each side (ours; the paper reports no such baseline).
//! What it is not: a file-pairing tool (`focusdrive eval gaze`).

use super::data::{load_example, GazeExample, GazeFrame, GazeSource};
use super::predict::predict;
use crate::error::TrainError;
use focusdrive_metrics::{
    evaluate_pair, pair_seed, DatasetMeans, GazeMap, MeanReport, MetricOptions, NumpyLegacyRng,
    Scores,
};
use focusdrive_model::FocusDriveModel;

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

/// A source of predicted maps `(H_g, W_g)` for loaded examples.
pub type Predictor<'a> = dyn FnMut(&GazeExample) -> Result<Vec<f32>, TrainError> + 'a;

/// Scores `frames` with the maps of every predictor against their ground truth, loading each
/// frame once; one report per predictor, in order (frame i's AUC-Borji uses `seed + i` for
/// each of them). `on_frame` is called after each frame.
pub fn evaluate_with(
    frames: &[GazeFrame],
    source: &GazeSource,
    frame_size: Option<(u32, u32)>,
    gaze_size: (usize, usize),
    seed: u32,
    predictors: &mut [&mut Predictor<'_>],
    mut on_frame: impl FnMut(usize),
) -> Result<Vec<EvalReport>, TrainError> {
    let options = MetricOptions::default();
    let (w, h) = gaze_size;
    let mut scored: Vec<Vec<FrameScores>> = predictors.iter().map(|_| Vec::new()).collect();
    for (i, f) in frames.iter().enumerate() {
        let ex = load_example(f, source, frame_size, gaze_size)?;
        let bad = |source| TrainError::Metric {
            key: f.key.clone(),
            source,
        };
        let g = GazeMap::new(w, h, ex.gaze.clone()).map_err(bad)?;
        for (predict, out) in predictors.iter_mut().zip(&mut scored) {
            let p = GazeMap::new(w, h, predict(&ex)?).map_err(bad)?;
            let mut rng = NumpyLegacyRng::new(pair_seed(seed, i));
            let scores = evaluate_pair(&p, &g, &options, &mut rng).map_err(bad)?;
            out.push(FrameScores {
                key: f.key.clone(),
                group: table_row(&f.dataset),
                scores,
            });
        }
        on_frame(i + 1);
    }
    Ok(scored.into_iter().map(report).collect())
}

/// Scores the model on `frames` and, with `centre_baseline`, the centre-bias map in the same
/// pass.
pub fn evaluate(
    model: &FocusDriveModel,
    frames: &[GazeFrame],
    source: &GazeSource,
    seed: u32,
    centre_baseline: bool,
    on_frame: impl FnMut(usize),
) -> Result<(EvalReport, Option<EvalReport>), TrainError> {
    let frame = model.description.frame.map(|[w, h]| (w, h));
    let [h, w] = model
        .description
        .gaze_adapter
        .as_ref()
        .ok_or(focusdrive_model::ModelError::NoGazeAdapter)?
        .out_size;
    let centre = centre_bias((w, h));
    let mut predict_model = |ex: &GazeExample| predict(model, &ex.image, &ex.scene);
    let mut predict_centre = |_: &GazeExample| Ok(centre.clone());
    let mut predictors: Vec<&mut Predictor<'_>> = vec![&mut predict_model];
    if centre_baseline {
        predictors.push(&mut predict_centre);
    }
    let mut reports = evaluate_with(
        frames,
        source,
        frame,
        (w, h),
        seed,
        &mut predictors,
        on_frame,
    )?
    .into_iter();
    let model_report = reports.next().expect("one report per predictor");
    Ok((model_report, reports.next()))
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
