//! PaDT visual-reference tokens on Qwen3-VL: the FocusDrive VLM.
//!
//! Reference: paper `../shared/paper/focusdrive.tex` Sec. 3.3 (eq. reference-decoding) and
//! App. A.1 (eq. reference-projector); `../shared/spec/qwen3vl-padt.md` §6 (PaDT as
//! implemented in `Gorilla-Lab-SCUT/PaDT` `padt.py`, `padt_processor.py`,
//! `padt_sft_trainer.py`) and §8 (the port onto Qwen3-VL).
//!
//! What it is: the reference projector ([`VisualProjector`], `P(I) = LN(e) + W_up·W_down·LN(e)`),
//! the model that feeds a reference token `<|VRT_k|>` (id `V + k`) its own image's prototype
//! as input embedding and scores text and references in one distribution ([`FocusModel`]),
//! the PaDT language-model loss with the robust per-token CE ([`lm_loss`]), mixed text ∪
//! reference decoding ([`generate_mixed`]; batched and grouped: [`generate_mixed_batch`]),
//! per-token log-probabilities of given completions ([`completion_logprobs`], GRPO's policy
//! and reference terms) and the `<|VRT_n|>` text ↔ id mapping ([`ReferenceTokenizer`]).
//! What it is not: PaDT's box/mask decoder (`vl_decoder`, spec §7), the gaze adapter
//! (`crate::gaze`) or the training loops (`focusdrive-train`).
//!
//! Ids: `V` = embedding rows ([`FocusModel::vrt_base`]). Ids below `V` are text; `V + k` is
//! the reference to merged cell `k` (row-major over the merged grid) of the sample's **own**
//! image (a *local* id). Inside a batch, [`FocusModel::extended_logits`] uses *global*
//! columns `V + off_b + k` (`off_b` = merged tokens of the images before sample b); convert
//! with [`to_global`] (PaDT's `assign_to_local_vrt_id`, the way back, is not needed here).
//!
//! Dimension letters as in [`crate::qwen3vl`]; in addition N_b = merged tokens of sample b's
//! image and N_total = Σ_b N_b.

mod decode;
mod logprobs;
mod loss;
mod model;
mod projector;
mod tokenizer;

pub(crate) use decode::encode_images;
pub use decode::{generate_mixed, generate_mixed_batch, FocusPrompt, MixedGeneration};
pub use logprobs::{completion_logprobs, CompletionLogprobs, LogprobOptions};
pub use loss::{lm_loss, lm_losses, LmTarget, LmTargets};
pub use model::{FocusInput, FocusModel, FocusOutput};
pub use projector::VisualProjector;
pub use tokenizer::ReferenceTokenizer;

use crate::error::{ModelError, Result};
pub use focusdrive_format::Variant;
use serde::{Deserialize, Serialize};

/// The reference configuration of a FocusDrive model.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PadtConfig {
    /// Bottleneck rank r of the projector (PaDT `lora_r`, paper r = 64).
    pub rank: usize,
    /// Epsilon of the projector's LayerNorm (PyTorch `nn.LayerNorm` default 1e-5).
    pub ln_eps: f64,
    /// Completion format: only [`Variant::FocusDrive`] and [`Variant::LearnedId`] have
    /// references (projector, extended head); the text variants use the plain text head and
    /// reject reference ids on input.
    pub variant: Variant,
    /// Rows of the learned reference-ID table ([`Variant::LearnedId`] only; the paper's 2040 =
    /// 34×60 planning cells): row k is the input embedding of `<|VRT_k|>` in every image; the
    /// output logit stays `P(I)[k]·h`.
    pub learned_id_rows: usize,
}

impl Default for PadtConfig {
    fn default() -> Self {
        Self {
            rank: 64,
            ln_eps: 1e-5,
            variant: Variant::FocusDrive,
            learned_id_rows: 2040,
        }
    }
}

impl PadtConfig {
    /// Whether the model has reference tokens (projector, extended head).
    pub fn has_references(&self) -> bool {
        self.variant.has_references()
    }

    fn validate(&self) -> Result<()> {
        if self.rank == 0 {
            return Err(ModelError::Setting {
                setting: "padt config: rank",
                value: 0.0,
                expected: "≥ 1 (the projector's bottleneck rank; PaDT uses 64)",
            });
        }
        if !(self.ln_eps > 0.0 && self.ln_eps.is_finite()) {
            return Err(ModelError::Setting {
                setting: "padt config: ln_eps",
                value: self.ln_eps,
                expected: "a finite number > 0 (PyTorch's default is 1e-5)",
            });
        }
        if self.variant.learned_ids() && self.learned_id_rows == 0 {
            return Err(ModelError::Setting {
                setting: "padt config: learned_id_rows",
                value: 0.0,
                expected: "≥ 1 for the learned-id variant (one row per reference cell)",
            });
        }
        Ok(())
    }
}

/// Local reference id `V + k` of sample b → global column `V + off_b + k`; text ids unchanged
/// (PaDT `assign_to_global_vrt_id`). Errors when the column does not fit in a `u32`.
pub fn to_global(id: u32, vrt_base: u32, offset: usize) -> Result<u32> {
    if id < vrt_base {
        return Ok(id);
    }
    u32::try_from(offset)
        .ok()
        .and_then(|o| id.checked_add(o))
        .ok_or_else(|| ModelError::ReferenceOverflow { base: id, offset })
}
