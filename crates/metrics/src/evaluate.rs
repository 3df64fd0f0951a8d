//! One (prediction, ground truth) pair through all six metrics, computing the shared
//! normalisations once.

use crate::auc::{auc_judd, AucInputs};
use crate::borji::{auc_borji, BorjiFlavour};
use crate::distribution::{
    kl_divergence_with, similarity_mit, similarity_with, Centred, PairSummary,
};
use crate::mt19937::NumpyLegacyRng;
use crate::{GazeMap, MetricError};
use serde::{Deserialize, Serialize};

/// Which definitions the ambiguous metrics follow.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Variant {
    /// The W3DA benchmark code (LLada `utils/sal_metrics.py`), which produced the
    /// paper's Table 1: AUC-Borji stable-sorted by TP only, SIM with the GT only
    /// unit-summed.
    #[default]
    Benchmark,
    /// MIT saliency benchmark definitions for the two metrics where LLada departs:
    /// properly ordered AUC-Borji (`AUC_Borji.m`) and SIM with both maps min-max
    /// normalised (`similarity.m`). KLdiv, CC, NSS and AUC-Judd stay as the benchmark.
    Mit,
}

/// Options of an evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MetricOptions {
    /// Metric definitions.
    pub variant: Variant,
    /// AUC-Borji random splits (the reference uses 100).
    pub borji_splits: usize,
}

impl Default for MetricOptions {
    fn default() -> Self {
        Self {
            variant: Variant::Benchmark,
            borji_splits: 100,
        }
    }
}

/// The six metrics of one pair. NaN marks a value the reference skips when it
/// averages a dataset (see [`crate::DatasetMeans`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    /// KL divergence (nats), lower is better.
    pub kld: f64,
    /// Pearson correlation.
    pub cc: f64,
    /// Similarity (histogram intersection).
    pub sim: f64,
    /// Normalised scanpath saliency.
    pub nss: f64,
    /// AUC-Judd.
    pub auc_j: f64,
    /// AUC-Borji (mean over the random splits).
    pub auc_b: f64,
}

/// Scores one pair. `rng` feeds AUC-Borji; seed it with
/// [`NumpyLegacyRng::new`]`(s)` to reproduce the reference after `np.random.seed(s)`.
///
/// The only error is a size mismatch; degenerate maps (constant prediction, empty
/// ground truth, NaN values) give NaN or the reference's fallback values, never a panic.
pub fn evaluate_pair(
    pred: &GazeMap,
    gt: &GazeMap,
    options: &MetricOptions,
    rng: &mut NumpyLegacyRng,
) -> Result<Scores, MetricError> {
    if (pred.width(), pred.height()) != (gt.width(), gt.height()) {
        return Err(MetricError::SizeMismatch {
            pred: (pred.width(), pred.height()),
            gt: (gt.width(), gt.height()),
        });
    }
    let (p, g) = (pred.values(), gt.values());
    // Each map's extrema and sum are taken once, in one pass, for all six metrics.
    let summary = PairSummary::new(p, g);
    let centred = Centred::new(p, g, &summary);
    let auc_inputs = AucInputs::with_summary(pred, gt, &summary);
    // Quirk reproduced (LLada SIM): the code computes mm(G) and then overwrites it
    // with G / ΣG, so only the prediction is min-max normalised.
    let (sim, flavour) = match options.variant {
        Variant::Benchmark => (
            similarity_with(&auc_inputs.s, g, auc_inputs.s_sum, summary.gt_sum),
            BorjiFlavour::Benchmark,
        ),
        Variant::Mit => (similarity_mit(p, g), BorjiFlavour::Mit),
    };
    Ok(Scores {
        kld: kl_divergence_with(p, g, &summary),
        cc: centred.correlation(),
        sim,
        nss: centred.nss(),
        auc_j: auc_judd(&auc_inputs),
        auc_b: auc_borji(&auc_inputs, flavour, options.borji_splits, rng),
    })
}
