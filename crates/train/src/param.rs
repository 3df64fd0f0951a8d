//! Named trainable parameters and the groups that share a learning rate.
//!
//! What it is: the `params` / `param_groups` of `torch.optim` with a name per parameter, so that
//! checkpoints and optimiser state are keyed by name (as a `state_dict`), not by the identity
//! of a variable that a fresh process does not have. What it is not: a model — the variables
//! come from whoever builds the model (a `VarMap`, or `Var`s made by hand).

use crate::error::{Result, TrainError};
use candle_core::Var;
use std::collections::HashSet;

/// torch.optim.AdamW's default `weight_decay`.
pub const DEFAULT_WEIGHT_DECAY: f64 = 0.01;

/// A named trainable parameter. Cloning shares the variable's storage.
#[derive(Debug, Clone)]
pub struct Param {
    /// The parameter's name in checkpoints (`model.safetensors`) and optimiser state.
    pub name: String,
    /// The variable the model reads and the optimiser updates in place.
    pub var: Var,
}

impl Param {
    /// A parameter named `name`.
    pub fn new(name: impl Into<String>, var: Var) -> Self {
        Self {
            name: name.into(),
            var,
        }
    }
}

/// Parameters sharing a learning rate and weight decay (paper: VLM lr 1e-5, adapter lr 1e-4).
#[derive(Debug, Clone)]
pub struct ParamGroup {
    /// The group's name (for logs).
    pub name: String,
    /// Its parameters, in a fixed order (the order of gradient-norm sums).
    pub params: Vec<Param>,
    /// Peak learning rate; each step uses `lr · lr_scale`.
    pub lr: f64,
    /// Decoupled weight decay coefficient (`p ← p·(1 − lr·wd)`).
    pub weight_decay: f64,
}

impl ParamGroup {
    /// A group with torch's default weight decay, [`DEFAULT_WEIGHT_DECAY`].
    pub fn new(name: impl Into<String>, params: Vec<Param>, lr: f64) -> Self {
        Self {
            name: name.into(),
            params,
            lr,
            weight_decay: DEFAULT_WEIGHT_DECAY,
        }
    }
}

/// Every parameter of `groups`, in order.
pub fn all_params(groups: &[ParamGroup]) -> impl Iterator<Item = &Param> {
    groups.iter().flat_map(|g| g.params.iter())
}

/// Checks that every parameter of `groups` has a name, and no two share one.
pub(crate) fn check_unique_names(groups: &[ParamGroup]) -> Result<()> {
    let mut seen = HashSet::new();
    for p in all_params(groups) {
        if p.name.is_empty() {
            return Err(TrainError::BadParamName {
                name: p.name.clone(),
                why: "is empty",
            });
        }
        if !seen.insert(p.name.as_str()) {
            return Err(TrainError::BadParamName {
                name: p.name.clone(),
                why: "appears twice",
            });
        }
    }
    Ok(())
}
