//! The gaze loss and the predicted map: `L_gaze = BCE(Ĝ, G) + λ_KL · KL(G ‖ Ĝ)`, `Ĝ = σ(logits)`.
//!
//! What it is: paper eq. gaze-loss (App. A.2.1) on logits `(B, H, W)` and a ground truth `G`
//! in [0, 1] of the same shape (the 8-bit gaze map / 255, resized to 256×256), plus the
//! 8-bit heatmap of a prediction. What it is not: the evaluation metrics (`focusdrive-metrics`)
//! nor the weighting `λ_g` against the language-model loss (the training loop's).
//!
//! - **BCE** is torch's `F.binary_cross_entropy_with_logits(logits, G)` (mean over pixels
//!   and batch), in its stable form `(1 − G)·x − log σ(x)`.
//! - **KL** is LLada's `KLDivergence` per sample (ε = 1e-7 in the three places of
//!   `../shared/spec/gaze-metrics-and-data.md` §1.3, the same as `focusdrive-metrics`' KLdiv),
//!   then the mean over the batch — LLada sums over the batch instead; for B = 1 the two agree.
//!   In torch, with `p, g` of shape `(B, H, W)`:
//!   `P = p / (1e-7 + p.sum((1, 2), keepdim=True))`, `Q = g / (1e-7 + g.sum((1, 2), keepdim=True))`,
//!   `kl = (Q * torch.log(1e-7 + Q / (1e-7 + P))).sum((1, 2)).mean()`.

use crate::error::{ModelError, Result};
use candle_core::{DType, Tensor};

/// The paper's `λ_KL` (App. A.2.1): `L_gaze = bce + 0.5 · kl`.
pub const KL_WEIGHT: f64 = 0.5;

/// The ε of the KL term (LLada's `KLDivergence`).
pub const KL_EPS: f64 = 1e-7;

/// The two terms of the gaze loss, each a scalar f32 tensor carrying gradients.
#[derive(Debug, Clone)]
pub struct GazeLoss {
    /// Binary cross-entropy of `σ(logits)` against `G`, mean over batch and pixels.
    pub bce: Tensor,
    /// `KL(G ‖ Ĝ)` of the unit-sum maps, summed over pixels, mean over the batch.
    pub kl: Tensor,
}

impl GazeLoss {
    /// `bce + kl_weight · kl` (the paper uses [`KL_WEIGHT`]).
    pub fn total(&self, kl_weight: f64) -> Result<Tensor> {
        Ok((&self.bce + (&self.kl * kl_weight)?)?)
    }
}

/// `log σ(x) = (x − |x|)/2 − ln(1 + e^{−|x|})`: finite for every finite `x`, and its
/// backward is `1 − σ(x)` everywhere (at 0 too: the `(x − |x|)/2` form gives the min its
/// one-sided slope 0 there, where candle's `minimum` would split 0.5).
fn log_sigmoid(x: &Tensor) -> Result<Tensor> {
    let abs = x.abs()?;
    let half_min = ((x - &abs)? * 0.5)?;
    Ok((half_min - (abs.neg()?.exp()? + 1.0)?.log()?)?)
}

/// `Ĝ = σ(logits)` in f32, the predicted gaze map in (0, 1), differentiable and stable
/// (`exp(log σ(x))`, no overflow for large |x|).
pub fn sigmoid(logits: &Tensor) -> Result<Tensor> {
    Ok(log_sigmoid(&logits.to_dtype(DType::F32)?)?.exp()?)
}

/// The gaze loss of logits `(B, H, W)` against `target` `(B, H, W)` with values in [0, 1].
/// Returns `(bce, kl)`; the caller forms `bce + λ_KL · kl` ([`GazeLoss::total`]).
///
/// Errors when the shapes differ or are not 3-D, or when a target value lies outside [0, 1]
/// (an 8-bit map not divided by 255).
pub fn gaze_loss(logits: &Tensor, target: &Tensor) -> Result<GazeLoss> {
    if logits.dims() != target.dims() || logits.rank() != 3 {
        return Err(ModelError::GazeLossShapes {
            logits: logits.dims().to_vec(),
            target: target.dims().to_vec(),
        });
    }
    let x = logits.to_dtype(DType::F32)?;
    let g = target.to_dtype(DType::F32)?.detach();
    let (lo, hi) = (
        g.min_all()?.to_scalar::<f32>()?,
        g.max_all()?.to_scalar::<f32>()?,
    );
    if !(lo >= 0.0 && hi <= 1.0) {
        return Err(ModelError::GazeTargetRange { lo, hi });
    }
    // 1. BCE with logits: (1 − G)·x − log σ(x), mean over everything.
    let log_p = log_sigmoid(&x)?;
    let bce = ((1.0 - &g)?.mul(&x)? - &log_p)?.mean_all()?;
    // 2. KL(G ‖ Ĝ) of the unit-sum maps per sample: (B, H·W) → (B) → mean.
    let p = log_p.exp()?.flatten_from(1)?;
    let q = g.flatten_from(1)?;
    let p = p.broadcast_div(&(p.sum_keepdim(1)? + KL_EPS)?)?;
    let q = q.broadcast_div(&(q.sum_keepdim(1)? + KL_EPS)?)?;
    let ratio = ((q.broadcast_div(&(p + KL_EPS)?)? + KL_EPS)?).log()?;
    let kl = (q * ratio)?.sum(1)?.mean(0)?;
    Ok(GazeLoss { bce, kl })
}

/// One predicted map as 8-bit levels: logits `(H, W)` → `round(255 · σ(x))`, row-major.
///
/// No min–max stretch: the level keeps the absolute probability, so a flat prediction stays
/// flat and the metrics (which min–max normalise where LLada does) see the map as it is.
/// Rounding is half away from zero (`f32::round`).
pub fn heatmap_u8(logits_row: &Tensor) -> Result<Vec<u8>> {
    if logits_row.rank() != 2 {
        return Err(ModelError::TensorShape {
            what: "gaze heatmap: logits",
            shape: logits_row.dims().to_vec(),
            expected: "one map (H, W), e.g. row b of the adapter's (B, H, W) output",
        });
    }
    let p = sigmoid(logits_row)?.flatten_all()?.to_vec1::<f32>()?;
    Ok(p.into_iter()
        .map(|v| (v * 255.0).round().clamp(0.0, 255.0) as u8)
        .collect())
}
