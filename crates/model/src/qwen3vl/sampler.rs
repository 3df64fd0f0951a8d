//! Picking the next token from logits: greedy, or sampled from a seeded ChaCha8 stream.
//!
//! What it is: transformers' `generate` token choice for one row. Greedy takes the first
//! maximum (`torch.argmax`). Sampling applies HF's logits processors in their order —
//! temperature, then top-k, then top-p (`TemperatureLogitsWarper`, `TopKLogitsWarper`,
//! `TopPLogitsWarper`: drop the tokens whose ascending cumulative mass is ≤ 1 − top_p, keep at
//! least one) — and draws one uniform number per token. Without truncation (top-p = 1, no
//! top-k: the paper's GRPO setting, temperature 1.1) nothing is sorted: the draw is an inverse
//! CDF over the vocabulary in index order, in one vectorised pass for the normaliser and one
//! scan up to the drawn mass. With truncation the tokens are sorted by probability first
//! (stable, so ties keep index order) and the draw runs over that order.
//! What it is not: torch's random stream. `torch.multinomial` draws from Philox/MT19937 and
//! our stream is ChaCha8 (`rand_chacha`), so a seed reproduces our own samples, not PyTorch's;
//! the distribution is the same. Row r of a batch draws from its own stream, seeded by the
//! caller ([`row_seed`] derives one from (seed, step, scene, row)); a row decoded alone with
//! the same seed draws the same numbers.

use super::generate::{GeneratedToken, SamplingOptions};
use crate::error::{ModelError, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A seed for row `row` of scene `scene` at training step `step` of a run seeded `seed`:
/// SplitMix64's finaliser folded over the four numbers, so nearby inputs give unrelated
/// streams. Pass it as the row's seed of a batched generation.
pub fn row_seed(seed: u64, step: u64, scene: u64, row: u64) -> u64 {
    fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    [step, scene, row]
        .into_iter()
        .fold(mix(seed), |acc, w| mix(acc ^ mix(w)))
}

/// The token picker of one row (shared by every decoding path).
#[derive(Debug)]
pub(crate) struct Sampler {
    params: SamplingOptions,
    rng: ChaCha8Rng,
}

impl Sampler {
    /// A picker drawing from the stream of `params.seed`.
    pub(crate) fn new(params: SamplingOptions) -> Self {
        let seed = params.seed;
        Self::with_seed(params, seed)
    }

    /// A picker drawing from the stream of `seed` (a batch row's own seed).
    pub(crate) fn with_seed(params: SamplingOptions, seed: u64) -> Self {
        Self {
            params,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// Step `step`'s token from `logits`, with its log-probability under the raw logits, and
    /// whether it is the last one (a stop token, or `max_new_tokens` reached).
    pub(crate) fn emit(&mut self, logits: &[f32], step: usize) -> Result<(GeneratedToken, bool)> {
        let id = self.pick(logits)?;
        let tok = GeneratedToken {
            id: id as u32,
            logprob: logits[id] - super::fast::log_sum_exp(logits),
        };
        let last =
            self.params.stop_tokens.contains(&tok.id) || step + 1 == self.params.max_new_tokens;
        Ok((tok, last))
    }

    fn pick(&mut self, logits: &[f32]) -> Result<usize> {
        if logits.is_empty() {
            return Err(ModelError::EmptyLogits);
        }
        if self.params.temperature == 0.0 {
            return Ok(argmax(logits));
        }
        let truncates =
            self.params.top_p < 1.0 || self.params.top_k.is_some_and(|k| k > 0 && k < logits.len());
        if truncates {
            self.pick_truncated(logits)
        } else {
            let u: f64 = self.rng.gen();
            Ok(inverse_cdf(logits, self.params.temperature as f32, u))
        }
    }

    /// Temperature → top-k → top-p over the tokens sorted by probability, then one draw.
    fn pick_truncated(&mut self, logits: &[f32]) -> Result<usize> {
        let t = self.params.temperature as f32;
        let mut scored: Vec<(usize, f32)> = logits.iter().map(|&v| v / t).enumerate().collect();
        scored.sort_by(|a, b| b.1.total_cmp(&a.1));
        if let Some(k) = self.params.top_k.filter(|&k| k > 0) {
            scored.truncate(k);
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

/// The first maximum, as `torch.argmax`.
fn argmax(logits: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in logits.iter().enumerate() {
        if v > logits[best] {
            best = i;
        }
    }
    best
}

/// Positions per block of the inverse-CDF scan.
const BLOCK: usize = 512;

focusdrive_simd::wide_fn! {
    /// `Σ exp(v / t − max)` over a block in f64, eight interleaved partial sums (so that the
    /// loop vectorises).
    fn block_mass(c: &[f32], t: f32, max: f32) -> f64 {
        use super::fast::exp_f32;
        let mut lanes = [0f64; 8];
        let eights = c.chunks_exact(8);
        let rest: f64 = eights
            .remainder()
            .iter()
            .map(|&v| f64::from(exp_f32(v / t - max)))
            .sum();
        for e in eights {
            for (s, &v) in lanes.iter_mut().zip(e) {
                *s += f64::from(exp_f32(v / t - max));
            }
        }
        lanes.iter().sum::<f64>() + rest
    }
}

/// The token at mass `u ∈ [0, 1)` of `softmax(logits / t)` in index order: weights
/// `exp(logits_i / t − max / t)` (f32, as the sorted path), summed in f64 per block of
/// [`BLOCK`]; the scan walks block sums, then the block's tokens. Rounding can leave the
/// walk short of the drawn mass; the last token with weight then wins.
fn inverse_cdf(logits: &[f32], t: f32, u: f64) -> usize {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max) / t;
    let weight = |v: f32| f64::from(super::fast::exp_f32(v / t - max));
    let blocks: Vec<f64> = logits
        .chunks(BLOCK)
        .map(|c| block_mass(c, t, max))
        .collect();
    let target = u * blocks.iter().sum::<f64>();
    let mut acc = 0.0;
    let mut last_positive = argmax(logits);
    for (b, &mass) in blocks.iter().enumerate() {
        if mass > 0.0 {
            let start = b * BLOCK;
            let chunk = &logits[start..(start + BLOCK).min(logits.len())];
            if acc + mass > target {
                for (i, &v) in chunk.iter().enumerate() {
                    let w = weight(v);
                    acc += w;
                    if acc > target {
                        return start + i;
                    }
                    if w > 0.0 {
                        last_positive = start + i;
                    }
                }
                return last_positive;
            }
            if let Some(i) = chunk.iter().rposition(|&v| weight(v) > 0.0) {
                last_positive = start + i;
            }
        }
        acc += mass;
    }
    last_positive
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(temperature: f64, top_p: f64, top_k: Option<usize>, seed: u64) -> SamplingOptions {
        SamplingOptions {
            temperature,
            top_p,
            top_k,
            seed,
            max_new_tokens: 1,
            stop_tokens: vec![],
        }
    }

    #[test]
    fn greedy_takes_the_first_maximum() {
        let mut s = Sampler::new(SamplingOptions::greedy(4, vec![]));
        assert_eq!(s.pick(&[0.1, 3.0, 3.0, -1.0]).unwrap(), 1);
    }

    #[test]
    fn top_k_one_is_greedy_and_seeded_sampling_repeats() {
        let mut s = Sampler::new(params(0.7, 1.0, Some(1), 3));
        for _ in 0..20 {
            assert_eq!(s.pick(&[0.0, 1.0, 5.0, 2.0]).unwrap(), 2);
        }
        let logits = [0.5f32, 0.4, 0.3, 0.2, 0.1];
        let draw = |seed| {
            let mut s = Sampler::new(params(0.7, 1.0, None, seed));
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
        let mut s = Sampler::new(params(1.0, 0.5, None, 1));
        // Token 0 holds ~0.87 of the mass, so a 0.5 nucleus is token 0 alone.
        for _ in 0..50 {
            assert_eq!(s.pick(&[4.0, 2.0, 1.0, 0.0]).unwrap(), 0);
        }
    }

    #[test]
    fn the_inverse_cdf_walks_index_order_across_blocks() {
        // Three equal tokens far apart (the rest at −∞), in three different blocks.
        let mut logits = vec![f32::NEG_INFINITY; 3 * BLOCK];
        for &i in &[5, BLOCK + 7, 2 * BLOCK + 1] {
            logits[i] = 2.0;
        }
        assert_eq!(inverse_cdf(&logits, 1.1, 0.0), 5);
        assert_eq!(inverse_cdf(&logits, 1.1, 0.34), BLOCK + 7);
        assert_eq!(inverse_cdf(&logits, 1.1, 0.67), 2 * BLOCK + 1);
        assert_eq!(inverse_cdf(&logits, 1.1, 1.0 - 1e-17), 2 * BLOCK + 1);
    }

    #[test]
    fn the_inverse_cdf_draws_the_softmax_at_temperature() {
        // logits ln(1), ln(2), ln(3) at t = 1 → masses 1/6, 2/6, 3/6; at t = 2 the square
        // roots 1, √2, √3.
        let logits = [0f32, 2f32.ln(), 3f32.ln()];
        let count = |t: f32| {
            let mut hits = [0usize; 3];
            let n = 6000;
            for k in 0..n {
                hits[inverse_cdf(&logits, t, (k as f64 + 0.5) / n as f64)] += 1;
            }
            hits
        };
        assert_eq!(count(1.0), [1000, 2000, 3000]);
        let s = 1.0 + 2f64.sqrt() + 3f64.sqrt();
        let want = [1.0 / s, 2f64.sqrt() / s, 3f64.sqrt() / s];
        for (got, p) in count(2.0).iter().zip(want) {
            assert!((*got as f64 - 6000.0 * p).abs() <= 1.0, "{got} vs {p}");
        }
    }

    #[test]
    fn row_seeds_differ_per_coordinate_and_repeat() {
        let base = row_seed(7, 3, 11, 2);
        assert_eq!(base, row_seed(7, 3, 11, 2));
        let others = [
            row_seed(8, 3, 11, 2),
            row_seed(7, 4, 11, 2),
            row_seed(7, 3, 12, 2),
            row_seed(7, 3, 11, 3),
            row_seed(7, 11, 3, 2),
        ];
        assert!(others.iter().all(|&s| s != base), "{others:?}");
    }
}
