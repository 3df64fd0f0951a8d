//! AdamW exactly as `torch.optim.AdamW` (single-tensor path, the default on CPU).
//!
//! What it is: decoupled weight decay, then the moment updates, then the bias-corrected step,
//! written with the same f32 operations in the same order as torch's `_single_tensor_adam`
//! (`decoupled_weight_decay=True`, no amsgrad, no maximize), on the parameters' own device.
//! Per parameter, with `lr` the group lr times the schedule factor and `t` its own step count:
//!
//! ```text
//! p ← p·(1 − lr·wd)
//! m ← m + (1 − β₁)·(g − m)                    (exp_avg.lerp_(g, 1 − β₁))
//! v ← v·β₂ + ((1 − β₂)·g)·g                   (exp_avg_sq.mul_(β₂).addcmul_(g, g, 1 − β₂))
//! p ← p + (−lr/(1 − β₁ᵗ))·m / (√v / √(1 − β₂ᵗ) + ε)
//! ```
//!
//! What it is not: torch's foreach or fused kernels (CUDA defaults), whose roundings differ in
//! the last bits. State (moments) is f32 whatever the parameter dtype; the update is computed
//! in f32 and cast back.

use crate::error::{Result, TrainError};
use crate::grads::Grads;
use crate::param::{all_params, check_unique_names, ParamGroup};
use candle_core::{DType, Tensor};
use std::collections::{HashMap, HashSet};

/// AdamW hyper-parameters shared by all groups (torch defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamWConfig {
    /// First-moment decay β₁ (0.9).
    pub beta1: f64,
    /// Second-moment decay β₂ (0.999).
    pub beta2: f64,
    /// Denominator term ε (1e-8).
    pub eps: f64,
}

impl Default for AdamWConfig {
    fn default() -> Self {
        Self {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

/// The state-tensor key holding [`AdamW::step_count`].
pub const STEP_COUNT_KEY: &str = "step_count";

/// One parameter's state (torch's `state[p]`), created at its first gradient.
#[derive(Debug, Clone)]
struct Moments {
    exp_avg: Tensor,
    exp_avg_sq: Tensor,
    step: u64,
}

/// `torch.optim.AdamW` over named parameter groups.
#[derive(Debug, Clone)]
pub struct AdamW {
    groups: Vec<ParamGroup>,
    cfg: AdamWConfig,
    /// `state[g][i]` for `groups[g].params[i]`.
    state: Vec<Vec<Option<Moments>>>,
    step_count: u64,
}

fn check_range(field: &'static str, v: f64, ok: bool, expected: &'static str) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(TrainError::InvalidSetting {
            field,
            value: v.to_string(),
            expected,
        })
    }
}

impl AdamW {
    /// An optimiser over `groups` (which share their variables with the caller's copies).
    /// Checks the ranges torch checks and that parameter names are distinct.
    pub fn new(groups: Vec<ParamGroup>, cfg: AdamWConfig) -> Result<Self> {
        let in_unit = |b: f64| (0.0..1.0).contains(&b);
        check_range("beta1", cfg.beta1, in_unit(cfg.beta1), "0 ≤ β₁ < 1")?;
        check_range("beta2", cfg.beta2, in_unit(cfg.beta2), "0 ≤ β₂ < 1")?;
        check_range("eps", cfg.eps, cfg.eps >= 0.0, "ε ≥ 0")?;
        for g in &groups {
            check_range("lr", g.lr, g.lr >= 0.0, "a learning rate ≥ 0")?;
            check_range(
                "weight_decay",
                g.weight_decay,
                g.weight_decay >= 0.0,
                "a weight decay ≥ 0",
            )?;
        }
        check_unique_names(&groups)?;
        let state = groups.iter().map(|g| vec![None; g.params.len()]).collect();
        Ok(Self {
            groups,
            cfg,
            state,
            step_count: 0,
        })
    }

    /// The parameter groups.
    pub fn groups(&self) -> &[ParamGroup] {
        &self.groups
    }

    /// The hyper-parameters.
    pub fn config(&self) -> AdamWConfig {
        self.cfg
    }

    /// One step with every group's lr multiplied by `lr_scale` (the schedule's factor).
    /// Parameters without a gradient in `grads` are skipped exactly like torch: no decay, no
    /// moment update, their step count unchanged.
    pub fn step(&mut self, grads: &Grads, lr_scale: f64) -> Result<()> {
        check_range(
            "lr_scale",
            lr_scale,
            lr_scale.is_finite() && lr_scale >= 0.0,
            "a finite factor ≥ 0",
        )?;
        let AdamWConfig { beta1, beta2, eps } = self.cfg;
        for (group, states) in self.groups.iter().zip(self.state.iter_mut()) {
            let lr = group.lr * lr_scale;
            for (p, state) in group.params.iter().zip(states.iter_mut()) {
                let Some(g) = grads.get(p) else {
                    continue;
                };
                let var = p.var.as_tensor();
                let st = match state {
                    Some(st) => st,
                    slot @ None => slot.insert(Moments {
                        exp_avg: Tensor::zeros(var.shape(), DType::F32, var.device())?,
                        exp_avg_sq: Tensor::zeros(var.shape(), DType::F32, var.device())?,
                        step: 0,
                    }),
                };
                st.step += 1;
                let mut param = var.detach().to_dtype(DType::F32)?;
                if group.weight_decay != 0.0 {
                    param = param.affine(1.0 - lr * group.weight_decay, 0.0)?;
                }
                // lerp_ with a weight below 0.5 is `self + w·(end − self)` (torch's scalar
                // path; its AVX path fuses the multiply-add, a last-bit difference).
                st.exp_avg = (&st.exp_avg + (g - &st.exp_avg)?.affine(1.0 - beta1, 0.0)?)?;
                // addcmul_ is `self + (value·t1)·t2`.
                st.exp_avg_sq =
                    (st.exp_avg_sq.affine(beta2, 0.0)? + (g.affine(1.0 - beta2, 0.0)? * g)?)?;
                // Scalars as torch computes them, in f64, with `**` as `pow`.
                let t = st.step as f64;
                let bias_correction1 = 1.0 - beta1.powf(t);
                let bias_correction2 = 1.0 - beta2.powf(t);
                let step_size = lr / bias_correction1;
                let bias_correction2_sqrt = bias_correction2.powf(0.5);
                // A true division by the scalar (candle's `/ f64` multiplies by its reciprocal).
                let bc2 = Tensor::new(bias_correction2_sqrt as f32, var.device())?;
                let denom = st
                    .exp_avg_sq
                    .sqrt()?
                    .broadcast_div(&bc2)?
                    .affine(1.0, eps)?;
                // addcdiv_ is `self + (value·t1)/t2`.
                let update = (st.exp_avg.affine(-step_size, 0.0)? / denom)?;
                p.var.set(&(param + update)?.to_dtype(var.dtype())?)?;
            }
        }
        self.step_count += 1;
        Ok(())
    }

    /// How many times [`AdamW::step`] ran (also across a resume).
    pub fn step_count(&self) -> u64 {
        self.step_count
    }

    /// The state as named tensors: `<param>.exp_avg`, `<param>.exp_avg_sq` (f32, the
    /// parameter's shape) and `<param>.step` (i64 scalar) for every parameter that has state,
    /// and [`STEP_COUNT_KEY`] (i64 scalar).
    pub fn state_tensors(&self) -> Result<HashMap<String, Tensor>> {
        let mut out = HashMap::new();
        let cpu = candle_core::Device::Cpu;
        out.insert(
            STEP_COUNT_KEY.to_string(),
            Tensor::new(self.step_count as i64, &cpu)?,
        );
        for (group, states) in self.groups.iter().zip(&self.state) {
            for (p, st) in group.params.iter().zip(states) {
                let Some(st) = st else { continue };
                out.insert(format!("{}.exp_avg", p.name), st.exp_avg.clone());
                out.insert(format!("{}.exp_avg_sq", p.name), st.exp_avg_sq.clone());
                out.insert(
                    format!("{}.step", p.name),
                    Tensor::new(st.step as i64, &cpu)?,
                );
            }
        }
        Ok(out)
    }

    /// Replaces the state with `tensors` as [`AdamW::state_tensors`] wrote them, matched by
    /// parameter name. A parameter without entries starts fresh; a partial entry, a shape
    /// that differs from the parameter's, or a tensor naming no parameter is an error and
    /// leaves the state unchanged.
    pub fn load_state(&mut self, tensors: &HashMap<String, Tensor>) -> Result<()> {
        self.load_state_from(tensors, "optimizer state")
    }

    /// [`AdamW::load_state`] with errors naming `origin` (the file the tensors came from).
    pub(crate) fn load_state_from(
        &mut self,
        tensors: &HashMap<String, Tensor>,
        origin: &str,
    ) -> Result<()> {
        let missing = |name: String| TrainError::MissingTensor {
            origin: origin.into(),
            name,
            available: tensors.len(),
        };
        let scalar = |name: &str| -> Result<u64> {
            let t = tensors.get(name).ok_or_else(|| missing(name.to_string()))?;
            let v = t.to_dtype(DType::I64)?.to_scalar::<i64>()?;
            u64::try_from(v).map_err(|_| TrainError::InvalidSetting {
                field: "optimizer step",
                value: format!("{name} = {v}"),
                expected: "a count ≥ 0",
            })
        };
        let step_count = scalar(STEP_COUNT_KEY)?;
        let suffixes = ["exp_avg", "exp_avg_sq", "step"];
        let known: HashSet<String> = all_params(&self.groups)
            .flat_map(|p| suffixes.map(|s| format!("{}.{s}", p.name)))
            .chain([STEP_COUNT_KEY.to_string()])
            .collect();
        let mut extra: Vec<&String> = tensors.keys().filter(|k| !known.contains(*k)).collect();
        extra.sort();
        if let Some(name) = extra.first() {
            return Err(TrainError::UnexpectedTensor {
                origin: origin.into(),
                name: (*name).clone(),
            });
        }
        let mut state = Vec::with_capacity(self.groups.len());
        for group in &self.groups {
            let mut states = Vec::with_capacity(group.params.len());
            for p in &group.params {
                let keys = suffixes.map(|s| format!("{}.{s}", p.name));
                if !keys.iter().any(|k| tensors.contains_key(k)) {
                    states.push(None);
                    continue;
                }
                let moment = |key: &String| -> Result<Tensor> {
                    let t = tensors.get(key).ok_or_else(|| missing(key.clone()))?;
                    if t.dims() != p.var.dims() {
                        return Err(TrainError::ShapeMismatch {
                            name: key.clone(),
                            expected: p.var.dims().to_vec(),
                            found: t.dims().to_vec(),
                            context: origin.into(),
                        });
                    }
                    Ok(t.to_dtype(DType::F32)?.to_device(p.var.device())?)
                };
                states.push(Some(Moments {
                    exp_avg: moment(&keys[0])?,
                    exp_avg_sq: moment(&keys[1])?,
                    step: scalar(&keys[2])?,
                }));
            }
            state.push(states);
        }
        self.state = state;
        self.step_count = step_count;
        Ok(())
    }
}
