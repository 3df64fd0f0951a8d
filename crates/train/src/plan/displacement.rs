//! Does a planner read the scene? The displacement of its waypoints from the human's.
//!
//! What it is: a diagnostic beside the paper's tables, computed on the same scenes as a plan
//! evaluation — the mean L2 distance to the human trajectory over the 8 poses (ADE) and at the
//! last one (FDE), how many distinct trajectories the method wrote, and the Pearson correlation
//! of its 4-s forward displacement with the human's. A planner that writes one template for
//! every scene has few distinct trajectories and a correlation near 0, however its PDMS reads:
//! PDMS rewards a safe, progressing template on most scenes.
//! What it is not: a NAVSIM metric (NAVSIM reports no L2), nor part of PDMS / EPDMS. Scenes
//! without a trajectory (unparseable) or without a human trajectory are left out and counted.

use focusdrive_pdm::geometry::Se2;
use focusdrive_pdm::scene::Scene;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

/// The displacement of one method's trajectories from the human's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Displacement {
    /// Scenes compared (both trajectories present, of equal length).
    pub scenes: usize,
    /// Mean L2 distance over all poses, metres (None without scenes).
    pub ade: Option<f64>,
    /// Mean L2 distance at the last pose, metres (None without scenes).
    pub fde: Option<f64>,
    /// Distinct trajectories among the compared scenes (poses to the centimetre).
    pub distinct: usize,
    /// Pearson correlation of the last pose's x with the human's (None when either is
    /// constant or fewer than 3 scenes).
    pub final_x_corr: Option<f64>,
}

/// The displacement of `trajectories` (one per scene of `scenes`, `None` where there is none)
/// from the scenes' human trajectories.
pub fn displacement(scenes: &[Scene], trajectories: &[Option<&[Se2]>]) -> Displacement {
    let pairs: Vec<(&[Se2], &[Se2])> = scenes
        .iter()
        .zip(trajectories)
        .filter_map(|(s, t)| {
            let human = s.human.as_deref()?;
            let own = (*t)?;
            (own.len() == human.len() && !own.is_empty()).then_some((own, human))
        })
        .collect();
    let n = pairs.len();
    let dist = |a: &Se2, b: &Se2| ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt();
    let mean = |sum: f64| (n > 0).then(|| sum / n as f64);
    let ade = mean(
        pairs
            .iter()
            .map(|(o, h)| o.iter().zip(*h).map(|(a, b)| dist(a, b)).sum::<f64>() / o.len() as f64)
            .sum(),
    );
    let fde = mean(
        pairs
            .iter()
            .map(|(o, h)| dist(&o[o.len() - 1], &h[h.len() - 1]))
            .sum(),
    );
    let distinct: BTreeSet<Vec<[i64; 3]>> = pairs
        .iter()
        .map(|(o, _)| {
            o.iter()
                .map(|p| [p.x, p.y, p.heading].map(|v| (v * 100.0).round() as i64))
                .collect()
        })
        .collect();
    let own_x: Vec<f64> = pairs.iter().map(|(o, _)| o[o.len() - 1].x).collect();
    let human_x: Vec<f64> = pairs.iter().map(|(_, h)| h[h.len() - 1].x).collect();
    Displacement {
        scenes: n,
        ade,
        fde,
        distinct: distinct.len(),
        final_x_corr: pearson(&own_x, &human_x),
    }
}

/// Pearson's r; None for fewer than 3 values or a constant side.
fn pearson(a: &[f64], b: &[f64]) -> Option<f64> {
    if a.len() < 3 {
        return None;
    }
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    (saa > 0.0 && sbb > 0.0).then(|| sab / (saa * sbb).sqrt())
}
