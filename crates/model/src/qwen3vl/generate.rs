//! Generation: prefill of a chat prompt with one image, then incremental decode through the
//! KV cache with greedy or sampled tokens, stopping on stop tokens.
//!
//! What it is: transformers' `generate` for one sequence — decode positions are
//! `cache_len + rope_delta` on all three MRoPE axes, deepstack only in prefill; greedy picks
//! the first maximum (as `argmax`); sampling applies temperature, then top-k, then top-p
//! (HF's logits-processor order) and draws from a seeded ChaCha8 stream.
//! What it is not: beam search, repetition penalties, or batched decoding. Sampled tokens are
//! reproducible per seed but do not match PyTorch's RNG.

use super::error::{Qwen3VlError, Result};
use super::model::{ForwardInput, Qwen3Vl};
use super::processor::GridThw;
use super::vision::VisionOutput;
use candle_core::{DType, Tensor, D};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// How to pick tokens.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplingParams {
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

impl SamplingParams {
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
        if !(self.temperature >= 0.0 && self.temperature.is_finite()) {
            return Err(Qwen3VlError::Input(format!(
                "temperature {} must be a finite number ≥ 0",
                self.temperature
            )));
        }
        if !(self.top_p > 0.0 && self.top_p <= 1.0) {
            return Err(Qwen3VlError::Input(format!(
                "top_p {} must be in (0, 1]",
                self.top_p
            )));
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

/// A picker of next tokens from logits (shared with `padt::generate_mixed`).
pub(crate) struct Sampler {
    params: SamplingParams,
    rng: ChaCha8Rng,
}

impl Sampler {
    pub(crate) fn new(params: SamplingParams) -> Self {
        let rng = ChaCha8Rng::seed_from_u64(params.seed);
        Self { params, rng }
    }

    /// Step `step`'s token from `logits`, with its log-probability under the raw logits, and
    /// whether it is the last one (a stop token, or `max_new_tokens` reached).
    pub(crate) fn emit(&mut self, logits: &[f32], step: usize) -> Result<(GeneratedToken, bool)> {
        let id = self.pick(logits)?;
        let tok = GeneratedToken {
            id: id as u32,
            logprob: log_softmax_at(logits, id),
        };
        let last =
            self.params.stop_tokens.contains(&tok.id) || step + 1 == self.params.max_new_tokens;
        Ok((tok, last))
    }

    fn pick(&mut self, logits: &[f32]) -> Result<usize> {
        if logits.is_empty() {
            return Err(Qwen3VlError::Input("empty logits".into()));
        }
        if self.params.temperature == 0.0 {
            // argmax; the first maximum wins, as torch.argmax.
            let mut best = 0;
            for (i, &v) in logits.iter().enumerate() {
                if v > logits[best] {
                    best = i;
                }
            }
            return Ok(best);
        }
        let t = self.params.temperature as f32;
        let mut scored: Vec<(usize, f32)> = logits.iter().map(|&v| v / t).enumerate().collect();
        scored.sort_by(|a, b| b.1.total_cmp(&a.1));
        if let Some(k) = self.params.top_k.filter(|&k| k > 0) {
            scored.truncate(k.max(1));
        }
        let max = scored[0].1;
        let mut probs: Vec<f64> = scored
            .iter()
            .map(|&(_, v)| f64::from(v - max).exp())
            .collect();
        let total: f64 = probs.iter().sum();
        probs.iter_mut().for_each(|p| *p /= total);
        if self.params.top_p < 1.0 {
            // HF TopP: drop tokens whose ascending cumulative mass is ≤ 1 − top_p; keep ≥ 1.
            let mut keep = probs.len();
            let mut tail = 0.0;
            for i in (0..probs.len()).rev() {
                tail += probs[i];
                if tail <= 1.0 - self.params.top_p && i > 0 {
                    keep = i;
                } else {
                    break;
                }
            }
            probs.truncate(keep);
            scored.truncate(keep);
            let total: f64 = probs.iter().sum();
            probs.iter_mut().for_each(|p| *p /= total);
        }
        let u: f64 = self.rng.gen();
        let mut acc = 0.0;
        for (i, p) in probs.iter().enumerate() {
            acc += p;
            if u < acc {
                return Ok(scored[i].0);
            }
        }
        Ok(scored[probs.len() - 1].0)
    }
}

fn log_softmax_at(logits: &[f32], i: usize) -> f32 {
    logits[i] - super::fast::log_sum_exp(logits)
}

fn last_logits(model: &Qwen3Vl, hidden: &Tensor) -> Result<Vec<f32>> {
    let l = hidden.dim(1)?;
    let last = hidden.narrow(1, l - 1, 1)?;
    Ok(model
        .logits(&last)?
        .to_dtype(DType::F32)?
        .squeeze(0)?
        .squeeze(0)?
        .to_vec1::<f32>()?)
}

/// Generates a continuation of `prompt_ids` whose image (if any) is `pixel_values` with
/// `grids`. `on_token` sees every token as it is produced (streaming).
pub fn generate(
    model: &Qwen3Vl,
    prompt_ids: &[u32],
    image: Option<(&Tensor, &[GridThw])>,
    params: &SamplingParams,
    keep_step_logits: bool,
    mut on_token: impl FnMut(&GeneratedToken) -> Result<()>,
) -> Result<Generation> {
    params.validate()?;
    if prompt_ids.is_empty() {
        return Err(Qwen3VlError::Input("empty prompt".into()));
    }
    let vision: Option<VisionOutput> = match image {
        Some((pv, grids)) => Some(model.encode_images(pv, grids)?),
        None => None,
    };
    let grids: Vec<GridThw> = vision.as_ref().map(|v| v.grids.clone()).unwrap_or_default();
    let positions = model.rope_index(prompt_ids, &grids)?;
    let delta = positions.delta;
    let mut cache = model.new_cache();
    let batch = vec![prompt_ids.to_vec()];
    let pos = [positions];
    let out = model.forward(
        &ForwardInput {
            input_ids: &batch,
            vision: vision.as_ref(),
            positions: Some(&pos),
            ..Default::default()
        },
        Some(&mut cache),
    )?;
    let mut logits = last_logits(model, &out.hidden)?;
    let mut sampler = Sampler::new(params.clone());
    let mut tokens = Vec::new();
    let mut step_logits = Vec::new();
    for step in 0..params.max_new_tokens {
        let (tok, last) = sampler.emit(&logits, step)?;
        let id = tok.id;
        on_token(&tok)?;
        tokens.push(tok);
        if keep_step_logits {
            step_logits.push(std::mem::take(&mut logits));
        }
        if last {
            break;
        }
        let next = vec![vec![id]];
        let out = model.forward(
            &ForwardInput {
                input_ids: &next,
                rope_deltas: Some(&[delta]),
                ..Default::default()
            },
            Some(&mut cache),
        )?;
        logits = last_logits(model, &out.hidden)?;
    }
    Ok(Generation {
        tokens,
        step_logits,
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
    fn greedy_takes_the_first_maximum() {
        let mut s = Sampler::new(SamplingParams::greedy(4, vec![]));
        assert_eq!(s.pick(&[0.1, 3.0, 3.0, -1.0]).unwrap(), 1);
    }

    #[test]
    fn top_k_one_is_greedy_and_seeded_sampling_repeats() {
        let p = SamplingParams {
            temperature: 0.7,
            top_p: 1.0,
            top_k: Some(1),
            seed: 3,
            max_new_tokens: 1,
            stop_tokens: vec![],
        };
        let mut s = Sampler::new(p.clone());
        for _ in 0..20 {
            assert_eq!(s.pick(&[0.0, 1.0, 5.0, 2.0]).unwrap(), 2);
        }
        let logits = [0.5f32, 0.4, 0.3, 0.2, 0.1];
        let draw = |seed| {
            let mut s = Sampler::new(SamplingParams {
                top_k: None,
                seed,
                ..p.clone()
            });
            (0..32)
                .map(|_| s.pick(&logits).unwrap())
                .collect::<Vec<_>>()
        };
        assert_eq!(draw(9), draw(9));
        assert!(
            draw(9).iter().any(|&i| i != 0),
            "sampling never left the argmax"
        );
    }

    #[test]
    fn small_top_p_keeps_only_the_head() {
        let mut s = Sampler::new(SamplingParams {
            temperature: 1.0,
            top_p: 0.5,
            top_k: None,
            seed: 1,
            max_new_tokens: 1,
            stop_tokens: vec![],
        });
        // Token 0 holds ~0.87 of the mass, so a 0.5 nucleus is token 0 alone.
        for _ in 0..50 {
            assert_eq!(s.pick(&[4.0, 2.0, 1.0, 0.0]).unwrap(), 0);
        }
    }

    #[test]
    fn bad_parameters_are_errors() {
        let mut p = SamplingParams::greedy(1, vec![]);
        p.top_p = 0.0;
        assert!(p.validate().is_err());
        p.top_p = 1.0;
        p.temperature = -1.0;
        assert!(p.validate().is_err());
    }
}
