//! Driver-attention (gaze map) metrics exactly as the W3DA benchmark computes them.
//!
//! The reference is LLada's `utils/sal_metrics.py` (repository
//! `yuchen2199/Explainable-Driver-Attention-Prediction`, reused verbatim by FSDAM),
//! which produced the FocusDrive paper's Table 1; every convention, quirk included,
//! is in `../shared/spec/gaze-metrics-and-data.md` §1 and the golden README.
//!
//! - [`GazeMap`]: a float32 map in [0, 1]; [`read_map`] reads PNG/JPEG files as the
//!   reference's loader does (8/16-bit, RGB → gray, Pillow bilinear resize).
//! - [`evaluate_pair`]: KLdiv, CC, SIM, NSS, AUC-Judd, AUC-Borji of one pair, as
//!   [`Scores`]; NaN marks a value the reference skips. [`Variant::Mit`] swaps in the
//!   MIT benchmark's SIM and properly sorted AUC-Borji.
//! - [`NumpyLegacyRng`]: AUC-Borji's random draws. The reference never seeds NumPy's
//!   global RNG, so its AUC-Borji varies run to run; seeding ours with `s` reproduces
//!   the reference exactly as if `np.random.seed(s)` had been called before it.
//! - [`DatasetMeans`]: dataset means with the reference's NaN skipping and its
//!   `sum / (count + 1e-5)`; [`table`] renders them as the paper's Table 1 (text and JSON).
//! - [`evaluate_all`]: many pairs in parallel (rayon), deterministic for a seed;
//!   [`dataset`] pairs prediction and ground-truth folders and assigns groups;
//!   [`folders::evaluate_folders`] scores such a pairing per group, as `eval gaze` does.
//!
//! ```
//! use focusdrive_metrics::{evaluate_pair, GazeMap, MetricOptions, NumpyLegacyRng};
//! let gt: Vec<f32> = (0..64 * 64).map(|i| if i % 64 < 8 { 1.0 } else { 0.0 }).collect();
//! let pred: Vec<f32> = (0..64 * 64).map(|i| 1.0 - (i % 64) as f32 / 64.0).collect();
//! let gt = GazeMap::new(64, 64, gt).unwrap();
//! let pred = GazeMap::new(64, 64, pred).unwrap();
//! let s = evaluate_pair(&pred, &gt, &MetricOptions::default(), &mut NumpyLegacyRng::new(0)).unwrap();
//! // The prediction ranks the eight fixated columns above all others.
//! assert!(s.auc_j > 0.99 && s.cc > 0.5 && s.auc_b > 0.85);
//! ```
#![deny(missing_docs)]

mod aggregate;
mod auc;
mod borji;
pub mod dataset;
mod distribution;
mod evaluate;
pub mod folders;
mod io;
mod lanes;
mod ln;
mod map;
mod mt19937;
mod numeric;
pub mod resize;
pub mod table;

pub use aggregate::{DatasetMeans, MeanReport, Skipped, METRICS};
pub use auc::{auc_judd, fixations, AucInputs};
pub use borji::{auc_borji, auc_borji_run, BorjiFlavour, BorjiRun};
pub use distribution::{
    correlation, kl_divergence, nss, similarity, similarity_mit, FIXATION_THRESHOLD,
};
pub use evaluate::{evaluate_pair, MetricOptions, Scores, Variant};
pub use io::{read_map, MapReadError};
pub use map::GazeMap;
pub use mt19937::NumpyLegacyRng;
pub use numeric::min_max_normalise;

/// Errors of the metric functions (bad shapes only; degenerate values are NaN).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MetricError {
    /// A map whose value count does not match its size.
    #[error("map of {width}×{height} needs {} values, got {len}", width * height)]
    BadShape {
        /// Width given.
        width: usize,
        /// Height given.
        height: usize,
        /// Values given.
        len: usize,
    },
    /// Prediction and ground truth differ in size.
    #[error("prediction is {}×{} but ground truth is {}×{}", pred.0, pred.1, gt.0, gt.1)]
    SizeMismatch {
        /// Prediction (width, height).
        pred: (usize, usize),
        /// Ground truth (width, height).
        gt: (usize, usize),
    },
}

/// Scores many pairs in parallel. Pair `i` draws its AUC-Borji negatives from
/// [`NumpyLegacyRng::new`]`(seed + i)` (wrapping), so results do not depend on the
/// thread count and any pair can be reproduced alone, in NumPy too.
pub fn evaluate_all(
    pairs: &[(GazeMap, GazeMap)],
    options: &MetricOptions,
    seed: u32,
) -> Vec<Result<Scores, MetricError>> {
    use rayon::prelude::*;
    pairs
        .par_iter()
        .enumerate()
        .map(|(i, (pred, gt))| {
            let mut rng = NumpyLegacyRng::new(pair_seed(seed, i));
            evaluate_pair(pred, gt, options, &mut rng)
        })
        .collect()
}

/// The AUC-Borji seed of pair `index` in a run seeded with `seed`.
pub fn pair_seed(seed: u32, index: usize) -> u32 {
    seed.wrapping_add(index as u32)
}
