//! The distribution-based metrics: KLdiv, CC, SIM and NSS, as LLada's
//! `utils/sal_metrics.py` computes them (spec `gaze-metrics-and-data.md` §1.3).
//!
//! These four reduce in float64 with eight interleaved accumulators (so the loops
//! vectorise). When [`crate::evaluate_pair`] scores a pair, the quantities they
//! share are taken once, in a few fused passes (each map's extrema and sum; the
//! centred sums of CC; NSS's fixated sum; KLdiv; SIM), each sum the same as in a
//! pass of its own. The reference reduces in float32 torch, and the difference
//! (≤ 1.2e-6 for KLdiv, 7e-5 for NSS at values near 77) is far below what any
//! table prints. They are not the MIT benchmark's definitions: KLdiv uses
//! eps = 1e-7 in three places, and SIM min-max normalises only the prediction
//! (MIT's `similarity.m`, [`similarity_mit`], normalises both).

use crate::lanes::{sum, zip_lanes, MinMax8, Sum8};
use crate::ln::{is_normal_positive, ln_normal};
use focusdrive_simd::wide_fn;

/// Fixation threshold of the reference, `float32(0.7 − 1e-6)`, compared in float32.
pub const FIXATION_THRESHOLD: f32 = (0.7f64 - 1e-6) as f32;

const EPS: f64 = 1e-7;

/// What the first pass over a pair gives: each map's `(min, max)` (NaN if it holds
/// a NaN) and its sum.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PairSummary {
    pub pred_range: (f32, f32),
    pub gt_range: (f32, f32),
    pub pred_sum: f64,
    pub gt_sum: f64,
}

impl PairSummary {
    /// One pass over both maps (of equal length).
    pub fn new(pred: &[f32], gt: &[f32]) -> Self {
        summary_pass(pred, gt)
    }
}

wide_fn! {
    fn summary_pass(pred: &[f32], gt: &[f32]) -> PairSummary {
        let (mut mp, mut mg) = (MinMax8::default(), MinMax8::default());
        let (mut sp, mut sg) = (Sum8::default(), Sum8::default());
        zip_lanes(pred, gt, |l, p, g| {
            mp.add(l, p);
            mg.add(l, g);
            sp.add(l, p as f64);
            sg.add(l, g as f64);
        });
        PairSummary {
            pred_range: mp.finish(),
            gt_range: mg.finish(),
            pred_sum: sp.total(),
            gt_sum: sg.total(),
        }
    }
}

/// KL divergence of the ground truth from the prediction (natural log):
/// `Σ q · ln(1e-7 + q / (1e-7 + p))` with `p = P / (1e-7 + ΣP)`, `q = G / (1e-7 + ΣG)`.
///
/// The sums and the final sum are float64; the per-pixel terms are float32, as the
/// float32 reference computes them (the logarithm is Cephes' `logf`, within 2 ulps
/// of libm's; KLdiv moves by 3e-7 at most on the golden pairs).
pub fn kl_divergence(pred: &[f32], gt: &[f32]) -> f64 {
    kl_divergence_with(pred, gt, &PairSummary::new(pred, gt))
}

/// [`kl_divergence`] with the sums already taken.
pub(crate) fn kl_divergence_with(pred: &[f32], gt: &[f32], summary: &PairSummary) -> f64 {
    let inv_p = (1.0 / (EPS + summary.pred_sum)) as f32;
    let inv_g = (1.0 / (EPS + summary.gt_sum)) as f32;
    // The fast logarithm covers every argument of ordinary maps (1e-7 … 1e7); if
    // any other turns up, the pass is redone with libm's.
    match kld_fast(pred, gt, inv_p, inv_g) {
        (kld, true) => kld,
        _ => kld_sum(pred, gt, inv_p, inv_g, f32::ln).0,
    }
}

wide_fn! {
    /// [`kld_sum`] with the fast logarithm.
    fn kld_fast(pred: &[f32], gt: &[f32], inv_p: f32, inv_g: f32) -> (f64, bool) {
        kld_sum(pred, gt, inv_p, inv_g, ln_normal)
    }
}

/// KLdiv's sum with the logarithm `ln`, and whether every argument of `ln` was a
/// positive normal number. A zero q gives 0 · ln(1e-7) = 0 (NaN where the
/// reference's 0 · ln(1e-7 + 0/0) is NaN), so no pixel needs a branch.
///
/// The terms are made a block at a time in a plain loop (which vectorises, the
/// logarithm included) and then summed in eight float64 lanes.
#[inline(always)]
fn kld_sum(
    pred: &[f32],
    gt: &[f32],
    inv_p: f32,
    inv_g: f32,
    ln: impl Fn(f32) -> f32,
) -> (f64, bool) {
    // A multiple of LANES, so that only the last block has a tail.
    const BLOCK: usize = 256;
    let mut terms = [0f32; BLOCK];
    let mut total = Sum8::default();
    let mut normal = true;
    for (pb, gb) in pred.chunks(BLOCK).zip(gt.chunks(BLOCK)) {
        let terms = &mut terms[..pb.len()];
        for ((t, &p), &g) in terms.iter_mut().zip(pb).zip(gb) {
            let (p, q) = (p * inv_p, g * inv_g);
            let x = EPS as f32 + q / (EPS as f32 + p);
            normal &= is_normal_positive(x);
            *t = q * ln(x);
        }
        zip_lanes(terms, terms, |l, t, _| total.add(l, t as f64));
    }
    (total.total(), normal)
}

/// The second passes of CC and NSS: centred sums of both maps, and the centred
/// prediction's sum over the fixated pixels.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Centred {
    n: f64,
    cov: f64,
    var_p: f64,
    var_g: f64,
    /// `Σ (P − mean P)` over the pixels where the raw GT ≥ [`FIXATION_THRESHOLD`].
    fix_sum: f64,
    fix_count: usize,
}

impl Centred {
    /// Two passes over both maps, given their sums.
    pub fn new(pred: &[f32], gt: &[f32], summary: &PairSummary) -> Self {
        let n = pred.len() as f64;
        let (mp, mg) = (summary.pred_sum / n, summary.gt_sum / n);
        let [cov, var_p, var_g] = centred_sums(pred, gt, mp, mg);
        let (fix_sum, fix_count) = fixated_sum(pred, gt, mp);
        Self {
            n,
            cov,
            var_p,
            var_g,
            fix_sum,
            fix_count,
        }
    }

    /// Pearson correlation; NaN (a constant map) becomes 0, as the reference does
    /// after audtorch's `pearsonr`.
    pub fn correlation(&self) -> f64 {
        let r = self.cov / (self.var_p * self.var_g).sqrt();
        if r.is_nan() {
            0.0
        } else {
            r
        }
    }

    /// NSS: the z-scored prediction (population std, no eps) averaged over the
    /// fixated pixels; NaN when none is fixated or the prediction is constant.
    pub fn nss(&self) -> f64 {
        let std = (self.var_p / self.n).sqrt();
        self.fix_sum / std / self.fix_count as f64
    }
}

wide_fn! {
    /// `[Σ dP·dG, Σ dP², Σ dG²]` with `dX = X − mean X`.
    fn centred_sums(pred: &[f32], gt: &[f32], mp: f64, mg: f64) -> [f64; 3] {
        let mut acc = [Sum8::default(); 3];
        zip_lanes(pred, gt, |l, p, g| {
            let (dp, dg) = (p as f64 - mp, g as f64 - mg);
            acc[0].add(l, dp * dg);
            acc[1].add(l, dp * dp);
            acc[2].add(l, dg * dg);
        });
        acc.map(|a| a.total())
    }
}

wide_fn! {
    /// `Σ dP` (as `fixated · dP`) and the count over the pixels whose raw GT is
    /// ≥ [`FIXATION_THRESHOLD`].
    fn fixated_sum(pred: &[f32], gt: &[f32], mp: f64) -> (f64, usize) {
        let mut sum = Sum8::default();
        let mut count = 0;
        zip_lanes(pred, gt, |l, p, g| {
            let fixated = g >= FIXATION_THRESHOLD;
            let weight = if fixated { 1.0 } else { 0.0 };
            sum.add(l, weight * (p as f64 - mp));
            count += fixated as usize;
        });
        (sum.total(), count)
    }
}

/// Pearson correlation of the two maps; NaN (a constant map) becomes 0, as the
/// reference does after audtorch's `pearsonr`.
pub fn correlation(pred: &[f32], gt: &[f32]) -> f64 {
    Centred::new(pred, gt, &PairSummary::new(pred, gt)).correlation()
}

/// Histogram intersection `Σ min(P̂, Ĝ)` of two maps already scaled as the variant
/// wants (each divided by its own sum here). NaN when a sum is 0 or NaN.
pub fn similarity(pred: &[f32], gt: &[f32]) -> f64 {
    similarity_with(pred, gt, sum(pred), sum(gt))
}

/// [`similarity`] with the sums of both maps already taken.
pub(crate) fn similarity_with(pred: &[f32], gt: &[f32], sp: f64, sg: f64) -> f64 {
    // 0/0 (a constant prediction after min-max, or an all-zero map) is NaN in the
    // reference, and `f64::min` would hide it, so it is checked up front.
    if !(sp > 0.0 && sg > 0.0) {
        return f64::NAN;
    }
    min_sum(pred, gt, 1.0 / sp, 1.0 / sg)
}

wide_fn! {
    /// `Σ min(P · ip, G · ig)` in float64.
    fn min_sum(pred: &[f32], gt: &[f32], ip: f64, ig: f64) -> f64 {
        let mut total = Sum8::default();
        zip_lanes(pred, gt, |l, p, g| {
            total.add(l, (p as f64 * ip).min(g as f64 * ig))
        });
        total.total()
    }
}

/// MIT `similarity.m`: each map that has a nonzero value is min-max normalised and
/// divided by its sum (an all-zero map stays zero), then `Σ min`. NaN for a constant
/// nonzero map (0/0 in the min-max step).
pub fn similarity_mit(pred: &[f32], gt: &[f32]) -> f64 {
    fn unit(values: &[f32]) -> Vec<f64> {
        if values.iter().all(|&v| v == 0.0) {
            return vec![0.0; values.len()];
        }
        let mm = crate::numeric::min_max_normalise(values);
        let inv = 1.0 / sum(&mm);
        mm.iter().map(|&v| v as f64 * inv).collect()
    }
    let (p, g) = (unit(pred), unit(gt));
    p.iter()
        .zip(&g)
        .map(|(&a, &b)| {
            if a.is_nan() || b.is_nan() {
                f64::NAN
            } else {
                a.min(b)
            }
        })
        .sum()
}

/// Normalised scanpath saliency: the z-scored raw prediction (population std, no eps)
/// averaged over the pixels where the **raw** ground truth is ≥ 0.7 − 1e-6.
/// NaN when no pixel qualifies or the prediction is constant.
pub fn nss(pred: &[f32], gt: &[f32]) -> f64 {
    Centred::new(pred, gt, &PairSummary::new(pred, gt)).nss()
}
