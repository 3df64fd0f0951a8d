//! Dataset means exactly as the reference's evaluation loop forms them
//! (LLada `train_ds.py: validate()` with `utils/utils.py: AverageMeter`).
//!
//! Per metric, a NaN sample is skipped and counted as skipped; the mean is
//! `sum / (count + 1e-5)` after the sum and count pass through a float32 tensor
//! (the all-reduce), so a mean carries the reference's relative 1e-5/count bias.
//! SIM arrives as a float32 tensor and is summed in float32; the others are Python
//! floats, summed in float64. Samples are added in the order given.

use crate::Scores;
use serde::{Deserialize, Serialize};

/// Running sum of one metric.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Meter {
    sum: f64,
    count: u64,
    skipped: u64,
}

impl Meter {
    fn add(&mut self, value: f64, sum_in_f32: bool) {
        if value.is_nan() {
            self.skipped += 1;
        } else if sum_in_f32 {
            self.sum = (self.sum as f32 + value as f32) as f64;
            self.count += 1;
        } else {
            self.sum += value;
            self.count += 1;
        }
    }

    fn mean(&self) -> f64 {
        // `torch.tensor([sum, count], dtype=float32).tolist()`, then a Python division.
        (self.sum as f32) as f64 / ((self.count as f32) as f64 + 1e-5)
    }
}

/// Accumulates [`Scores`] into the reference's dataset means.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DatasetMeans {
    meters: [Meter; 6],
    samples: u64,
}

/// The means of a dataset (or a group of it), with per-metric counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeanReport {
    /// Mean KL divergence.
    pub kld: f64,
    /// Mean CC.
    pub cc: f64,
    /// Mean SIM.
    pub sim: f64,
    /// Mean AUC-Judd.
    pub auc_j: f64,
    /// Mean AUC-Borji.
    pub auc_b: f64,
    /// Mean NSS.
    pub nss: f64,
    /// Number of pairs added.
    pub count: u64,
    /// Per metric, the pairs whose value was NaN and therefore left out of its mean.
    pub skipped: Skipped,
}

/// Per-metric number of skipped (NaN) samples.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Skipped {
    /// KLdiv.
    pub kld: u64,
    /// CC.
    pub cc: u64,
    /// SIM.
    pub sim: u64,
    /// AUC-Judd.
    pub auc_j: u64,
    /// AUC-Borji.
    pub auc_b: u64,
    /// NSS.
    pub nss: u64,
}

impl DatasetMeans {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one pair's scores.
    pub fn add(&mut self, s: &Scores) {
        let [kld, cc, sim, nss, auc_j, auc_b] = &mut self.meters;
        kld.add(s.kld, false);
        cc.add(s.cc, false);
        sim.add(s.sim, true);
        nss.add(s.nss, false);
        auc_j.add(s.auc_j, false);
        auc_b.add(s.auc_b, false);
        self.samples += 1;
    }

    /// The means so far (NaN-free: an empty meter gives 0, as the reference's 0/1e-5).
    pub fn report(&self) -> MeanReport {
        let [kld, cc, sim, nss, auc_j, auc_b] = &self.meters;
        MeanReport {
            kld: kld.mean(),
            cc: cc.mean(),
            sim: sim.mean(),
            auc_j: auc_j.mean(),
            auc_b: auc_b.mean(),
            nss: nss.mean(),
            count: self.samples,
            skipped: Skipped {
                kld: kld.skipped,
                cc: cc.skipped,
                sim: sim.skipped,
                auc_j: auc_j.skipped,
                auc_b: auc_b.skipped,
                nss: nss.skipped,
            },
        }
    }
}
