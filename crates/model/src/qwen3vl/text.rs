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
//! What it is not: sliding windows, or flash attention.
//!
//! Dimension letters: B batch, L new positions, S cached + new positions, D width,
//! H query heads, K key/value heads, d head width, R = H / K query heads per key head.

pub use super::cache::KvCache;
use super::cache::RowSpans;
use super::config::TextConfig;
use super::error::{Qwen3VlError, Result};
use super::ops::{add_rows, rope_rows, scaled_softmax_last, silu, softmax_last, Linear, RmsNorm};
use candle_core::{DType, Device, Module, Tensor};
use candle_nn::VarBuilder;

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

    /// `x` `(B, L, D)`, cos/sin `(B·L, d)`, `mask` `(B or 1, 1, 1, L, S)` additive, `cache`
    /// the cache with this layer's index and the forward's row spans.
    fn forward(
        &self,
        x: &Tensor,
        cos: &Tensor,
        sin: &Tensor,
        mask: Option<&Tensor>,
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
        let s = k.dim(2)?;
        // 4. GQA: query head i = kv·R + r reads kv head ⌊i / R⌋, so the R query heads of a
        //    key head are its rows: q (B, H, L, d) = (B, K, R·L, d), no copy of the keys.
        let rep = self.heads / self.kv_heads;
        let q = q.reshape((b, self.kv_heads, rep * l, self.head_dim))?;
        // 5. Scaled dot product, mask, f32 softmax.
        let scale = (self.head_dim as f64).powf(-0.5);
        let att = q.matmul(&k.t()?)?; // (B, K, R·L, S)
        let att = match mask {
            Some(m) => softmax_last(
                &(att * scale)?
                    .reshape((b, self.kv_heads, rep, l, s))?
                    .broadcast_add(m)?,
            )?
            .reshape((b, self.kv_heads, rep * l, s))?,
            None => scaled_softmax_last(&att, scale)?,
        };
        let o = att.matmul(&v)?; // (B, K, R·L, d) = (B, H, L, d)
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
        // 1. Additive mask (B or 1, 1, 1, L, S); none for one new position of equal rows.
        let mask = attention_mask(spans, embeds.dtype(), embeds.device())?;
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

/// The additive attention mask of a forward laid out as `spans`: 0 where query i of row b may
/// see key j (`j ≤ past_b + i` and `j < past_b + new_b`), [`finfo_min`] of `dtype` elsewhere.
/// Shape `(1, 1, 1, L, S)` when all rows are alike, else `(B, 1, 1, L, S)`; `None` for a single
/// new position of alike rows (every cached key is visible).
fn attention_mask(spans: &RowSpans, dtype: DType, device: &Device) -> Result<Option<Tensor>> {
    let (l, s) = (spans.width, spans.attended());
    let uniform = spans.is_uniform();
    if uniform && l == 1 {
        return Ok(None);
    }
    let rows = if uniform { 1 } else { spans.past.len() };
    let min = finfo_min(dtype);
    let mut m = vec![0f32; rows * l * s];
    for (row, block) in m.chunks_mut(l * s).enumerate() {
        let (past, new) = (spans.past[row], spans.new[row]);
        for (i, line) in block.chunks_mut(s).enumerate() {
            for (j, v) in line.iter_mut().enumerate() {
                if j > past + i || j >= past + new {
                    *v = min;
                }
            }
        }
    }
    Ok(Some(
        Tensor::from_vec(m, (rows, 1, 1, l, s), device)?.to_dtype(dtype)?,
    ))
}

/// `torch.finfo(dtype).min` as an f32 that converts to `dtype` exactly: bf16's
/// `−(2 − 2⁻⁷)·2¹²⁷` and f16's −65504 (`f32::MIN` itself rounds to −∞ in both), `f32::MIN`
/// for f32 (and f64, whose masks transformers would fill with f64's own minimum).
fn finfo_min(dtype: DType) -> f32 {
    match dtype {
        DType::BF16 => f32::from_bits(0xFF7F_0000),
        DType::F16 => -65504.0,
        _ => f32::MIN,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mask_is_causal_plus_key_padding() {
        // Row 0: 2 cached + 2 new; row 1: 1 cached + 1 new (one pad).
        let spans = RowSpans {
            past: vec![2, 1],
            new: vec![2, 1],
            width: 2,
        };
        let m = attention_mask(&spans, DType::F32, &Device::Cpu)
            .unwrap()
            .unwrap();
        assert_eq!(m.dims(), &[2, 1, 1, 2, 4]);
        let seen: Vec<Vec<bool>> = m
            .flatten_to(2)
            .unwrap()
            .reshape((4, 4))
            .unwrap()
            .to_vec2::<f32>()
            .unwrap()
            .iter()
            .map(|r| r.iter().map(|&v| v == 0.0).collect())
            .collect();
        let (t, f) = (true, false);
        assert_eq!(seen[0], [t, t, t, f]);
        assert_eq!(seen[1], [t, t, t, t]);
        assert_eq!(seen[2], [t, t, f, f]);
        assert_eq!(
            seen[3],
            [t, t, f, f],
            "the pad query sees its row's keys only"
        );
        let decode = RowSpans {
            past: vec![5, 5],
            new: vec![1, 1],
            width: 1,
        };
        assert!(attention_mask(&decode, DType::F32, &Device::Cpu)
            .unwrap()
            .is_none());
    }

    #[test]
    fn the_mask_is_finite_in_every_float_dtype() {
        let spans = RowSpans {
            past: vec![0],
            new: vec![3],
            width: 3,
        };
        for (dtype, want) in [
            (DType::F32, f32::MIN),
            (DType::BF16, -(2.0 - 2f32.powi(-7)) * 2f32.powi(127)),
            (DType::F16, -65504.0),
        ] {
            let m = attention_mask(&spans, dtype, &Device::Cpu)
                .unwrap()
                .unwrap()
                .to_dtype(DType::F32)
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap();
            let lowest = m.iter().copied().fold(0f32, f32::min);
            assert_eq!(lowest, want, "{dtype:?}");
            assert!(m.iter().all(|v| v.is_finite()), "{dtype:?}: {m:?}");
        }
    }
}
