//! Generation: prefill of a chat prompt with its image, then incremental decoding through the
//! KV cache with greedy or sampled tokens, stopping on stop tokens — for one prompt, one prompt
//! expanded to a group of samples, or a batch of prompts.
//!
//! What it is: transformers' `generate` — decode positions are `cache_len + rope_delta` on all
//! three MRoPE axes, deepstack only in prefill, tokens picked by the [`super::sampler`] rules
//! (greedy = first maximum; temperature → top-k → top-p as HF's logits processors).
//! [`generate_batch`] with [`Prompts::Shared`] is `generate(num_return_sequences = G)` except
//! that the prompt is prefilled once and its cache copied to the G rows (transformers repeats
//! the prompt G times before its prefill); with [`Prompts::PerRow`] it decodes prompts of
//! different lengths and images together (a right-padded prefill, then per-row positions and
//! masks), equal token for token to decoding them one at a time. Every row draws from its own
//! seeded stream, so a row equals `generate` with that seed.
//! What it is not: beam search, repetition penalties or PyTorch's random stream (see
//! [`super::sampler`]).

use super::decode::{decode, DecodeHook, Keep};
use super::model::{ForwardInput, Qwen3Vl};
use super::processor::GridThw;
use super::sampler::Sampler;
use super::text::KvCache;
use crate::error::{ModelError, Result};
use candle_core::{DType, Tensor, D};

/// The largest [`SamplingOptions::max_new_tokens`]: the KV cache is allocated for the prompt
/// and this many tokens before the first step (Qwen3-VL's context is 262 144 tokens; a
/// completion of ours is a few hundred).
pub const MAX_NEW_TOKENS: usize = 32_768;

/// How to pick tokens.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplingOptions {
    /// 0 (or `do_sample = false`) means greedy.
    pub temperature: f64,
    /// Nucleus mass in (0, 1]; 1 keeps everything.
    pub top_p: f64,
    /// Keep only the k most likely tokens (`None` or 0 = all).
    pub top_k: Option<usize>,
    /// Seed of the sampling stream.
    pub seed: u64,
    /// Upper bound on generated tokens.
    pub max_new_tokens: usize,
    /// Generation stops after emitting one of these ids.
    pub stop_tokens: Vec<u32>,
}

impl SamplingOptions {
    /// Greedy decoding of at most `max_new_tokens` with the given stop ids.
    pub fn greedy(max_new_tokens: usize, stop_tokens: Vec<u32>) -> Self {
        Self {
            temperature: 0.0,
            top_p: 1.0,
            top_k: None,
            seed: 0,
            max_new_tokens,
            stop_tokens,
        }
    }

    pub(crate) fn validate(&self) -> Result<()> {
        if self.max_new_tokens > MAX_NEW_TOKENS {
            return Err(ModelError::TooLarge {
                setting: "max_new_tokens",
                value: self.max_new_tokens as u64,
                max: MAX_NEW_TOKENS as u64,
            });
        }
        if !(self.temperature >= 0.0 && self.temperature.is_finite()) {
            return Err(ModelError::Setting {
                setting: "temperature",
                value: self.temperature,
                expected: "a finite number ≥ 0",
            });
        }
        if !(self.top_p > 0.0 && self.top_p <= 1.0) {
            return Err(ModelError::Setting {
                setting: "top_p",
                value: self.top_p,
                expected: "in (0, 1]",
            });
        }
        Ok(())
    }
}

/// One generated token.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratedToken {
    /// Token id.
    pub id: u32,
    /// Natural-log probability of the token under the model's unmodified distribution
    /// (log-softmax of the raw logits, before temperature and truncation).
    pub logprob: f32,
}

/// A finished generation.
#[derive(Debug, Clone)]
pub struct Generation {
    /// Generated tokens, the stop token included when one was hit.
    pub tokens: Vec<GeneratedToken>,
    /// Raw logits `(V,)` of every step, when requested.
    pub step_logits: Vec<Vec<f32>>,
    /// Prompt length in tokens.
    pub prompt_tokens: usize,
}

/// One prompt of a batched generation: its token ids and, optionally, its images (pixel rows
/// `(N_p, C_in)` and their grids).
#[derive(Debug, Clone, Copy)]
pub struct Prompt<'a> {
    /// Token ids (the chat prompt, image pads included).
    pub ids: &'a [u32],
    /// Pixel rows and grids of the prompt's images.
    pub image: Option<(&'a Tensor, &'a [GridThw])>,
}

/// The prompts of a batched generation, one kind of prompt `P` per model.
#[derive(Debug, Clone, Copy)]
pub enum Prompts<'a, P = Prompt<'a>> {
    /// One prompt (image + text) prefilled once, its cache copied to `rows` rows: GRPO's
    /// group sampling of G completions.
    Shared {
        /// The prompt.
        prompt: P,
        /// Rows G.
        rows: usize,
    },
    /// One prompt per row, each with its own length and image: plan evaluation's greedy
    /// decoding over scenes.
    PerRow(&'a [P]),
}

impl<P> Prompts<'_, P> {
    /// Rows of the batch.
    pub fn rows(&self) -> usize {
        match self {
            Prompts::Shared { rows, .. } => *rows,
            Prompts::PerRow(ps) => ps.len(),
        }
    }
}

/// One sampler per row: row r draws from `seeds[r]`; without seeds (greedy only) every row
/// uses `params.seed`.
pub(crate) fn row_samplers(
    params: &SamplingOptions,
    seeds: &[u64],
    rows: usize,
) -> Result<Vec<Sampler>> {
    if rows == 0 {
        return Err(ModelError::NoRows);
    }
    if seeds.len() == rows {
        return Ok(seeds
            .iter()
            .map(|&s| Sampler::with_seed(params.clone(), s))
            .collect());
    }
    if seeds.is_empty() && params.temperature == 0.0 {
        return Ok((0..rows).map(|_| Sampler::new(params.clone())).collect());
    }
    Err(ModelError::Seeds {
        seeds: seeds.len(),
        rows,
    })
}

/// The last hidden state `(B, D)` of each row of a padded forward `hidden` `(B, L, D)` whose
/// rows have `lens` tokens.
pub(crate) fn last_rows(hidden: &Tensor, lens: &[usize]) -> Result<Tensor> {
    let (b, l, d) = hidden.dims3()?;
    let idx: Vec<u32> = lens
        .iter()
        .enumerate()
        .map(|(row, &n)| (row * l + n - 1) as u32)
        .collect();
    let idx = Tensor::from_vec(idx, b, hidden.device())?;
    Ok(hidden.reshape((b * l, d))?.index_select(&idx, 0)?)
}

/// The token ids of a batch of prompts and their lengths; an empty prompt is an error.
pub(crate) fn batch_ids<'a>(
    prompts: impl Iterator<Item = &'a [u32]>,
) -> Result<(Vec<Vec<u32>>, Vec<usize>)> {
    let ids: Vec<Vec<u32>> = prompts.map(<[u32]>::to_vec).collect();
    if let Some(row) = ids.iter().position(Vec::is_empty) {
        return Err(ModelError::EmptyPrompt { row });
    }
    let lens = ids.iter().map(Vec::len).collect();
    Ok((ids, lens))
}

/// The plain Qwen3-VL head and token embedding.
struct TextHook<'a> {
    model: &'a Qwen3Vl,
    /// Rope delta of every row of the batch.
    deltas: Vec<i64>,
}

impl DecodeHook for TextHook<'_> {
    fn scores(&self, hidden: &Tensor, _rows: &[usize]) -> Result<Vec<Vec<f32>>> {
        Ok(self
            .model
            .decode_logits(hidden)?
            .to_dtype(DType::F32)?
            .to_vec2::<f32>()?)
    }

    fn feed(&self, tokens: &[u32], rows: &[usize], cache: &mut KvCache) -> Result<Tensor> {
        let ids: Vec<Vec<u32>> = tokens.iter().map(|&t| vec![t]).collect();
        let deltas: Vec<i64> = rows.iter().map(|&r| self.deltas[r]).collect();
        let out = self.model.forward(
            &ForwardInput {
                input_ids: &ids,
                rope_deltas: Some(&deltas),
                ..Default::default()
            },
            Some(cache),
        )?;
        Ok(out.hidden.squeeze(1)?)
    }
}

/// Right-padded prefill of one prompt per row (images encoded in one vision call) into a fresh
/// cache with room for `max_new_tokens` more positions: the cache, the last hidden states
/// `(B, D)` and the rope deltas.
fn prefill_rows(
    model: &Qwen3Vl,
    prompts: &[Prompt<'_>],
    max_new_tokens: usize,
) -> Result<(KvCache, Tensor, Vec<i64>)> {
    let (ids, lens) = batch_ids(prompts.iter().map(|p| p.ids))?;
    let pixels: Vec<&Tensor> = prompts
        .iter()
        .filter_map(|p| p.image.map(|i| i.0))
        .collect();
    let grids: Vec<GridThw> = prompts
        .iter()
        .filter_map(|p| p.image.map(|i| i.1))
        .flatten()
        .copied()
        .collect();
    let vision = if pixels.is_empty() {
        None
    } else {
        Some(model.encode_images(&Tensor::cat(&pixels, 0)?, &grids)?)
    };
    let positions = prompts
        .iter()
        .map(|p| model.rope_index(p.ids, p.image.map(|i| i.1).unwrap_or_default()))
        .collect::<Result<Vec<_>>>()?;
    let longest = lens.iter().copied().max().unwrap_or(0);
    let mut cache = model.new_cache_with_capacity(longest + max_new_tokens);
    let out = model.forward(
        &ForwardInput {
            input_ids: &ids,
            vision: vision.as_ref(),
            positions: Some(&positions),
            ..Default::default()
        },
        Some(&mut cache),
    )?;
    let h = last_rows(&out.hidden, &lens)?;
    Ok((cache, h, positions.iter().map(|p| p.delta).collect()))
}

/// Decodes a batch: one shared prompt expanded to G rows (group sampling), or one prompt per
/// row (batched greedy decoding of different scenes). Row r samples from `seeds[r]` (see
/// [`super::sampler::row_seed`]); greedy decoding may pass no seeds. Rows stop independently;
/// finished rows cost nothing further.
pub fn generate_batch(
    model: &Qwen3Vl,
    prompts: &Prompts<'_>,
    params: &SamplingOptions,
    seeds: &[u64],
) -> Result<Vec<Generation>> {
    params.validate()?;
    let samplers = row_samplers(params, seeds, prompts.rows())?;
    let (mut cache, hidden, deltas, prompt_lens) = match prompts {
        Prompts::Shared { prompt, rows } => {
            let (mut cache, h, deltas) =
                prefill_rows(model, std::slice::from_ref(prompt), params.max_new_tokens)?;
            cache.expand_rows(*rows)?;
            let h = h.broadcast_as((*rows, h.dim(1)?))?.contiguous()?;
            (
                cache,
                h,
                vec![deltas[0]; *rows],
                vec![prompt.ids.len(); *rows],
            )
        }
        Prompts::PerRow(ps) => {
            let (cache, h, deltas) = prefill_rows(model, ps, params.max_new_tokens)?;
            (cache, h, deltas, ps.iter().map(|p| p.ids.len()).collect())
        }
    };
    let hook = TextHook { model, deltas };
    let rows = decode(
        &hook,
        &mut cache,
        hidden,
        samplers,
        params.max_new_tokens,
        Keep::default(),
        |_, _| Ok(()),
    )?;
    Ok(rows
        .into_iter()
        .zip(prompt_lens)
        .map(|(row, prompt_tokens)| Generation {
            tokens: row.tokens,
            step_logits: Vec::new(),
            prompt_tokens,
        })
        .collect())
}

/// Generates a continuation of `prompt_ids` whose image (if any) is `pixel_values` with
/// `grids`. `on_token` sees every token as it is produced (streaming).
pub fn generate(
    model: &Qwen3Vl,
    prompt_ids: &[u32],
    image: Option<(&Tensor, &[GridThw])>,
    params: &SamplingOptions,
    keep_step_logits: bool,
    mut on_token: impl FnMut(&GeneratedToken) -> Result<()>,
) -> Result<Generation> {
    params.validate()?;
    let prompt = Prompt {
        ids: prompt_ids,
        image,
    };
    let (mut cache, hidden, deltas) = prefill_rows(model, &[prompt], params.max_new_tokens)?;
    let hook = TextHook { model, deltas };
    let keep = Keep {
        step_logits: keep_step_logits,
        hidden: false,
    };
    let mut rows = decode(
        &hook,
        &mut cache,
        hidden,
        vec![Sampler::new(params.clone())],
        params.max_new_tokens,
        keep,
        |_, t| on_token(t),
    )?;
    let row = rows.pop().unwrap_or_default();
    Ok(Generation {
        tokens: row.tokens,
        step_logits: row.step_logits,
        prompt_tokens: prompt_ids.len(),
    })
}

/// Log-softmax over the last dimension (differentiable; for losses on logits).
pub fn log_softmax(logits: &Tensor) -> Result<Tensor> {
    let max = logits.max_keepdim(D::Minus1)?.detach();
    let shifted = logits.broadcast_sub(&max)?;
    let lse = shifted.exp()?.sum_keepdim(D::Minus1)?.log()?;
    Ok(shifted.broadcast_sub(&lse)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_parameters_are_errors() {
        let mut p = SamplingOptions::greedy(1, vec![]);
        p.top_p = 0.0;
        assert!(p.validate().is_err());
        p.top_p = 1.0;
        p.temperature = -1.0;
        assert!(p.validate().is_err());
    }

    #[test]
    fn sampling_rows_need_one_seed_each() {
        let greedy = SamplingOptions::greedy(1, vec![]);
        assert_eq!(row_samplers(&greedy, &[], 3).unwrap().len(), 3);
        let sampled = SamplingOptions {
            temperature: 1.1,
            ..greedy
        };
        let err = row_samplers(&sampled, &[1, 2], 3).unwrap_err().to_string();
        assert!(err.contains("2 seeds for 3 rows"), "{err}");
        assert!(row_samplers(&sampled, &[], 0).is_err());
    }
}
