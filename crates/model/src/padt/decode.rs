//! Mixed text ∪ reference decoding (spec §6.6, PaDT `_sample_vision_token` and
//! `eval/test_demo.py`): one prompt, one prompt expanded to a group of samples, or a batch of
//! prompts each with its own image.
//!
//! What it is: prefill with the image (prototypes computed once, detached as PaDT's cached
//! `past_image_embeds`), then incremental decoding — the loop of `qwen3vl::decode`, shared
//! with text-only generation — over the text vocabulary and the row's own image's references;
//! a generated reference `V + k` feeds its prototype (learned-id mode: its table row) as the
//! next input embedding. Token picking is the shared sampler (greedy = first maximum;
//! temperature → top-k → top-p as HF's logits processors; one seeded ChaCha8 stream per row,
//! not torch's). [`generate_mixed_batch`] with [`Prompts::Shared`] is GRPO's group sampling
//! (one prefill, the cache copied to G rows); with [`Prompts::PerRow`] it is plan evaluation's
//! batched greedy decoding over scenes, equal token for token to [`generate_mixed`] per scene.
//! What it is not: PaDT's `parseVRTintoCompletion` / box decoder.

use super::model::{FocusInput, FocusModel};
use crate::error::{ModelError, Result};
use crate::qwen3vl::decode::{decode, DecodeHook, Keep};
use crate::qwen3vl::generate::{batch_ids, last_rows, row_samplers};
use crate::qwen3vl::sampler::Sampler;
use crate::qwen3vl::{
    DType, GeneratedToken, GridThw, KvCache, Prompts, SamplingOptions, Tensor, VisionOutput,
};
use std::ops::Range;

/// One prompt of the FocusDrive model: token ids (local; references allowed) and its image.
#[derive(Debug, Clone, Copy)]
pub struct FocusPrompt<'a> {
    /// Token ids, the image's pads included.
    pub ids: &'a [u32],
    /// The image's pixel rows `(N_p, C_in)`.
    pub pixel_values: &'a Tensor,
    /// The image's patch grid.
    pub grid: GridThw,
}

/// A finished mixed generation.
#[derive(Debug, Clone)]
pub struct MixedGeneration {
    /// Generated tokens (local ids: `V + k` for references), the stop token included when hit;
    /// `logprob` is over text ∪ own references (raw logits, before temperature/truncation).
    pub tokens: Vec<GeneratedToken>,
    /// `(T, D)`: row t is the final post-norm hidden state that produced token t (PaDT keeps
    /// these for its decoder and FocusDrive for the gaze readout); detached.
    pub hidden: Tensor,
    /// The image's prototypes `(N, D)` (empty `(0, D)` for the text-only variants).
    pub prototypes: Tensor,
    /// Prompt length in tokens.
    pub prompt_tokens: usize,
}

/// The FocusDrive head and reference embedding for a batch of rows.
struct MixedHook<'a> {
    model: &'a FocusModel,
    /// Each row's prototypes (detached); empty for the text-only variants.
    protos: Vec<Tensor>,
    /// All rows share one image (one reference product for the whole batch).
    shared_image: bool,
    /// Rope delta of every row.
    deltas: Vec<i64>,
}

impl DecodeHook for MixedHook<'_> {
    fn scores(&self, hidden: &Tensor, rows: &[usize]) -> Result<Vec<Vec<f32>>> {
        // [W_text h ; P_r h] per row: text logits (R, V) in one product, then the references.
        let text = self.model.vlm().decode_logits(hidden)?;
        let logits = match self.protos.first() {
            None => text,
            Some(p) if self.shared_image => Tensor::cat(
                &[
                    &text,
                    &self
                        .model
                        .reference_scores(hidden, p)?
                        .to_dtype(text.dtype())?,
                ],
                1,
            )?,
            Some(_) => {
                let mut out = Vec::with_capacity(rows.len());
                for (i, &r) in rows.iter().enumerate() {
                    let h = hidden.narrow(0, i, 1)?;
                    let refs = self.model.reference_scores(&h, &self.protos[r])?;
                    let row =
                        Tensor::cat(&[&text.narrow(0, i, 1)?, &refs.to_dtype(text.dtype())?], 1)?;
                    out.push(row.to_dtype(DType::F32)?.squeeze(0)?.to_vec1::<f32>()?);
                }
                return Ok(out);
            }
        };
        Ok(logits.to_dtype(DType::F32)?.to_vec2::<f32>()?)
    }

    fn feed(&self, tokens: &[u32], rows: &[usize], cache: &mut KvCache) -> Result<Tensor> {
        let ids: Vec<Vec<u32>> = tokens.iter().map(|&t| vec![t]).collect();
        let deltas: Vec<i64> = rows.iter().map(|&r| self.deltas[r]).collect();
        let protos: Vec<Tensor> = if self.protos.is_empty() {
            Vec::new()
        } else {
            rows.iter().map(|&r| self.protos[r].clone()).collect()
        };
        let out = self.model.forward(
            &FocusInput {
                input_ids: &ids,
                prototypes: (!protos.is_empty()).then_some(protos.as_slice()),
                rope_deltas: Some(&deltas),
                ..Default::default()
            },
            Some(cache),
        )?;
        Ok(out.hidden.squeeze(1)?)
    }
}

/// The prefill of a batch.
pub(super) struct Prefilled {
    /// The cache after the prompts.
    pub cache: KvCache,
    /// Last hidden states `(R, D)`.
    pub hidden: Tensor,
    /// Per-row prototypes (empty for the text-only variants).
    pub protos: Vec<Tensor>,
    /// All rows share one image.
    pub shared_image: bool,
    /// Rope deltas.
    pub deltas: Vec<i64>,
    /// Prompt lengths.
    pub prompt_lens: Vec<usize>,
}

/// The images of `prompts` through one vision call, and each prompt's rows of its embeddings.
pub(crate) fn encode_images(
    model: &FocusModel,
    prompts: &[FocusPrompt<'_>],
) -> Result<(VisionOutput, Vec<Range<usize>>)> {
    let vlm = model.vlm();
    let pixels: Vec<&Tensor> = prompts.iter().map(|p| p.pixel_values).collect();
    let grids: Vec<GridThw> = prompts.iter().map(|p| p.grid).collect();
    let vision = vlm.encode_images(&Tensor::cat(&pixels, 0)?, &grids)?;
    let merge = vlm.config().vision_config.spatial_merge_size;
    let mut start = 0;
    let images = grids
        .iter()
        .map(|g| {
            let rows = start..start + g.merged_tokens(merge);
            start = rows.end;
            rows
        })
        .collect();
    Ok((vision, images))
}

/// Right-padded prefill of `prompts` (images encoded in one vision call) into `cache`
/// (`detach`: keep no graph). The prototypes keep their graph unless `detach`.
pub(super) fn prefill(
    model: &FocusModel,
    prompts: &[FocusPrompt<'_>],
    mut cache: KvCache,
    detach: bool,
) -> Result<Prefilled> {
    let (ids, lens) = batch_ids(prompts.iter().map(|p| p.ids))?;
    let vlm = model.vlm();
    let (vision, images) = encode_images(model, prompts)?;
    let positions = prompts
        .iter()
        .map(|p| vlm.rope_index(p.ids, &[p.grid]))
        .collect::<Result<Vec<_>>>()?;
    let out = model.forward(
        &FocusInput {
            input_ids: &ids,
            vision: Some(&vision),
            images: &images,
            positions: Some(&positions),
            detach,
            ..Default::default()
        },
        Some(&mut cache),
    )?;
    let protos = if detach {
        out.prototypes.iter().map(Tensor::detach).collect()
    } else {
        out.prototypes
    };
    Ok(Prefilled {
        cache,
        hidden: last_rows(&out.hidden, &lens)?,
        protos,
        shared_image: prompts.len() == 1,
        deltas: positions.iter().map(|p| p.delta).collect(),
        prompt_lens: lens,
    })
}

/// [`prefill`] for decoding: an in-place cache with room for `max_new_tokens` more
/// positions per row, and no graph kept.
fn prefill_for_decoding(
    model: &FocusModel,
    prompts: &[FocusPrompt<'_>],
    max_new_tokens: usize,
) -> Result<Prefilled> {
    let longest = prompts.iter().map(|p| p.ids.len()).max().unwrap_or(0);
    let cache = model
        .vlm()
        .new_cache_with_capacity(longest + max_new_tokens);
    prefill(model, prompts, cache, true)
}

/// Runs the shared loop over a prefilled batch.
fn run(
    model: &FocusModel,
    pre: Prefilled,
    samplers: Vec<Sampler>,
    params: &SamplingOptions,
    on_token: impl FnMut(usize, &GeneratedToken) -> Result<()>,
) -> Result<Vec<MixedGeneration>> {
    let Prefilled {
        mut cache,
        hidden,
        protos,
        shared_image,
        deltas,
        prompt_lens,
    } = pre;
    let hook = MixedHook {
        model,
        protos,
        shared_image,
        deltas,
    };
    let keep = Keep {
        step_logits: false,
        hidden: true,
    };
    let rows = decode(
        &hook,
        &mut cache,
        hidden,
        samplers,
        params.max_new_tokens,
        keep,
        on_token,
    )?;
    let vlm = model.vlm();
    let d = vlm.config().text_config.hidden_size;
    let empty = || Tensor::zeros((0, d), vlm.dtype(), vlm.device());
    rows.into_iter()
        .enumerate()
        .map(|(r, row)| {
            let hidden = if row.hidden.is_empty() {
                empty()?
            } else {
                Tensor::stack(&row.hidden, 0)?
            };
            let prototypes = match hook.protos.get(r) {
                Some(p) => p.clone(),
                None => empty()?,
            };
            Ok(MixedGeneration {
                tokens: row.tokens,
                hidden,
                prototypes,
                prompt_tokens: prompt_lens[r],
            })
        })
        .collect()
}

/// Generates a continuation of `prompt_ids` (local ids; references allowed) whose one image
/// is `pixel_values` with `grid`. `on_token` sees every token as it is produced.
pub fn generate_mixed(
    model: &FocusModel,
    prompt_ids: &[u32],
    pixel_values: &Tensor,
    grid: GridThw,
    params: &SamplingOptions,
    mut on_token: impl FnMut(&GeneratedToken) -> Result<()>,
) -> Result<MixedGeneration> {
    params.validate()?;
    let prompt = FocusPrompt {
        ids: prompt_ids,
        pixel_values,
        grid,
    };
    let pre = prefill_for_decoding(model, &[prompt], params.max_new_tokens)?;
    let samplers = vec![Sampler::new(params.clone())];
    run(model, pre, samplers, params, |_, t| on_token(t))?
        .pop()
        .ok_or(ModelError::NoRowDecoded)
}

/// Decodes a batch with the FocusDrive head: one shared prompt (image + text) prefilled once
/// and expanded to G rows (group sampling), or one prompt per row, each with its own image
/// (batched greedy decoding over scenes). Row r samples from `seeds[r]` (see
/// [`crate::qwen3vl::row_seed`]); greedy decoding may pass no seeds. Each row's result is what
/// [`generate_mixed`] with that row's prompt and seed returns.
pub fn generate_mixed_batch(
    model: &FocusModel,
    prompts: &Prompts<'_, FocusPrompt<'_>>,
    params: &SamplingOptions,
    seeds: &[u64],
) -> Result<Vec<MixedGeneration>> {
    params.validate()?;
    let samplers = row_samplers(params, seeds, prompts.rows())?;
    let pre = match prompts {
        Prompts::Shared { prompt, rows } => {
            let mut pre =
                prefill_for_decoding(model, std::slice::from_ref(prompt), params.max_new_tokens)?;
            pre.cache.expand_rows(*rows)?;
            pre.hidden = pre
                .hidden
                .broadcast_as((*rows, pre.hidden.dim(1)?))?
                .contiguous()?;
            pre.deltas = vec![pre.deltas[0]; *rows];
            pre.prompt_lens = vec![pre.prompt_lens[0]; *rows];
            pre.protos = pre
                .protos
                .first()
                .map(|p| vec![p.clone(); *rows])
                .unwrap_or_default();
            pre.shared_image = true;
            pre
        }
        Prompts::PerRow(ps) => prefill_for_decoding(model, ps, params.max_new_tokens)?,
    };
    run(model, pre, samplers, params, |_, _| Ok(()))
}
