//! The one decoding loop: rows advance in lockstep through an in-place KV cache, each with its
//! own sampler, until every row has stopped.
//!
//! What it is: transformers' `generate` sampling loop (`_sample`) after the prefill, for a
//! batch: at every step each live row picks a token from its scores (its own [`Sampler`] and
//! random stream), rows that emit a stop token or reach `max_new_tokens` finish, finished rows
//! leave the cache ([`KvCache::drop_finished`], so no compute is spent on them), and the
//! others are fed their token. What the model is — the plain Qwen3-VL head, or the FocusDrive
//! head over text ∪ the row's own references whose input embedding is a prototype — is the
//! [`DecodeHook`]. A batch of one row is exactly the sequential loop, so `generate` and
//! `generate_mixed` run through here too.
//! What it is not: the prefill (the callers run it: one shared prompt expanded to G rows, or
//! one padded batch of prompts) or beam search. Transformers keeps finished rows in the batch
//! and feeds them padding; dropping them changes no live row's result.

use super::generate::GeneratedToken;
use super::sampler::Sampler;
use super::text::KvCache;
use super::Tensor;
use crate::error::Result;
use rayon::prelude::*;

/// What a decoding loop needs of its model.
pub(crate) trait DecodeHook {
    /// The next-token scores of the live rows from their last hidden states `hidden` `(R, D)`:
    /// one row of logits (local ids) per live row. `rows` are the rows' indices in the batch.
    fn scores(&self, hidden: &Tensor, rows: &[usize]) -> Result<Vec<Vec<f32>>>;
    /// Feeds one token per live row (`rows` as in `scores`) through the model and the cache;
    /// returns the new last hidden states `(R, D)`.
    fn feed(&self, tokens: &[u32], rows: &[usize], cache: &mut KvCache) -> Result<Tensor>;
}

/// What to keep of every step besides the tokens.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Keep {
    /// The raw scores of every step.
    pub step_logits: bool,
    /// The hidden state (detached) that produced each token.
    pub hidden: bool,
}

/// One row's decoded tokens and what was kept.
#[derive(Debug, Default)]
pub(crate) struct DecodedRow {
    /// The tokens, the stop token included when one was hit.
    pub tokens: Vec<GeneratedToken>,
    /// Raw scores of every step (when kept).
    pub step_logits: Vec<Vec<f32>>,
    /// `(D)` hidden states that produced the tokens (when kept).
    pub hidden: Vec<Tensor>,
}

struct Row {
    sampler: Sampler,
    out: DecodedRow,
    live: bool,
}

/// Decodes from `hidden` `(R, D)`, the last prefill states of the cache's R rows, with one
/// sampler per row, for at most `max_new_tokens` steps. `on_token(row, token)` sees every
/// token as it is produced, rows in order within a step.
pub(crate) fn decode<H: DecodeHook>(
    hook: &H,
    cache: &mut KvCache,
    hidden: Tensor,
    samplers: Vec<Sampler>,
    max_new_tokens: usize,
    keep: Keep,
    mut on_token: impl FnMut(usize, &GeneratedToken) -> Result<()>,
) -> Result<Vec<DecodedRow>> {
    let mut rows: Vec<Row> = samplers
        .into_iter()
        .map(|sampler| Row {
            sampler,
            out: DecodedRow::default(),
            live: true,
        })
        .collect();
    // Batch indices of the cache's rows (the live rows, in order).
    let mut live: Vec<usize> = (0..rows.len()).collect();
    let mut h = hidden;
    for step in 0..max_new_tokens {
        // 1. Scores of the live rows, then each row's pick (in parallel: own stream each).
        let scores = hook.scores(&h, &live)?;
        let mut picking: Vec<&mut Row> = rows.iter_mut().filter(|r| r.live).collect();
        let picks: Vec<Result<(GeneratedToken, bool)>> = picking
            .par_iter_mut()
            .zip(scores.par_iter())
            .map(|(row, logits)| row.sampler.emit(logits, step))
            .collect();
        // 2. Record in row order; finished rows are marked in the cache.
        let mut next = Vec::with_capacity(live.len());
        for (i, ((row, pick), logits)) in picking.into_iter().zip(picks).zip(scores).enumerate() {
            let (tok, last) = pick?;
            on_token(live[i], &tok)?;
            if keep.hidden {
                row.out.hidden.push(h.get(i)?.detach());
            }
            if keep.step_logits {
                row.out.step_logits.push(logits);
            }
            if last {
                row.live = false;
                cache.mark_finished(i)?;
            } else {
                next.push(tok.id);
            }
            row.out.tokens.push(tok);
        }
        if next.is_empty() {
            break;
        }
        // 3. Drop the finished rows, feed the others.
        if next.len() < live.len() {
            let kept = cache.drop_finished()?;
            live = kept.iter().map(|&i| live[i]).collect();
        }
        h = hook.feed(&next, &live, cache)?;
    }
    Ok(rows.into_iter().map(|r| r.out).collect())
}
