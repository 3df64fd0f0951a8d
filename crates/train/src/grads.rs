//! Gradient accumulation over micro-batches and global-norm clipping.
//!
//! What it is: [`Grads`], the `.grad` fields of torch parameters — per-parameter f32 sums of
//! scaled gradients taken from several candle `GradStore`s, so each micro-batch's graph can be
//! dropped before the next forward — and [`clip_grad_norm`], `torch.nn.utils.clip_grad_norm_`.
//! What it is not: a loss — scaling each micro-batch by `1/accum` is the caller's choice.

use crate::error::{Result, TrainError};
use crate::param::Param;
use candle_core::backprop::GradStore;
use candle_core::{DType, Tensor, TensorId};
use std::collections::HashMap;

/// Accumulated gradients, keyed by the parameter's variable (its `TensorId`), kept in f32 and
/// in the order parameters first received one (the order of the norm sum in
/// [`clip_grad_norm`], so a run is reproducible bit for bit).
#[derive(Debug, Clone, Default)]
pub struct Grads {
    order: Vec<(TensorId, Tensor)>,
    index: HashMap<TensorId, usize>,
}

impl Grads {
    /// No gradients (as `optimizer.zero_grad(set_to_none=True)`).
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds `scale · ∂/∂p` from `store` to each parameter of `params` that has a gradient
    /// there; parameters without one are left as they were (possibly without a gradient).
    pub fn add(&mut self, store: &GradStore, params: &[&Param], scale: f64) -> Result<()> {
        for p in params {
            let Some(g) = store.get(p.var.as_tensor()) else {
                continue;
            };
            let g = g.detach().to_dtype(DType::F32)?;
            let g = if scale == 1.0 {
                g
            } else {
                g.affine(scale, 0.0)?
            };
            self.accumulate(p, g)?;
        }
        Ok(())
    }

    /// Adds `grad` (the parameter's shape) to `p`'s gradient, as `p.grad += grad`.
    pub fn accumulate(&mut self, p: &Param, grad: Tensor) -> Result<()> {
        if grad.dims() != p.var.dims() {
            return Err(TrainError::ShapeMismatch {
                name: p.name.clone(),
                expected: p.var.dims().to_vec(),
                found: grad.dims().to_vec(),
                context: "gradient".into(),
            });
        }
        let grad = grad.detach().to_dtype(DType::F32)?;
        let id = p.var.id();
        match self.index.get(&id) {
            Some(&i) => {
                let sum = (&self.order[i].1 + &grad)?;
                self.order[i].1 = sum;
            }
            None => {
                self.index.insert(id, self.order.len());
                self.order.push((id, grad));
            }
        }
        Ok(())
    }

    /// `p`'s accumulated gradient (f32), if it received one.
    pub fn get(&self, p: &Param) -> Option<&Tensor> {
        self.index.get(&p.var.id()).map(|&i| &self.order[i].1)
    }

    /// How many parameters have a gradient.
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// Whether no parameter has a gradient.
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }
}

/// `torch.nn.utils.clip_grad_norm_(params, max_norm)` (L2): the total norm
/// `‖(‖g₁‖, …, ‖gₙ‖)‖₂` in f32, then every gradient multiplied in place by
/// `min(max_norm / (total + 1e-6), 1)`. Returns the total norm before clipping; a NaN or
/// infinite norm is an error and leaves the gradients untouched. No gradients: 0.
pub fn clip_grad_norm(grads: &mut Grads, max_norm: f64) -> Result<f64> {
    if !(max_norm.is_finite() && max_norm > 0.0) {
        return Err(TrainError::InvalidSetting {
            field: "max_norm",
            value: max_norm.to_string(),
            expected: "a finite norm > 0",
        });
    }
    if grads.is_empty() {
        return Ok(0.0);
    }
    // (n) per-gradient norms, stacked as torch stacks them before its second vector_norm.
    let norms = grads
        .order
        .iter()
        .map(|(_, g)| g.sqr()?.sum_all()?.sqrt())
        .collect::<candle_core::Result<Vec<_>>>()?;
    let total = Tensor::stack(&norms, 0)?
        .sqr()?
        .sum_all()?
        .sqrt()?
        .to_scalar::<f32>()?;
    if !total.is_finite() {
        return Err(TrainError::NonFiniteNorm {
            norm: f64::from(total),
        });
    }
    // Quirk reproduced: torch writes `max_norm / (total_norm + 1e-6)` with a tensor on the
    // right, which `Tensor.__rtruediv__` evaluates as `reciprocal(total + 1e-6) * max_norm`,
    // all in f32.
    let coef = ((1.0f32 / (total + 1e-6f32)) * max_norm as f32).min(1.0);
    // torch multiplies even when the clamped coefficient is 1 (exact, so skipped here).
    if coef < 1.0 {
        for (_, g) in grads.order.iter_mut() {
            *g = g.affine(f64::from(coef), 0.0)?;
        }
    }
    Ok(f64::from(total))
}
