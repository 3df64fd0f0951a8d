//! The distribution-based metrics: KLdiv, CC, SIM and NSS, as LLada's
//! `utils/sal_metrics.py` computes them (spec `gaze-metrics-and-data.md` §1.3).
//!
//! These four are computed in float64 with eight interleaved accumulators (so the
//! loops vectorise); the reference reduces in float32 torch, and the difference
//! (≤ 1.2e-6 for KLdiv, 7e-5 for NSS at values near 77) is far below what any table
//! prints. They are not the MIT benchmark's definitions: KLdiv uses eps = 1e-7 in
//! three places, and SIM min-max normalises only the prediction (MIT's
//! `similarity.m`, [`similarity_mit`], normalises both).

/// Fixation threshold of the reference, `float32(0.7 − 1e-6)`, compared in float32.
pub const FIXATION_THRESHOLD: f32 = (0.7f64 - 1e-6) as f32;

const EPS: f64 = 1e-7;
const LANES: usize = 8;

/// `Σ f(a[i], b[i])` in float64 with eight accumulators.
#[inline(always)]
fn sum_pairs(a: &[f32], b: &[f32], f: impl Fn(f64, f64) -> f64) -> f64 {
    let mut acc = [0.0f64; LANES];
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (xa, xb) in ca.zip(cb) {
        for l in 0..LANES {
            acc[l] += f(xa[l] as f64, xb[l] as f64);
        }
    }
    let tail: f64 = ra
        .iter()
        .zip(rb)
        .map(|(&x, &y)| f(x as f64, y as f64))
        .sum();
    acc.iter().sum::<f64>() + tail
}

fn sum(values: &[f32]) -> f64 {
    sum_pairs(values, values, |x, _| x)
}

/// KL divergence of the ground truth from the prediction (natural log):
/// `Σ q · ln(1e-7 + q / (1e-7 + p))` with `p = P / (1e-7 + ΣP)`, `q = G / (1e-7 + ΣG)`.
///
/// The logarithm is taken in float32, as the float32 reference takes it; the rest
/// is float64.
pub fn kl_divergence(pred: &[f32], gt: &[f32]) -> f64 {
    let inv_p = 1.0 / (EPS + sum(pred));
    let inv_g = 1.0 / (EPS + sum(gt));
    let mut total = 0.0;
    for (&p, &g) in pred.iter().zip(gt) {
        let p = p as f64 * inv_p;
        total += if g == 0.0 {
            // q = 0: the term is 0 · ln(1e-7 + 0 / (1e-7 + p)), which is 0 unless the
            // quotient is NaN; `0 · (0 / (1e-7 + p))` has the same NaN cases, no log.
            0.0 * (0.0 / (EPS + p))
        } else {
            let q = g as f64 * inv_g;
            q * ((EPS + q / (EPS + p)) as f32).ln() as f64
        };
    }
    total
}

/// Pearson correlation of the two maps; NaN (a constant map) becomes 0, as the
/// reference does after audtorch's `pearsonr`.
pub fn correlation(pred: &[f32], gt: &[f32]) -> f64 {
    let n = pred.len() as f64;
    let (mp, mg) = (sum(pred) / n, sum(gt) / n);
    let cov = sum_pairs(pred, gt, |p, g| (p - mp) * (g - mg));
    let var_p = sum_pairs(pred, pred, |p, _| (p - mp) * (p - mp));
    let var_g = sum_pairs(gt, gt, |g, _| (g - mg) * (g - mg));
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
    let (ip, ig) = (1.0 / sp, 1.0 / sg);
    sum_pairs(pred, gt, |p, g| (p * ip).min(g * ig))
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
    let n = pred.len() as f64;
    let mean = sum(pred) / n;
    let std = (sum_pairs(pred, pred, |p, _| (p - mean) * (p - mean)) / n).sqrt();
    let fixated = |g: f64| (g as f32 >= FIXATION_THRESHOLD) as u8 as f64;
    let count = sum_pairs(gt, gt, |g, _| fixated(g));
    let total = sum_pairs(pred, gt, |p, g| fixated(g) * (p - mean));
    total / std / count
}
