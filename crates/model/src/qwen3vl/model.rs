//! `Qwen3Vl`: the whole model (`Qwen3VLForConditionalGeneration`) and the forward API that
//! FocusDrive builds on (spec §4, §6.3–6.4).
//!
//! What it is: token embedding, `<|image_pad|>` scatter of the merged image embeddings,
//! optional overriding of input embeddings at chosen positions (visual-reference tokens are
//! fed that way), MRoPE positions, the decoder with deepstack, final hidden states for every
//! position, and logits through the tied (or separate) head. Every op is differentiable.
//! What it is not: the sampling loop (`generate.rs`) or the PaDT prototype head (a later issue
//! extends the head with `logits_with_extra`).
//!
//! Dimension letters: B batch, L positions, D text width, V vocabulary rows, N image tokens.

use super::config::Config;
use super::error::{Qwen3VlError, Result};
use super::ops::replace_rows;
use super::processor::GridThw;
use super::rope::{get_rope_index, MropePositions, MropeSlice, TextRotary};
use super::text::{Deepstack, KvCache, TextModel};
use super::vision::{VisionModel, VisionOutput};
use candle_core::{DType, Device, Tensor};
use candle_nn::{Init, VarBuilder};

/// Input embeddings to substitute at chosen positions: rows `(K, D)` for `(b, pos)` pairs.
#[derive(Debug, Clone)]
pub struct EmbedOverride {
    /// `(batch index, position)` of each substituted row, in the row order of `rows`.
    pub positions: Vec<(usize, usize)>,
    /// The replacement embeddings `(K, D)`.
    pub rows: Tensor,
}

/// One forward call over new tokens.
#[derive(Debug, Clone, Default)]
pub struct ForwardInput<'a> {
    /// Token ids, one `Vec` of equal length L per sample (no padding).
    pub input_ids: &'a [Vec<u32>],
    /// Vision output whose embeddings fill the `<|image_pad|>` positions (row-major over
    /// `(b, pos)`) and whose deepstack features are added after the first decoder layers.
    pub vision: Option<&'a VisionOutput>,
    /// Replacement input embeddings (applied after the image scatter).
    pub overrides: Option<&'a EmbedOverride>,
    /// MRoPE positions per sample; `None` = text positions `cache_len + rope_delta + i`.
    pub positions: Option<&'a [MropePositions]>,
    /// Per-sample rope delta for text positions when `positions` is `None` (decode steps).
    pub rope_deltas: Option<&'a [i64]>,
}

/// The result of a forward call.
#[derive(Debug, Clone)]
pub struct ForwardOutput {
    /// Final post-norm hidden states `(B, L, D)` at every position.
    pub hidden: Tensor,
}

/// Qwen3-VL: vision tower, decoder and head.
#[derive(Debug, Clone)]
pub struct Qwen3Vl {
    cfg: Config,
    visual: VisionModel,
    embed_tokens: Tensor,
    text: TextModel,
    lm_head: Option<Tensor>,
    rotary: TextRotary,
    dtype: DType,
    device: Device,
}

impl Qwen3Vl {
    /// Builds the model from a checkpoint tree rooted at the top (`model.visual`,
    /// `model.language_model`, `lm_head`). With a `VarMap`-backed builder the parameters are
    /// created (normal(0, 0.02) matrices, unit norms, zero biases) and are trainable.
    pub fn new(cfg: &Config, vb: VarBuilder) -> Result<Self> {
        let t = &cfg.text_config;
        let visual = VisionModel::new(cfg, vb.pp("model.visual"))?;
        let lm = vb.pp("model.language_model");
        let embed_tokens = lm.pp("embed_tokens").get_with_hints(
            (t.vocab_size, t.hidden_size),
            "weight",
            Init::Randn {
                mean: 0.0,
                stdev: 0.02,
            },
        )?;
        let text = TextModel::new(t, lm)?;
        let lm_head = if cfg.tied() {
            None
        } else {
            Some(vb.pp("lm_head").get_with_hints(
                (t.vocab_size, t.hidden_size),
                "weight",
                Init::Randn {
                    mean: 0.0,
                    stdev: 0.02,
                },
            )?)
        };
        let rope = cfg.text_rope();
        let rotary = TextRotary::new(t.head_dim(), rope.theta, rope.mrope_section);
        Ok(Self {
            cfg: cfg.clone(),
            visual,
            embed_tokens,
            text,
            lm_head,
            rotary,
            dtype: vb.dtype(),
            device: vb.device().clone(),
        })
    }

    /// The config.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// Activation dtype.
    pub fn dtype(&self) -> DType {
        self.dtype
    }

    /// Device.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// A fresh KV cache for this model.
    pub fn new_cache(&self) -> KvCache {
        KvCache::new(self.text.n_layers())
    }

    /// The input embedding table `(V, D)` (also the tied head).
    pub fn embed_table(&self) -> &Tensor {
        &self.embed_tokens
    }

    /// Runs the vision tower: `pixel_values` `(N_p, C_in)` f32 → merged embeddings `(N, D)`
    /// and deepstack features.
    pub fn encode_images(&self, pixel_values: &Tensor, grids: &[GridThw]) -> Result<VisionOutput> {
        self.visual.forward(pixel_values, grids)
    }

    /// MRoPE positions of one prompt (spec §4.2).
    pub fn rope_index(&self, ids: &[u32], grids: &[GridThw]) -> Result<MropePositions> {
        get_rope_index(
            ids,
            self.cfg.image_token_id,
            grids,
            self.cfg.vision_config.spatial_merge_size,
        )
    }

    /// Token embeddings `(B·L, D)` with images scattered and overrides applied.
    fn input_embeds(&self, input: &ForwardInput<'_>, l: usize) -> Result<(Tensor, Vec<u32>)> {
        let v = self.cfg.text_config.vocab_size as u32;
        let flat: Vec<u32> = input.input_ids.iter().flatten().copied().collect();
        if let Some(bad) = flat.iter().find(|&&t| t >= v) {
            return Err(Qwen3VlError::Input(format!(
                "token id {bad} is outside the embedding table of {v} rows"
            )));
        }
        let ids = Tensor::from_slice(&flat, flat.len(), &self.device)?;
        let mut x = self.embed_tokens.index_select(&ids, 0)?;
        let image_rows: Vec<u32> = flat
            .iter()
            .enumerate()
            .filter(|(_, &t)| t == self.cfg.image_token_id)
            .map(|(i, _)| i as u32)
            .collect();
        if let Some(vis) = input.vision {
            let n = vis.embeds.dim(0)?;
            if n != image_rows.len() {
                return Err(Qwen3VlError::Input(format!(
                    "image features and image tokens do not match: {} tokens, {n} features",
                    image_rows.len()
                )));
            }
            x = replace_rows(&x, &image_rows, &vis.embeds)?;
        }
        if let Some(ov) = input.overrides {
            let rows: Vec<u32> = ov
                .positions
                .iter()
                .map(|&(b, p)| {
                    if b >= input.input_ids.len() || p >= l {
                        Err(Qwen3VlError::Input(format!(
                            "embedding override at ({b}, {p}) is outside the batch {}×{l}",
                            input.input_ids.len()
                        )))
                    } else {
                        Ok((b * l + p) as u32)
                    }
                })
                .collect::<Result<_>>()?;
            if ov.rows.dim(0)? != rows.len() {
                return Err(Qwen3VlError::Input(format!(
                    "{} override positions but {} override rows",
                    rows.len(),
                    ov.rows.dim(0)?
                )));
            }
            x = replace_rows(&x, &rows, &ov.rows)?;
        }
        Ok((x, image_rows))
    }

    /// Forward over new tokens, appending to `cache` when given. Returns the final hidden
    /// states of every new position.
    pub fn forward(
        &self,
        input: &ForwardInput<'_>,
        cache: Option<&mut KvCache>,
    ) -> Result<ForwardOutput> {
        let b = input.input_ids.len();
        let l = input.input_ids.first().map(|s| s.len()).unwrap_or(0);
        if b == 0 || l == 0 || input.input_ids.iter().any(|s| s.len() != l) {
            return Err(Qwen3VlError::Input(
                "forward needs a non-empty batch of equal-length sequences".into(),
            ));
        }
        let d = self.cfg.text_config.hidden_size;
        // 1. Embeddings (B·L, D) with images and overrides.
        let (x, image_rows) = self.input_embeds(input, l)?;
        let x = x.reshape((b, l, d))?;
        // 2. Rope tables from explicit MRoPE positions or text positions.
        let past = cache.as_deref().map(|c| c.seq_len()).unwrap_or(0);
        let slices: Vec<MropeSlice<'_>> = match input.positions {
            Some(ps) => {
                if ps.len() != b
                    || ps
                        .iter()
                        .any(|p| p.axes[0].len() != past + l && p.axes[0].len() != l)
                {
                    return Err(Qwen3VlError::Input(format!(
                        "positions for {} sequences of {} positions expected",
                        b,
                        past + l
                    )));
                }
                ps.iter()
                    .map(|p| {
                        let start = p.axes[0].len() - l;
                        MropeSlice::Axes(&p.axes, start, l)
                    })
                    .collect()
            }
            None => (0..b)
                .map(|i| MropeSlice::Uniform {
                    start: past as i64
                        + input
                            .rope_deltas
                            .and_then(|r| r.get(i))
                            .copied()
                            .unwrap_or(0),
                    len: l,
                })
                .collect(),
        };
        let (cos, sin) = self.rotary.cos_sin(&slices, self.dtype, &self.device)?;
        // 3. Decoder with deepstack at the image rows.
        let deepstack = input.vision.map(|v| Deepstack {
            rows: &image_rows,
            features: &v.deepstack,
        });
        let hidden = self.text.forward(&x, &cos, &sin, cache, deepstack)?;
        Ok(ForwardOutput { hidden })
    }

    /// Logits `(…, V)` = `hidden · Wᵀ` with W the tied embedding table or `lm_head`.
    pub fn logits(&self, hidden: &Tensor) -> Result<Tensor> {
        let w = self.lm_head.as_ref().unwrap_or(&self.embed_tokens);
        Ok(hidden.broadcast_matmul(&w.t()?)?)
    }

    /// Logits over the vocabulary followed by `extra` rows `(E, D)` (e.g. PaDT patch
    /// prototypes, spec §6.4): `hidden · [W; extra]ᵀ` → `(…, V + E)`.
    pub fn logits_with_extra(&self, hidden: &Tensor, extra: &Tensor) -> Result<Tensor> {
        let w = self.lm_head.as_ref().unwrap_or(&self.embed_tokens);
        let w = Tensor::cat(&[w, &extra.to_dtype(w.dtype())?], 0)?;
        Ok(hidden.broadcast_matmul(&w.t()?)?)
    }
}
