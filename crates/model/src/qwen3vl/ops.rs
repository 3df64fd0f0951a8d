//! Differentiable building blocks shared by the vision tower and the text decoder.
//!
//! What it is: the linear layer, RMSNorm, LayerNorm, softmax, rotate-half and the two GELUs
//! written from elementary candle ops, so that gradients flow through every one of them.
//! What it is not: fused kernels — candle's fused `softmax_last_dim`, `rms_norm`,
//! `layer_norm` and rope ops silently drop gradients (measured in this project), so they
//! are never used here (the CPU fast paths in `fast.rs` carry their own backward).
//! Numerics follow transformers: norms compute in f32 and cast back.
//!
//! Mixed precision: every layer computes in the dtype of its *input* (the activation dtype)
//! and casts its parameters to it at their use — a no-op (the same tensor) when they already
//! have it, so f32 weights with f32 activations run exactly the ops they always ran. With f32
//! trainable weights and bf16 activations (`Qwen3Vl::with_compute_dtype`) the cast is
//! differentiable: the gradient comes back through it in f32, onto the f32 variable. The
//! f32 islands stay f32 whatever the activation dtype: the normalisation of RMSNorm and
//! LayerNorm (and LayerNorm's affine part, with the f32 weights as they are), the softmax.

use candle_core::{DType, Module, Result, Tensor, D};
use candle_nn::{Init, VarBuilder};

/// `nn.Linear`: `x · Wᵀ + b` with W `(out, in)` under `weight` (and `bias`), as candle's
/// `Linear` and with its initialisation.
///
/// An f32 weight that is not a trainable variable (a loaded checkpoint) is stored transposed
/// and contiguous, `Wᵀ` `(in, out)`, in place of W: gemm then reads its right-hand side in
/// order, measured 3–20 % faster on the benchmark shapes (CPU, 1 thread). Trainable weights
/// (`VarMap`) keep candle's layout, since an optimiser updates them in place, and so do bf16
/// weights: the bf16 product streams W's rows, contiguous along k, in a decoding step (the
/// patched candle's `bf16_matmul`), and no transposed copy doubles the weights' memory.
#[derive(Debug, Clone)]
pub(crate) struct Linear {
    inner: candle_nn::Linear,
    weight_t: Option<Tensor>,
}

impl Linear {
    /// Loads `weight` `(out, in)` and, with `bias`, `bias` `(out)`.
    pub(crate) fn new(in_dim: usize, out_dim: usize, bias: bool, vb: VarBuilder) -> Result<Self> {
        let inner = candle_nn::linear_b(in_dim, out_dim, bias, vb)?;
        if inner.weight().is_variable() || inner.weight().dtype() != DType::F32 {
            return Ok(Self {
                inner,
                weight_t: None,
            });
        }
        let weight_t = inner.weight().t()?.contiguous()?;
        Ok(Self {
            inner: candle_nn::Linear::new(weight_t.t()?, inner.bias().cloned()),
            weight_t: Some(weight_t),
        })
    }
}

impl Module for Linear {
    /// `x · Wᵀ + b` in the dtype of `x`, W and b cast to it at their use (module doc).
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let dtype = x.dtype();
        let Some(wt) = &self.weight_t else {
            if self.inner.weight().dtype() == dtype {
                return self.inner.forward(x);
            }
            let bias = self.inner.bias().map(|b| b.to_dtype(dtype)).transpose()?;
            return candle_nn::Linear::new(self.inner.weight().to_dtype(dtype)?, bias).forward(x);
        };
        let wt = wt.to_dtype(dtype)?;
        let dims = x.dims();
        let k = x.dim(D::Minus1)?;
        let y = x.reshape(((), k))?.matmul(&wt)?;
        let mut out = dims.to_vec();
        if let Some(last) = out.last_mut() {
            *last = wt.dim(1)?;
        }
        let y = y.reshape(out)?;
        match self.inner.bias() {
            Some(b) => y.broadcast_add(&b.to_dtype(dtype)?),
            None => Ok(y),
        }
    }
}

/// `xf` `(…, n)` f32 over its last dimension: `(xf − μ) / √(mean((xf − μ)²) + ε)` with
/// `centre` (LayerNorm, biased variance), else `xf / √(mean(xf²) + ε)` (RMSNorm). One fused
/// pass on CPU (`fast::Normalize`), the elementary form elsewhere.
fn normalize(xf: &Tensor, centre: bool, eps: f64) -> Result<Tensor> {
    if xf.device().is_cpu() {
        return xf
            .contiguous()?
            .apply_op1(super::fast::Normalize { centre, eps });
    }
    let xc = if centre {
        xf.broadcast_sub(&xf.mean_keepdim(D::Minus1)?)?
    } else {
        xf.clone()
    };
    let var = xc.sqr()?.mean_keepdim(D::Minus1)?;
    xc.broadcast_div(&(var + eps)?.sqrt()?)
}

/// RMSNorm as `Qwen3VLTextRMSNorm`: `w * (x_f32 * rsqrt(mean(x_f32²) + eps)).to(dtype)`, with
/// `w` cast to the input dtype (as a bf16 checkpoint's weight is).
#[derive(Debug, Clone)]
pub(crate) struct RmsNorm {
    weight: Tensor,
    eps: f64,
}

impl RmsNorm {
    /// Loads `weight` of shape `[dim]`.
    pub(crate) fn new(dim: usize, eps: f64, vb: VarBuilder) -> Result<Self> {
        let weight = vb.get_with_hints(dim, "weight", Init::Const(1.0))?;
        Ok(Self { weight, eps })
    }
}

impl Module for RmsNorm {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let dtype = x.dtype();
        let normed = normalize(&x.to_dtype(DType::F32)?, false, self.eps)?;
        normed
            .to_dtype(dtype)?
            .broadcast_mul(&self.weight.to_dtype(dtype)?)
    }
}

/// LayerNorm with affine weight and bias, as `nn.LayerNorm` (biased variance): normalised and
/// scaled in f32, cast to the input dtype once at the end.
#[derive(Debug, Clone)]
pub(crate) struct LayerNorm {
    weight: Tensor,
    bias: Tensor,
    eps: f64,
}

impl LayerNorm {
    /// Loads `weight` and `bias` of shape `[dim]`.
    pub(crate) fn new(dim: usize, eps: f64, vb: VarBuilder) -> Result<Self> {
        let weight = vb.get_with_hints(dim, "weight", Init::Const(1.0))?;
        let bias = vb.get_with_hints(dim, "bias", Init::Const(0.0))?;
        Ok(Self { weight, bias, eps })
    }
}

impl Module for LayerNorm {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let dtype = x.dtype();
        let normed = normalize(&x.to_dtype(DType::F32)?, true, self.eps)?;
        // PyTorch's layer_norm applies the affine part in f32 and casts once at the end.
        normed
            .broadcast_mul(&self.weight.to_dtype(DType::F32)?)?
            .broadcast_add(&self.bias.to_dtype(DType::F32)?)?
            .to_dtype(dtype)
    }
}

/// Softmax over the last dimension in f32, cast back to the input dtype (as
/// `softmax(..., dtype=torch.float32).to(query.dtype)`); the max shift is detached.
pub(crate) fn softmax_last(x: &Tensor) -> Result<Tensor> {
    let dtype = x.dtype();
    let xf = x.to_dtype(DType::F32)?;
    if xf.device().is_cpu() {
        return xf
            .contiguous()?
            .apply_op1(super::fast::SoftmaxLast { scale: 1.0 })?
            .to_dtype(dtype);
    }
    let max = xf.max_keepdim(D::Minus1)?.detach();
    let num = xf.broadcast_sub(&max)?.exp()?;
    let den = num.sum_keepdim(D::Minus1)?;
    num.broadcast_div(&den)?.to_dtype(dtype)
}

/// `op` on `x` through a CPU fast path of `fast.rs`, which is f32: an f32 tensor as it is, a
/// bf16 one widened and its result rounded back (as PyTorch's bf16 CPU kernel of one activation
/// computes in f32 and rounds once; candle's bf16 ops would round after every step). `None`
/// elsewhere (other devices and dtypes take the elementary ops).
fn cpu_f32(x: &Tensor, op: impl FnOnce(&Tensor) -> Result<Tensor>) -> Option<Result<Tensor>> {
    if !x.device().is_cpu() {
        return None;
    }
    match x.dtype() {
        DType::F32 => Some(op(x)),
        DType::BF16 => Some(
            x.to_dtype(DType::F32)
                .and_then(|xf| op(&xf))
                .and_then(|y| y.to_dtype(DType::BF16)),
        ),
        _ => None,
    }
}

/// SiLU `x·σ(x)` (the fused CPU path in `fast.rs`, candle's `silu` elsewhere).
pub(crate) fn silu(x: &Tensor) -> Result<Tensor> {
    cpu_f32(x, |x| x.contiguous()?.apply_op1(super::fast::Silu)).unwrap_or_else(|| x.silu())
}

/// `softmax_last(x · scale)` (attention scores); on CPU in f32 the scaling is fused into the
/// softmax pass, with the same f32 products. Other dtypes scale as [`scale_scores`] does.
pub(crate) fn scaled_softmax_last(x: &Tensor, scale: f64) -> Result<Tensor> {
    if x.device().is_cpu() && x.dtype() == DType::F32 && scale > 0.0 {
        return x.contiguous()?.apply_op1(super::fast::SoftmaxLast {
            scale: scale as f32,
        });
    }
    if x.device().is_cpu() && x.dtype() == DType::BF16 && scale > 0.0 && !x.track_op() {
        // The chain below in one pass, the same bits (no backward: nothing needs one here).
        return x.contiguous()?.apply_op1(super::fast::ScaledSoftmaxBf16 {
            scale: scale as f32,
        });
    }
    softmax_last(&scale_scores(x, scale)?)
}

/// `x · scale` in the dtype of `x`. A bf16 `x` is multiplied in f32 by the f32 scale and rounded
/// once, as PyTorch's `scores * scaling` computes a bf16 tensor times a Python float (candle's
/// bf16 `affine` would round the scale to bf16 first, and runs element by element on the CPU).
pub(crate) fn scale_scores(x: &Tensor, scale: f64) -> Result<Tensor> {
    if x.dtype() == DType::BF16 {
        return (x.to_dtype(DType::F32)? * scale)?.to_dtype(DType::BF16);
    }
    x * scale
}

/// `rotate_half(u) = [−u[d/2:], u[:d/2]]` over the last dimension.
pub(crate) fn rotate_half(x: &Tensor) -> Result<Tensor> {
    let d = x.dim(D::Minus1)?;
    let x1 = x.narrow(D::Minus1, 0, d / 2)?;
    let x2 = x.narrow(D::Minus1, d / 2, d - d / 2)?;
    Tensor::cat(&[&x2.neg()?, &x1], D::Minus1)
}

/// `x·cos + rotate_half(x)·sin`, with `cos`/`sin` broadcast against `x`.
pub(crate) fn apply_rope(x: &Tensor, cos: &Tensor, sin: &Tensor) -> Result<Tensor> {
    x.broadcast_mul(cos)?
        .add(&rotate_half(x)?.broadcast_mul(sin)?)
}

/// [`apply_rope`] for `x` `(R, H, d)` with per-row tables `cos`, `sin` `(R, d)` shared by
/// the H heads (the fused CPU f32 path in `fast.rs`, the elementary form elsewhere).
pub(crate) fn rope_rows(x: &Tensor, cos: &Tensor, sin: &Tensor) -> Result<Tensor> {
    // bf16 takes the elementary ops: PyTorch rounds `q·cos` and `rotate_half(q)·sin` and their
    // sum to bf16 one by one, as candle's bf16 ops do.
    if x.device().is_cpu() && [x.dtype(), cos.dtype(), sin.dtype()] == [DType::F32; 3] {
        x.contiguous()?.apply_op3(
            &cos.contiguous()?,
            &sin.contiguous()?,
            super::fast::RopeRows,
        )
    } else {
        apply_rope(x, &cos.unsqueeze(1)?, &sin.unsqueeze(1)?)
    }
}

/// The vision MLP activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Gelu {
    /// `gelu_pytorch_tanh`: `0.5x(1 + tanh(√(2/π)(x + 0.044715x³)))`.
    Tanh,
    /// Exact erf GELU (`nn.GELU()`), used by the mergers.
    Erf,
}

impl Gelu {
    /// Applies the activation.
    pub(crate) fn apply(self, x: &Tensor) -> Result<Tensor> {
        match self {
            Gelu::Tanh => cpu_f32(x, |x| x.contiguous()?.apply_op1(super::fast::GeluTanh))
                .unwrap_or_else(|| x.gelu()),
            Gelu::Erf => cpu_f32(x, |x| x.contiguous()?.apply_op1(super::fast::GeluErf))
                .unwrap_or_else(|| x.gelu_erf()),
        }
    }
}

/// Replaces rows `idx` of a 2-D tensor `x` `(R, D)` by `rows` `(K, D)`, differentiably in
/// both (as `masked_scatter`): `x·keep + index_add(0, idx, rows)`.
pub(crate) fn replace_rows(x: &Tensor, idx: &[u32], rows: &Tensor) -> Result<Tensor> {
    let (r, _) = x.dims2()?;
    let mut keep = vec![1f32; r];
    for &i in idx {
        keep[i as usize] = 0.0;
    }
    let keep = Tensor::from_vec(keep, (r, 1), x.device())?.to_dtype(x.dtype())?;
    let idx_t = Tensor::from_slice(idx, idx.len(), x.device())?;
    x.broadcast_mul(&keep)?
        .index_add(&idx_t, &rows.to_dtype(x.dtype())?, 0)
}

/// Adds `rows` `(K, D)` to rows `idx` of `x` `(R, D)` (the deepstack injection).
pub(crate) fn add_rows(x: &Tensor, idx: &[u32], rows: &Tensor) -> Result<Tensor> {
    let idx_t = Tensor::from_slice(idx, idx.len(), x.device())?;
    x.index_add(&idx_t, &rows.to_dtype(x.dtype())?, 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use candle_nn::VarMap;
    use std::collections::HashMap;

    #[test]
    fn linear_from_constants_matches_the_trainable_layout() {
        let dev = &Device::Cpu;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, dev);
        let trainable = Linear::new(24, 40, true, vb.pp("fc")).unwrap();
        assert!(trainable.weight_t.is_none());
        // Non-zero bias so that the bias path is exercised too.
        let weights: HashMap<String, Tensor> = varmap
            .data()
            .lock()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.clone(), (v.as_tensor().detach() + 0.5).unwrap()))
            .collect();
        let vb = VarBuilder::from_tensors(weights.clone(), DType::F32, dev);
        let frozen = Linear::new(24, 40, true, vb.pp("fc")).unwrap();
        assert!(frozen.weight_t.is_some());
        let reference = candle_nn::Linear::new(
            weights["fc.weight"].clone(),
            Some(weights["fc.bias"].clone()),
        );
        let x = Tensor::randn(0f32, 1.0, (2, 7, 24), dev).unwrap();
        let (a, b) = (frozen.forward(&x).unwrap(), reference.forward(&x).unwrap());
        assert_eq!(a.dims(), &[2, 7, 40]);
        let diff: f32 = (a - b)
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap()
            .to_scalar()
            .unwrap();
        assert!(diff < 1e-5, "{diff}");
    }
}
