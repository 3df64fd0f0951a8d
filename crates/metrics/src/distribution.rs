//! The distribution-based metrics: KLdiv, CC, SIM and NSS, as LLada's
//! `utils/sal_metrics.py` computes them (spec `gaze-metrics-and-data.md` §1.3).
//!
//! These four are computed in float64; the reference reduces in float32 torch, and
//! the difference (≤ 1.2e-6 for KLdiv, 7e-5 for NSS at values near 77) is far below
//! what any table prints. They are not the MIT benchmark's definitions: KLdiv uses
//! eps = 1e-7 in three places, and SIM min-max normalises only the prediction (the
//! `mit` variant normalises both, as MIT's `similarity.m`).

/// Fixation threshold of the reference, `float32(0.7 − 1e-6)`, compared in float32.
pub const FIXATION_THRESHOLD: f32 = (0.7f64 - 1e-6) as f32;

const EPS: f64 = 1e-7;

fn sum(values: &[f32]) -> f64 {
    values.iter().map(|&v| v as f64).sum()
}

/// KL divergence of the ground truth from the prediction (natural log):
/// `Σ q · ln(1e-7 + q / (1e-7 + p))` with `p = P / (1e-7 + ΣP)`, `q = G / (1e-7 + ΣG)`.
pub fn kl_divergence(pred: &[f32], gt: &[f32]) -> f64 {
    let p_norm = EPS + sum(pred);
    let g_norm = EPS + sum(gt);
    pred.iter()
        .zip(gt)
        .map(|(&p, &g)| {
            let p = p as f64 / p_norm;
            let q = g as f64 / g_norm;
            q * (EPS + q / (EPS + p)).ln()
        })
        .sum()
}

/// Pearson correlation of the two maps; NaN (a constant map) becomes 0, as the
/// reference does after audtorch's `pearsonr`.
pub fn correlation(pred: &[f32], gt: &[f32]) -> f64 {
    let n = pred.len() as f64;
    let mean_p = sum(pred) / n;
    let mean_g = sum(gt) / n;
    let (mut cov, mut var_p, mut var_g) = (0.0, 0.0, 0.0);
    for (&p, &g) in pred.iter().zip(gt) {
        let dp = p as f64 - mean_p;
        let dg = g as f64 - mean_g;
        cov += dp * dg;
        var_p += dp * dp;
        var_g += dg * dg;
    }
    let r = cov / (var_p * var_g).sqrt();
    if r.is_nan() {
        0.0
    } else {
        r
    }
}

/// Histogram intersection `Σ min(P̂, Ĝ)` of two maps already scaled as the variant
/// wants (each divided by its own sum here). NaN when a sum is 0 or NaN.
pub fn similarity(pred: &[f32], gt: &[f32]) -> f64 {
    let sp = sum(pred);
    let sg = sum(gt);
    // 0/0 (a constant prediction after min-max, or an all-zero map) is NaN in the
    // reference, and `f64::min` would hide it, so it is checked up front.
    if !(sp > 0.0 && sg > 0.0) {
        return f64::NAN;
    }
    pred.iter()
        .zip(gt)
        .map(|(&p, &g)| (p as f64 / sp).min(g as f64 / sg))
        .sum()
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
        let total = sum(&mm);
        mm.iter().map(|&v| v as f64 / total).collect()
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
    let n = pred.len() as f64;
    let mean = sum(pred) / n;
    let var = pred.iter().map(|&p| (p as f64 - mean).powi(2)).sum::<f64>() / n;
    let std = var.sqrt();
    let (mut total, mut count) = (0.0, 0usize);
    for (&p, &g) in pred.iter().zip(gt) {
        if g >= FIXATION_THRESHOLD {
            total += (p as f64 - mean) / std;
            count += 1;
        }
    }
    total / count as f64
}
