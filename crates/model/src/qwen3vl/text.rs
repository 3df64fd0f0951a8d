//! The Qwen3 text decoder of Qwen3-VL (`Qwen3VLTextModel`, spec §4): pre-norm layers with
//! q/k RMSNorm before the interleaved MRoPE, grouped-query attention, a SwiGLU MLP, deepstack
//! features added at image positions after the first layers, and a KV cache.
//!
//! What it is: `TextModel::forward(embeds, cos, sin, cache, deepstack)` → final post-norm
//! hidden states. Embedding lookup, image scatter and the tied head live in `model.rs`.
//! What it is not: padded batches (all sequences of a batch have the same length and no
//! padding), sliding windows, or flash attention.
//!
//! Dimension letters: B batch, L new positions, S cached + new positions, D width,
//! H query heads, K key/value heads, d head width.

use super::config::TextConfig;
use super::error::{Qwen3VlError, Result};
use super::ops::{add_rows, rope_rows, scaled_softmax_last, silu, softmax_last, Linear, RmsNorm};
use candle_core::{Module, Tensor};
use candle_nn::VarBuilder;

/// Per-layer cached keys and values `(B, K, S, d)`.
#[derive(Debug, Clone, Default)]
pub struct KvCache {
    layers: Vec<Option<(Tensor, Tensor)>>,
}

impl KvCache {
    /// An empty cache for `n_layers` layers.
    pub fn new(n_layers: usize) -> Self {
        Self {
            layers: vec![None; n_layers],
        }
    }

    /// Cached positions S (0 when empty).
    pub fn seq_len(&self) -> usize {
        self.layers
            .first()
            .and_then(|l| l.as_ref())
            .and_then(|(k, _)| k.dim(2).ok())
            .unwrap_or(0)
    }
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

    /// `x` `(B, L, D)`, cos/sin `(B·L, d)`, `cache` this layer's slot.
    fn forward(
        &self,
        x: &Tensor,
        cos: &Tensor,
        sin: &Tensor,
        mask: Option<&Tensor>,
        cache: Option<&mut Option<(Tensor, Tensor)>>,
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
        // 3. Append to the cache: (B, K, S, d).
        let (k, v) = match cache {
            Some(slot) => {
                let kv = match slot.take() {
                    Some((pk, pv)) => (Tensor::cat(&[&pk, &k], 2)?, Tensor::cat(&[&pv, &v], 2)?),
                    None => (k, v),
                };
                *slot = Some(kv.clone());
                kv
            }
            None => (k, v),
        };
        // 4. GQA: query head i reads kv head ⌊i / (H/K)⌋.
        let rep = self.heads / self.kv_heads;
        let s = k.dim(2)?;
        let (k, v) = if rep == 1 {
            (k, v)
        } else {
            let expand = |t: &Tensor| -> candle_core::Result<Tensor> {
                t.unsqueeze(2)?
                    .expand((b, self.kv_heads, rep, s, self.head_dim))?
                    .reshape((b, self.heads, s, self.head_dim))
            };
            (expand(&k)?, expand(&v)?)
        };
        // 5. Scaled dot product, causal mask, f32 softmax.
        let scale = (self.head_dim as f64).powf(-0.5);
        let att = q.matmul(&k.t()?)?; // (B, H, L, S)
        let att = match mask {
            Some(m) => softmax_last(&(att * scale)?.broadcast_add(m)?)?,
            None => scaled_softmax_last(&att, scale)?,
        };
        let o = att.matmul(&v)?; // (B, H, L, d)
        let o = o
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
pub struct Deepstack<'a> {
    /// Row indices into the flattened `(B·L, D)` hidden states.
    pub rows: &'a [u32],
    /// Features added after layers 0, 1, … in order.
    pub features: &'a [Tensor],
}

/// The decoder stack and final norm, weights under `model.language_model`.
#[derive(Debug, Clone)]
pub struct TextModel {
    layers: Vec<TextDecoderLayer>,
    norm: RmsNorm,
}

impl TextModel {
    /// Loads the layers and the final norm (`vb` at `model.language_model`).
    pub fn new(cfg: &TextConfig, vb: VarBuilder) -> Result<Self> {
        let layers = (0..cfg.num_hidden_layers)
            .map(|i| TextDecoderLayer::new(cfg, vb.pp(format!("layers.{i}"))))
            .collect::<Result<Vec<_>>>()?;
        let norm = RmsNorm::new(cfg.hidden_size, cfg.rms_norm_eps, vb.pp("norm"))?;
        Ok(Self { layers, norm })
    }

    /// Number of layers.
    pub fn n_layers(&self) -> usize {
        self.layers.len()
    }

    /// Runs the stack on `embeds` `(B, L, D)` with rope tables `(B, L, d)`.
    pub fn forward(
        &self,
        embeds: &Tensor,
        cos: &Tensor,
        sin: &Tensor,
        mut cache: Option<&mut KvCache>,
        deepstack: Option<Deepstack<'_>>,
    ) -> Result<Tensor> {
        let (b, l, d) = embeds.dims3()?;
        if let Some(c) = cache.as_deref_mut() {
            if c.layers.len() != self.layers.len() {
                c.layers = vec![None; self.layers.len()];
            }
        }
        let past = cache.as_deref().map(|c| c.seq_len()).unwrap_or(0);
        // 1. Causal mask (1, 1, L, past + L), none for a single new position.
        let mask = if l > 1 {
            let s = past + l;
            let m: Vec<f32> = (0..l)
                .flat_map(|i| {
                    (0..s).map(move |j| if j > past + i { f32::NEG_INFINITY } else { 0.0 })
                })
                .collect();
            Some(Tensor::from_vec(m, (1, 1, l, s), embeds.device())?.to_dtype(embeds.dtype())?)
        } else {
            None
        };
        let cos = cos.reshape((b * l, ()))?;
        let sin = sin.reshape((b * l, ()))?;
        if let Some(ds) = deepstack {
            if ds.features.len() > self.layers.len() {
                return Err(Qwen3VlError::Input(format!(
                    "{} deepstack features for {} decoder layers",
                    ds.features.len(),
                    self.layers.len()
                )));
            }
        }
        // 2. Layers: h = x + attn(norm(x)); x = h + mlp(norm(h)); then deepstack at image rows.
        let mut x = embeds.clone();
        for (i, layer) in self.layers.iter().enumerate() {
            let slot = cache.as_deref_mut().map(|c| &mut c.layers[i]);
            let a = layer.self_attn.forward(
                &layer.input_layernorm.forward(&x)?,
                &cos,
                &sin,
                mask.as_ref(),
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
        }
        // 3. Final norm.
        Ok(self.norm.forward(&x)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    #[test]
    fn empty_cache_has_no_positions() {
        let c = KvCache::new(3);
        assert_eq!(c.seq_len(), 0);
        let t = Tensor::zeros((1, 2, 5, 4), DType::F32, &Device::Cpu).unwrap();
        let c = KvCache {
            layers: vec![Some((t.clone(), t))],
        };
        assert_eq!(c.seq_len(), 5);
    }
}
