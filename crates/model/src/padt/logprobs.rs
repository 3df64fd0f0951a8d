//! Per-token log-probabilities of given completions in one teacher-forced batched forward:
//! the log π(y_t | x, y_<t) of GRPO's policy loss and KL term (paper eq. grpo-objective and
//! App. "Group-relative reinforcement fine-tuning").
//!
//! What it is: for each row, `log softmax(logits / T)[y_t]` over text ∪ the row's own image's
//! references (the distribution `generate_mixed` samples from, before truncation), returned
//! right-padded `(B, C)` with a mask — TRL's `_get_per_token_logps` (which divides the logits
//! by the sampling temperature T; T = 1 is the model's own distribution, the one
//! [`crate::qwen3vl::GeneratedToken::logprob`] reports). A shared prompt (one scene's G
//! completions) runs once and its keys and values are copied to the G rows — through a
//! graph-keeping cache when gradients are wanted, so that the policy gradient reaches the
//! prompt and the image too; per-row prompts run as one right-padded forward of
//! prompt ++ completion. Without gradients (the frozen reference) no graph is kept: the
//! forward is cut after every layer and the result is detached. Rows are scored one at a time
//! (a `(C_b, V + N_b)` logits block each), so without gradients the memory stays one row's;
//! with gradients the graph holds every row's block until the backward.
//! What it is not: the GRPO loss, the advantages or the KL estimator (the training crate
//! builds them on this).

use super::decode::{encode_images, prefill, FocusPrompt, Prefilled};
use super::model::{FocusInput, FocusModel};
use crate::error::{ModelError, Result};
use crate::qwen3vl::generate::{batch_ids, log_softmax};
use crate::qwen3vl::{DType, Prompts, Tensor};

/// How to score completions.
#[derive(Debug, Clone, PartialEq)]
pub struct LogprobOptions {
    /// Logits are divided by this before the softmax (> 0; 1 = the model's distribution).
    pub temperature: f64,
    /// Keep the autograd graph (the policy); `false` keeps none (the frozen reference).
    pub with_grad: bool,
}

impl Default for LogprobOptions {
    fn default() -> Self {
        Self {
            temperature: 1.0,
            with_grad: true,
        }
    }
}

/// Per-token log-probabilities of a batch of completions.
#[derive(Debug, Clone)]
pub struct CompletionLogprobs {
    /// `(B, C)` f32, C = the longest completion; 0 at padding. Differentiable when asked for.
    pub logprobs: Tensor,
    /// `(B, C)` f32: 1 at completion tokens, 0 at padding.
    pub mask: Tensor,
    /// Completion lengths.
    pub lengths: Vec<usize>,
}

/// Hidden states predicting each row's completion tokens `(C_b, D)` and each row's prototypes.
struct Predictors {
    hidden: Vec<Tensor>,
    protos: Vec<Option<Tensor>>,
}

/// Scores `completions[b]` (local ids: text or `V + k` references to the row's image) after
/// the row's prompt. With [`Prompts::Shared`] every completion follows the one prompt.
pub fn completion_logprobs(
    model: &FocusModel,
    prompts: &Prompts<'_, FocusPrompt<'_>>,
    completions: &[Vec<u32>],
    opts: &LogprobOptions,
) -> Result<CompletionLogprobs> {
    if !(opts.temperature > 0.0 && opts.temperature.is_finite()) {
        return Err(ModelError::Setting {
            setting: "log-probabilities: temperature",
            value: opts.temperature,
            expected: "a finite number > 0",
        });
    }
    if completions.len() != prompts.rows() {
        return Err(ModelError::PerRow {
            completions: completions.len(),
            rows: prompts.rows(),
        });
    }
    // Every target must be text or a reference to the row's own image, checked up front.
    let v = model.vrt_base() as usize;
    let merge = model.vlm().config().vision_config.spatial_merge_size;
    for (b, ys) in completions.iter().enumerate() {
        let grid = match prompts {
            Prompts::Shared { prompt, .. } => prompt.grid,
            Prompts::PerRow(ps) => ps[b].grid,
        };
        let n = if model.config().has_references() {
            grid.merged_tokens(merge)
        } else {
            0
        };
        if let Some(t) = ys.iter().position(|&y| y as usize >= v + n) {
            return Err(ModelError::CompletionToken {
                completion: b,
                token: t,
                id: ys[t],
                text: v,
                references: n,
            });
        }
    }
    let pred = match prompts {
        Prompts::Shared { prompt, .. } => shared_prompt(model, prompt, completions, opts)?,
        Prompts::PerRow(ps) => per_row_prompts(model, ps, completions, opts)?,
    };
    // Per row: log softmax over text ∪ own references at T, picked at the targets.
    let width = completions.iter().map(Vec::len).max().unwrap_or(0);
    let vlm = model.vlm();
    let mut rows = Vec::with_capacity(completions.len());
    for (ys, (h, protos)) in completions.iter().zip(pred.hidden.iter().zip(&pred.protos)) {
        let dev = vlm.device();
        let row = if ys.is_empty() {
            Tensor::zeros(width, DType::F32, dev)?
        } else {
            let text = vlm.logits(h)?;
            let logits = match protos {
                Some(p) => Tensor::cat(&[&text, &model.reference_scores(h, p)?], 1)?,
                None => text,
            };
            let logits = (logits.to_dtype(DType::F32)? / opts.temperature)?;
            let ids = Tensor::from_slice(ys, (ys.len(), 1), dev)?;
            let picked = log_softmax(&logits)?.gather(&ids, 1)?.squeeze(1)?;
            let row = if ys.len() < width {
                let pad = Tensor::zeros(width - ys.len(), DType::F32, dev)?;
                Tensor::cat(&[&picked, &pad], 0)?
            } else {
                picked
            };
            keep(row, opts.with_grad)
        };
        rows.push(row);
    }
    let lengths: Vec<usize> = completions.iter().map(Vec::len).collect();
    let mask: Vec<f32> = lengths
        .iter()
        .flat_map(|&n| (0..width).map(move |t| if t < n { 1.0 } else { 0.0 }))
        .collect();
    Ok(CompletionLogprobs {
        logprobs: Tensor::stack(&rows, 0)?,
        mask: Tensor::from_vec(mask, (lengths.len(), width), vlm.device())?,
        lengths,
    })
}

/// Cuts the graph of `t` unless gradients are wanted.
fn keep(t: Tensor, with_grad: bool) -> Tensor {
    if with_grad {
        t
    } else {
        t.detach()
    }
}

/// One prefill of the shared prompt, its cache copied to every row, then one right-padded
/// forward of the completions (all but their last token) after it.
fn shared_prompt(
    model: &FocusModel,
    prompt: &FocusPrompt<'_>,
    completions: &[Vec<u32>],
    opts: &LogprobOptions,
) -> Result<Predictors> {
    let vlm = model.vlm();
    let grad = opts.with_grad;
    let longest = completions.iter().map(Vec::len).max().unwrap_or(0);
    let cache = if grad {
        vlm.new_graph_cache()
    } else {
        vlm.new_cache_with_capacity(prompt.ids.len() + longest)
    };
    // 1. The prompt, once: its last state (1, D), its prototypes, the cache.
    let Prefilled {
        mut cache,
        hidden: last,
        protos,
        deltas,
        ..
    } = prefill(model, std::slice::from_ref(prompt), cache, !grad)?;
    let proto = protos.into_iter().next();
    // 2. The completions after it, each row fed all but its last token   (G, W, D)
    let fed: Vec<Vec<u32>> = completions
        .iter()
        .map(|c| c[..c.len().saturating_sub(1)].to_vec())
        .collect();
    let rest = if fed.iter().any(|f| !f.is_empty()) {
        cache.expand_rows(completions.len())?;
        let protos: Vec<Tensor> = proto
            .clone()
            .map(|p| vec![p; fed.len()])
            .unwrap_or_default();
        let deltas = vec![deltas[0]; fed.len()];
        Some(
            model
                .forward(
                    &FocusInput {
                        input_ids: &fed,
                        prototypes: proto.as_ref().map(|_| protos.as_slice()),
                        rope_deltas: Some(&deltas),
                        detach: !grad,
                        ..Default::default()
                    },
                    Some(&mut cache),
                )?
                .hidden,
        )
    } else {
        None
    };
    // 3. Row b's predictors: the prompt's last state, then its first C_b − 1 states.
    let hidden = fed
        .iter()
        .enumerate()
        .map(|(b, f)| match &rest {
            Some(h) if !f.is_empty() => {
                Ok(Tensor::cat(&[&last, &h.get(b)?.narrow(0, 0, f.len())?], 0)?)
            }
            _ => Ok(last.clone()),
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Predictors {
        hidden,
        protos: vec![proto; completions.len()],
    })
}

/// One right-padded forward of prompt_b ++ completion_b (all but its last token) per row.
fn per_row_prompts(
    model: &FocusModel,
    prompts: &[FocusPrompt<'_>],
    completions: &[Vec<u32>],
    opts: &LogprobOptions,
) -> Result<Predictors> {
    batch_ids(prompts.iter().map(|p| p.ids))?;
    let vlm = model.vlm();
    let grad = opts.with_grad;
    let (vision, images) = encode_images(model, prompts)?;
    let vision = if grad { vision } else { detached(vision) };
    let seqs: Vec<Vec<u32>> = prompts
        .iter()
        .zip(completions)
        .map(|(p, c)| [p.ids, &c[..c.len().saturating_sub(1)]].concat())
        .collect();
    let positions = seqs
        .iter()
        .zip(prompts)
        .map(|(s, p)| vlm.rope_index(s, &[p.grid]))
        .collect::<Result<Vec<_>>>()?;
    let out = model.forward(
        &FocusInput {
            input_ids: &seqs,
            vision: Some(&vision),
            images: &images,
            positions: Some(&positions),
            detach: !grad,
            ..Default::default()
        },
        None,
    )?;
    // Row b's completion token t is predicted at position len(prompt_b) − 1 + t.
    let hidden = prompts
        .iter()
        .zip(completions)
        .enumerate()
        .map(|(b, (p, c))| {
            Ok(out
                .hidden
                .get(b)?
                .narrow(0, p.ids.len() - 1, c.len().max(1))?)
        })
        .collect::<Result<Vec<_>>>()?;
    let protos = if out.prototypes.is_empty() {
        vec![None; prompts.len()]
    } else {
        out.prototypes
            .into_iter()
            .map(|p| Some(keep(p, grad)))
            .collect()
    };
    Ok(Predictors { hidden, protos })
}

/// The vision output without its graph.
fn detached(v: crate::qwen3vl::VisionOutput) -> crate::qwen3vl::VisionOutput {
    crate::qwen3vl::VisionOutput {
        embeds: v.embeds.detach(),
        deepstack: v.deepstack.iter().map(Tensor::detach).collect(),
        grids: v.grids,
    }
}
