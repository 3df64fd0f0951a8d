//! The Qwen3 text decoder of Qwen3-VL (`Qwen3VLTextModel`, spec §4): pre-norm layers with
//! q/k RMSNorm before the interleaved MRoPE, grouped-query attention, a SwiGLU MLP, deepstack
//! features added at image positions after the first layers, and a KV cache.
//!
//! What it is: `TextModel::forward(embeds, (cos, sin), spans, cache, deepstack)` → final post-norm
//! hidden states, for right-padded batches: row b has `spans.new[b]` real positions of the
//! padded L, after `spans.past[b]` cached ones. The attention mask is transformers' causal
//! mask plus key padding (`create_causal_mask` with an attention mask): query i of row b sees
//! the keys `j ≤ past_b + i` with `j < past_b + new_b`. Masked scores get the most negative
//! finite value of the activation dtype (transformers' `torch.finfo(dtype).min`: `f32::MIN`,
//! or bf16's, which `f32::MIN` would round to −∞), so even a row with nothing to see stays
//! finite.
//! Embedding lookup, image scatter and the tied head live in `model.rs`, the cache in
//! `cache.rs`.
//! Attention runs one of the two paths of `attention.rs`, chosen once per forward from its
//! shape: the full score matrix for small shapes (the golden-tested path) and the memory-bounded
//! blockwise path from [`AttentionOptions::bounded_from`] score elements per head on.
//! What it is not: sliding windows, or a fused (flash) kernel.
//!
//! Dimension letters: B batch, L new positions, S cached + new positions, D width,
//! H query heads, K key/value heads, d head width, R = H / K query heads per key head.

use super::attention::{attend, attend_full, AttentionOptions, KeyMask};
pub use super::cache::KvCache;
use super::cache::RowSpans;
use super::config::TextConfig;
use super::ops::{add_rows, rope_rows, silu, Linear, RmsNorm};
use crate::error::{ModelError, Result};
use candle_core::{Module, Tensor};
use candle_nn::VarBuilder;

/// How the layers of one forward attend, chosen from its shape.
#[derive(Debug, Clone)]
enum Scores {
    /// The full path with its additive mask `(B or 1, 1, 1, L, S)` (`None`: unmasked).
    Full(Option<Tensor>),
    /// The bounded path with its mask description and options (the block size).
    Bounded(KeyMask, AttentionOptions),
}

#[derive(Debug, Clone)]
struct TextAttention {
    q_proj: Linear,
    k_proj: Linear,
    v_proj: Linear,
    o_proj: Linear,
    q_norm: RmsNorm,
    k_norm: RmsNorm,
    heads: usize,
    kv_heads: usize,
    head_dim: usize,
}

impl TextAttention {
    fn new(cfg: &TextConfig, vb: VarBuilder) -> Result<Self> {
        let (d, h, k, hd) = (
            cfg.hidden_size,
            cfg.num_attention_heads,
            cfg.kv_heads(),
            cfg.head_dim(),
        );
        let b = cfg.attention_bias;
        Ok(Self {
            q_proj: Linear::new(d, h * hd, b, vb.pp("q_proj"))?,
            k_proj: Linear::new(d, k * hd, b, vb.pp("k_proj"))?,
            v_proj: Linear::new(d, k * hd, b, vb.pp("v_proj"))?,
            o_proj: Linear::new(h * hd, d, b, vb.pp("o_proj"))?,
            q_norm: RmsNorm::new(hd, cfg.rms_norm_eps, vb.pp("q_norm"))?,
            k_norm: RmsNorm::new(hd, cfg.rms_norm_eps, vb.pp("k_norm"))?,
            heads: h,
            kv_heads: k,
            head_dim: hd,
        })
    }

    /// `x` `(B, L, D)`, cos/sin `(B·L, d)`, `scores` the forward's attention path, `cache`
    /// the cache with this layer's index and the forward's row spans.
    fn forward(
        &self,
        x: &Tensor,
        cos: &Tensor,
        sin: &Tensor,
        scores: &Scores,
        cache: Option<(&mut KvCache, usize, &RowSpans)>,
    ) -> Result<Tensor> {
        let (b, l, _) = x.dims3()?;
        // 1. Projections; q/k RMSNorm over d before rope. (B, L, H, d) → (B, H, L, d).
        let q = self
            .q_proj
            .forward(x)?
            .reshape((b, l, self.heads, self.head_dim))?;
        let k = self
            .k_proj
            .forward(x)?
            .reshape((b, l, self.kv_heads, self.head_dim))?;
        let v = self
            .v_proj
            .forward(x)?
            .reshape((b, l, self.kv_heads, self.head_dim))?;
        // 2. MRoPE (tables already interleaved per slot) on (B·L, H, d) rows, then (B, H, L, d).
        let rope = |t: Tensor, heads: usize| -> candle_core::Result<Tensor> {
            rope_rows(&t.reshape((b * l, heads, self.head_dim))?, cos, sin)?
                .reshape((b, l, heads, self.head_dim))?
                .transpose(1, 2)?
                .contiguous()
        };
        let q = rope(self.q_norm.forward(&q)?, self.heads)?;
        let k = rope(self.k_norm.forward(&k)?, self.kv_heads)?;
        let v = v.transpose(1, 2)?.contiguous()?;
        // 3. Store in the cache; attend to (B, K, S, d).
        let (k, v) = match cache {
            Some((c, layer, spans)) => c.append(layer, &k, &v, spans)?,
            None => (k, v),
        };
        // 4. GQA: query head i = kv·R + r reads kv head ⌊i / R⌋, so the R query heads of a
        //    key head are its rows: q (B, H, L, d) = (B, K, R·L, d), no copy of the keys.
        let rep = self.heads / self.kv_heads;
        let q = q.reshape((b, self.kv_heads, rep * l, self.head_dim))?;
        // 5. Scaled dot product, mask, f32 softmax: (B, K, R·L, d) = (B, H, L, d).
        let scale = (self.head_dim as f64).powf(-0.5);
        let o = match scores {
            Scores::Full(mask) => attend_full(&q, &k, &v, scale, mask.as_ref())?,
            Scores::Bounded(mask, opts) => {
                attend(&q, &k, &v, scale, mask, opts.block_rows(k.dim(2)?))?
            }
        };
        let o = o
            .reshape((b, self.heads, l, self.head_dim))?
            .transpose(1, 2)?
            .reshape((b, l, self.heads * self.head_dim))?;
        Ok(self.o_proj.forward(&o)?)
    }
}

#[derive(Debug, Clone)]
struct TextMlp {
    gate_proj: Linear,
    up_proj: Linear,
    down_proj: Linear,
}

impl TextMlp {
    fn new(cfg: &TextConfig, vb: VarBuilder) -> Result<Self> {
        let (d, i) = (cfg.hidden_size, cfg.intermediate_size);
        Ok(Self {
            gate_proj: Linear::new(d, i, false, vb.pp("gate_proj"))?,
            up_proj: Linear::new(d, i, false, vb.pp("up_proj"))?,
            down_proj: Linear::new(i, d, false, vb.pp("down_proj"))?,
        })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let g = silu(&self.gate_proj.forward(x)?)?;
        Ok(self.down_proj.forward(&(g * self.up_proj.forward(x)?)?)?)
    }
}

#[derive(Debug, Clone)]
struct TextDecoderLayer {
    input_layernorm: RmsNorm,
    post_attention_layernorm: RmsNorm,
    self_attn: TextAttention,
    mlp: TextMlp,
}

impl TextDecoderLayer {
    fn new(cfg: &TextConfig, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            input_layernorm: RmsNorm::new(
                cfg.hidden_size,
                cfg.rms_norm_eps,
                vb.pp("input_layernorm"),
            )?,
            post_attention_layernorm: RmsNorm::new(
                cfg.hidden_size,
                cfg.rms_norm_eps,
                vb.pp("post_attention_layernorm"),
            )?,
            self_attn: TextAttention::new(cfg, vb.pp("self_attn"))?,
            mlp: TextMlp::new(cfg, vb.pp("mlp"))?,
        })
    }
}

/// Deepstack injection for one forward: flat row indices `b·L + pos` of the image tokens and
/// one `(N, D)` feature per early layer.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Deepstack<'a> {
    /// Row indices into the flattened `(B·L, D)` hidden states.
    pub rows: &'a [u32],
    /// Features added after layers 0, 1, … in order.
    pub features: &'a [Tensor],
}

/// The decoder stack and final norm, weights under `model.language_model`.
#[derive(Debug, Clone)]
pub(crate) struct TextModel {
    layers: Vec<TextDecoderLayer>,
    norm: RmsNorm,
    attention: AttentionOptions,
}

impl TextModel {
    /// Loads the layers and the final norm (`vb` at `model.language_model`).
    pub(crate) fn new(cfg: &TextConfig, vb: VarBuilder) -> Result<Self> {
        let layers = (0..cfg.num_hidden_layers)
            .map(|i| TextDecoderLayer::new(cfg, vb.pp(format!("layers.{i}"))))
            .collect::<Result<Vec<_>>>()?;
        let norm = RmsNorm::new(cfg.hidden_size, cfg.rms_norm_eps, vb.pp("norm"))?;
        Ok(Self {
            layers,
            norm,
            attention: AttentionOptions::default(),
        })
    }

    /// Sets when attention takes the memory-bounded path.
    pub(crate) fn set_attention(&mut self, opts: AttentionOptions) {
        self.attention = opts;
    }

    /// Number of layers.
    pub(crate) fn n_layers(&self) -> usize {
        self.layers.len()
    }

    /// Runs the stack on `embeds` `(B, L, D)` with rope tables (cos, sin) `(B, L, d)` for rows laid out
    /// as `spans` (the cache's plan, or [`RowSpans::fresh`] without one). `detach` cuts the
    /// autograd graph after every layer (nothing of it is kept: the frozen-reference forward).
    pub(crate) fn forward(
        &self,
        embeds: &Tensor,
        (cos, sin): (&Tensor, &Tensor),
        spans: &RowSpans,
        mut cache: Option<&mut KvCache>,
        deepstack: Option<Deepstack<'_>>,
        detach: bool,
    ) -> Result<Tensor> {
        let (b, l, d) = embeds.dims3()?;
        // 1. The attention path: the full one with its additive mask (B or 1, 1, 1, L, S) — none
        //    for one new position of equal rows — or the bounded one from the same description.
        let keys = spans.attended();
        let mask = KeyMask::Causal {
            past: spans.past.clone(),
            new: spans.new.clone(),
            width: spans.width,
        };
        let scores = if self.attention.bounded(l, keys) {
            Scores::Bounded(mask, self.attention)
        } else {
            Scores::Full(mask.additive(keys, embeds.dtype(), embeds.device())?)
        };
        let cos = cos.reshape((b * l, ()))?;
        let sin = sin.reshape((b * l, ()))?;
        if let Some(ds) = deepstack {
            if ds.features.len() > self.layers.len() {
                return Err(ModelError::DeepstackLayers {
                    features: ds.features.len(),
                    layers: self.layers.len(),
                });
            }
        }
        // 2. Layers: h = x + attn(norm(x)); x = h + mlp(norm(h)); then deepstack at image rows.
        let mut x = if detach {
            embeds.detach()
        } else {
            embeds.clone()
        };
        for (i, layer) in self.layers.iter().enumerate() {
            let slot = cache.as_deref_mut().map(|c| (c, i, spans));
            let a = layer.self_attn.forward(
                &layer.input_layernorm.forward(&x)?,
                &cos,
                &sin,
                &scores,
                slot,
            )?;
            let h = (x + a)?;
            x = (&h
                + layer
                    .mlp
                    .forward(&layer.post_attention_layernorm.forward(&h)?)?)?;
            if let Some(ds) = deepstack {
                if let Some(f) = ds.features.get(i) {
                    let flat = x.reshape((b * l, d))?;
                    x = add_rows(&flat, ds.rows, f)?.reshape((b, l, d))?;
                }
            }
            if detach {
                x = x.detach();
            }
        }
        if let Some(c) = cache {
            c.commit(spans);
        }
        // 3. Final norm.
        Ok(self.norm.forward(&x)?)
    }
}
