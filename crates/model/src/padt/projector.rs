//! The visual-reference projector: merged image embeddings `e` → patch prototypes `P(I)`.
//!
//! What it is: `ē = LN(e)`, `p = ē + W_up·W_down·ē` (paper App. A.1 eq. reference-projector;
//! spec §6.2, PaDT `use_visual_prototype_projection = True`), with PaDT's checkpoint names and
//! initialisation. What it is not: the vision tower (`e` comes from
//! `qwen3vl::VisionOutput::embeds`; deepstack features are not part of P, spec §8).

use super::PadtConfig;
use crate::error::Result;
use crate::qwen3vl::ops::{LayerNorm, Linear};
use candle_core::{Module, Tensor};
use candle_nn::{Init, VarBuilder};

/// `P = LN(e) + W_up·W_down·LN(e)` under `vis_norm.{weight,bias}` `(D)`, `vis_proj.0.weight`
/// `(r, D)` (W_down) and `vis_proj.1.weight` `(D, r)` (W_up).
///
/// Initialisation as PaDT: the LayerNorm's weight **and** bias are zero (PaDT's
/// `ZeroInitLayerNorm`, so `P ≡ 0` at init — reproduced quirk: the two linears then get
/// zero gradient until the LayerNorm moves off zero); the linears are normal(0, 0.02).
#[derive(Debug, Clone)]
pub struct VisualProjector {
    norm: LayerNorm,
    down: Linear,
    up: Linear,
}

impl VisualProjector {
    /// Builds (or, from a checkpoint builder, loads) the projector for width `d`.
    pub fn new(d: usize, cfg: &PadtConfig, vb: VarBuilder) -> Result<Self> {
        let r = cfg.rank;
        // A `VarMap` builder returns an existing variable unchanged, so creating the tensors
        // here with PaDT's init first makes the generic constructors below pick them up; a
        // checkpoint builder ignores the hints and loads (checking the shapes).
        let norm_vb = vb.pp("vis_norm");
        norm_vb.get_with_hints(d, "weight", Init::Const(0.0))?;
        norm_vb.get_with_hints(d, "bias", Init::Const(0.0))?;
        let normal = Init::Randn {
            mean: 0.0,
            stdev: 0.02,
        };
        vb.pp("vis_proj.0")
            .get_with_hints((r, d), "weight", normal)?;
        vb.pp("vis_proj.1")
            .get_with_hints((d, r), "weight", normal)?;
        Ok(Self {
            norm: LayerNorm::new(d, cfg.ln_eps, norm_vb)?,
            down: Linear::new(d, r, false, vb.pp("vis_proj.0"))?,
            up: Linear::new(r, d, false, vb.pp("vis_proj.1"))?,
        })
    }

    /// Prototypes `(N, D)` of merged embeddings `e` `(N, D)`.
    pub fn forward(&self, e: &Tensor) -> Result<Tensor> {
        // 1. ē = LN(e)                         (N, D)
        let normed = self.norm.forward(e)?;
        // 2. p = ē + W_up·W_down·ē             (N, r) → (N, D)
        let low = self.up.forward(&self.down.forward(&normed)?)?;
        Ok((normed + low)?)
    }
}
