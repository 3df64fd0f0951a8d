//! Mixed text ∪ reference decoding of one prompt with its image (spec §6.6, PaDT
//! `_sample_vision_token` and `eval/test_demo.py`).
//!
//! What it is: prefill with the image (prototypes computed once, detached as PaDT's cached
//! `past_image_embeds`), then incremental decode over the text vocabulary and the image's own
//! references; a generated reference `V + k` feeds its prototype (learned-id mode: its table
//! row) as the next input embedding. Token picking is `qwen3vl::generate`'s sampler
//! (greedy = first maximum; temperature → top-k → top-p, seeded).
//! What it is not: batched decoding, or PaDT's `parseVRTintoCompletion` / box decoder.

use super::model::{FocusInput, FocusModel};
use crate::qwen3vl::generate::Sampler;
use crate::qwen3vl::{
    DType, GeneratedToken, GridThw, Qwen3VlError, Result, SamplingParams, Tensor,
};

/// A finished mixed generation.
#[derive(Debug, Clone)]
pub struct MixedGeneration {
    /// Generated tokens (local ids: `V + k` for references), the stop token included when hit;
    /// `logprob` is over text ∪ own references (raw logits, before temperature/truncation).
    pub tokens: Vec<GeneratedToken>,
    /// `(T, D)`: row t is the final post-norm hidden state that produced token t (PaDT keeps
    /// these for its decoder and FocusDrive for the gaze readout).
    pub hidden: Tensor,
    /// The image's prototypes `(N, D)` (empty `(0, D)` for the text-only variants).
    pub prototypes: Tensor,
    /// Prompt length in tokens.
    pub prompt_tokens: usize,
}

fn last_row(hidden: &Tensor) -> Result<Tensor> {
    let (_, l, _) = hidden.dims3()?;
    Ok(hidden.narrow(1, l - 1, 1)?.squeeze(0)?)
}

/// Generates a continuation of `prompt_ids` (local ids; references allowed) whose one image
/// is `pixel_values` with `grid`. `on_token` sees every token as it is produced.
pub fn generate_mixed(
    model: &FocusModel,
    prompt_ids: &[u32],
    pixel_values: &Tensor,
    grid: GridThw,
    params: &SamplingParams,
    mut on_token: impl FnMut(&GeneratedToken) -> Result<()>,
) -> Result<MixedGeneration> {
    params.validate()?;
    if prompt_ids.is_empty() {
        return Err(Qwen3VlError::Input("empty prompt".into()));
    }
    let vlm = model.vlm();
    let vision = vlm.encode_images(pixel_values, &[grid])?;
    let n = vision.embeds.dim(0)?;
    let positions = vlm.rope_index(prompt_ids, &[grid])?;
    let delta = positions.delta;
    let mut cache = vlm.new_cache();
    // 1. Prefill                                       (1, L, D)
    let out = model.forward(
        &FocusInput {
            input_ids: &[prompt_ids.to_vec()],
            vision: Some(&vision),
            images: std::slice::from_ref(&(0..n)),
            positions: Some(&[positions]),
            ..Default::default()
        },
        Some(&mut cache),
    )?;
    let protos: Vec<Tensor> = out.prototypes.iter().map(|p| p.detach()).collect();
    let mut h = last_row(&out.hidden)?;
    let mut sampler = Sampler::new(params.clone());
    let mut tokens = Vec::new();
    let mut rows = Vec::new();
    for step in 0..params.max_new_tokens {
        // 2. Scores over text ∪ own references        (V + N)
        let logits: Vec<f32> = model
            .local_logits(&h, protos.first())?
            .to_dtype(DType::F32)?
            .squeeze(0)?
            .to_vec1()?;
        let (tok, last) = sampler.emit(&logits, step)?;
        let id = tok.id;
        on_token(&tok)?;
        tokens.push(tok);
        rows.push(h.clone());
        if last {
            break;
        }
        // 3. Feed the token (a reference embeds as its prototype / table row).
        let out = model.forward(
            &FocusInput {
                input_ids: &[vec![id]],
                prototypes: Some(&protos),
                rope_deltas: Some(&[delta]),
                ..Default::default()
            },
            Some(&mut cache),
        )?;
        h = last_row(&out.hidden)?;
    }
    let d = vlm.config().text_config.hidden_size;
    let hidden = if rows.is_empty() {
        Tensor::zeros((0, d), vlm.dtype(), vlm.device())?
    } else {
        Tensor::cat(&rows, 0)?
    };
    let prototypes = match protos.into_iter().next() {
        Some(p) => p,
        None => Tensor::zeros((0, d), vlm.dtype(), vlm.device())?,
    };
    Ok(MixedGeneration {
        tokens,
        hidden,
        prototypes,
        prompt_tokens: prompt_ids.len(),
    })
}
