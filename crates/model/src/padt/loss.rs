//! The PaDT language-model loss over completion tokens, text and references in one
//! distribution (spec §6.5 steps 3–4, PaDT `padt_sft_trainer.py`).
//!
//! What it is: per sample `Σ_t −log p(y_t)·m_t / (Σ_t m_t + 1e-4)`, mean over the batch, where
//! p is the softmax over text ∪ the sample's own references (other images' columns are −inf
//! in PaDT and contribute nothing, so each sample is scored on its local columns only), with
//! the robust CE (`use_sft_vp_mask`): at a reference target, the object's other valid
//! patches are set to −inf before the softmax.
//! The logits, the log-softmax and the loss are f32 whatever the compute dtype (the logits of a
//! bf16 forward are cast up first).
//! What it is not: PaDT's box/score/mask decoder losses (spec §6.6 step 6).

use super::model::{FocusModel, FocusOutput};
use crate::error::{ModelError, Result};
use crate::qwen3vl::generate::log_softmax;
use candle_core::{DType, Tensor};

/// One supervised completion token.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LmTarget {
    /// Position whose hidden state predicts the token (the token's own position − 1).
    pub position: usize,
    /// The target id (local: `V + k` is a reference to cell k of the sample's image).
    pub id: u32,
    /// Robust CE: the valid patches (local cells k) of the target's object. All of them
    /// except the target's own cell get −inf at this position (PaDT passes the whole object,
    /// `obj.patches`, and removes `picked[i]`). Empty = plain CE.
    pub object_patches: Vec<u32>,
}

/// The supervised tokens of one sample (`m_t = 1` on these, 0 elsewhere).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LmTargets {
    /// Targets in any order.
    pub targets: Vec<LmTarget>,
}

impl LmTargets {
    /// Teacher-forced targets for a sequence `prompt ++ completion`: completion token i is
    /// predicted at position `prompt_len − 1 + i` (the logits slice `[prompt_len−1 : −1]`).
    pub fn completion(prompt_len: usize, completion: &[u32]) -> Result<Self> {
        if prompt_len == 0 {
            return Err(ModelError::CompletionWithoutPrompt);
        }
        Ok(Self {
            targets: completion
                .iter()
                .enumerate()
                .map(|(i, &id)| LmTarget {
                    position: prompt_len - 1 + i,
                    id,
                    object_patches: Vec::new(),
                })
                .collect(),
        })
    }
}

/// The PaDT SFT language-model loss (a scalar) of a forward output and its targets, one
/// [`LmTargets`] per sample of the batch: the mean of [`lm_losses`].
pub fn lm_loss(model: &FocusModel, out: &FocusOutput, targets: &[LmTargets]) -> Result<Tensor> {
    let b = targets.len();
    Ok((Tensor::stack(&lm_losses(model, out, targets)?, 0)?.sum_all()? / b as f64)?)
}

/// Each sample's PaDT completion loss (a scalar per sample of the batch, in order), one
/// [`LmTargets`] per sample.
pub fn lm_losses(
    model: &FocusModel,
    out: &FocusOutput,
    targets: &[LmTargets],
) -> Result<Vec<Tensor>> {
    let (b, l, _) = out.hidden.dims3()?;
    if targets.len() != b {
        return Err(ModelError::PerSample {
            what: "target sets",
            given: targets.len(),
            batch: b,
        });
    }
    let v = model.vrt_base();
    let mut per_sample = Vec::with_capacity(b);
    for (s, t) in targets.iter().enumerate() {
        let protos = out.prototypes.get(s);
        let n = protos.map(|p| p.dim(0)).transpose()?.unwrap_or(0);
        let width = v as usize + n;
        // 1. Check targets; build the robust-CE mask (T, V + N_b) and target ids (T).
        let mut mask = vec![0f32; t.targets.len() * width];
        for (i, tg) in t.targets.iter().enumerate() {
            if tg.position >= l {
                return Err(ModelError::TargetPosition {
                    sample: s,
                    position: tg.position,
                    len: l,
                });
            }
            if tg.id as usize >= width {
                return Err(ModelError::TargetId {
                    sample: s,
                    id: tg.id,
                    position: tg.position,
                    text: v,
                    references: n,
                });
            }
            if !tg.object_patches.is_empty() && tg.id < v {
                return Err(ModelError::PatchesOnText {
                    sample: s,
                    id: tg.id,
                    position: tg.position,
                });
            }
            for &k in &tg.object_patches {
                if k as usize >= n {
                    return Err(ModelError::PatchOutsideImage {
                        sample: s,
                        patch: k,
                        position: tg.position,
                        cells: n,
                    });
                }
                if v + k != tg.id {
                    mask[i * width + v as usize + k as usize] = f32::NEG_INFINITY;
                }
            }
        }
        let count = t.targets.len();
        if count == 0 {
            // Σ over nothing / (0 + 1e-4) = 0, as PaDT.
            per_sample.push(out.hidden.zeros_like()?.sum_all()?.to_dtype(DType::F32)?);
            continue;
        }
        let dev = out.hidden.device();
        let pos: Vec<u32> = t.targets.iter().map(|tg| tg.position as u32).collect();
        let ids: Vec<u32> = t.targets.iter().map(|tg| tg.id).collect();
        // 2. Logits at the predicting positions          (T, V + N_b)
        let h = out
            .hidden
            .get(s)?
            .index_select(&Tensor::from_slice(&pos, count, dev)?, 0)?;
        //    In f32 whatever the compute dtype (transformers' loss upcasts: `logits.float()`).
        let logits = model.local_logits(&h, protos)?.to_dtype(DType::F32)?;
        let mask = Tensor::from_vec(mask, (count, width), dev)?;
        // 3. −log p(y_t) in f32, summed and normalised by Σ m_t + 1e-4.
        let logp = log_softmax(&(logits + mask)?)?;
        let picked = logp.gather(&Tensor::from_slice(&ids, (count, 1), dev)?, 1)?;
        per_sample.push((picked.sum_all()?.neg()? / (count as f64 + 1e-4))?);
    }
    Ok(per_sample)
}
