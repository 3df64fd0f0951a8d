//! The Qwen3-VL vision tower (`Qwen3VLVisionModel`, spec §3): linear patch embedding,
//! the learned position table resampled by `fast_pos_embed_interpolate`, 2-D rope, full
//! attention within each image, the final merger and the deepstack mergers.
//!
//! What it is: `VisionModel::forward(pixel_values, grids)` → merged image embeddings and one
//! deepstack feature per configured block, all in merged-token (row-major) order.
//! Attention within an image takes the memory-bounded path of `attention.rs` from
//! [`AttentionOptions::bounded_from`] score elements per head on (a real frame's ~8 160 patches).
//! What it is not: windowed attention (Qwen2.5-VL) or video timestamps.
//!
//! Dimension letters: N_p patches (all images packed), N merged tokens (N_p / 4),
//! C_in = 3·T·P·P pixel columns, D_v vision width, H_v heads, d head width, D text width.

use super::attention::{attend, attend_full, AttentionOptions, KeyMask};
use super::config::{Config, VisionConfig};
use super::ops::{rope_rows, Gelu, LayerNorm, Linear};
use super::processor::GridThw;
use super::rope::vision_cos_sin;
use crate::error::{ModelError, Result};
use candle_core::{DType, Module, Tensor};
use candle_nn::{Init, VarBuilder};

/// Output of the vision tower.
#[derive(Debug, Clone)]
pub struct VisionOutput {
    /// Final merger output `(N, D)`: the image embeddings scattered into `<|image_pad|>`.
    pub embeds: Tensor,
    /// Deepstack features `(N, D)`, one per `deepstack_visual_indexes` entry, in that order.
    pub deepstack: Vec<Tensor>,
    /// The grids the embeddings came from (one per image, in order).
    pub grids: Vec<GridThw>,
}

#[derive(Debug, Clone)]
struct VisionAttention {
    qkv: Linear,
    proj: Linear,
    heads: usize,
    head_dim: usize,
}

impl VisionAttention {
    fn new(cfg: &VisionConfig, vb: VarBuilder) -> Result<Self> {
        let d = cfg.hidden_size;
        Ok(Self {
            qkv: Linear::new(d, 3 * d, true, vb.pp("qkv"))?,
            proj: Linear::new(d, d, true, vb.pp("proj"))?,
            heads: cfg.num_heads,
            head_dim: d / cfg.num_heads,
        })
    }

    /// `x` `(N_p, D_v)`, cos/sin `(N_p, d)` f32, `segments` = patch count per image frame.
    fn forward(
        &self,
        x: &Tensor,
        cos: &Tensor,
        sin: &Tensor,
        segments: &[usize],
        opts: &AttentionOptions,
    ) -> Result<Tensor> {
        let (n, _) = x.dims2()?;
        // 1. qkv → (N_p, 3, H_v, d); q/k/v (N_p, H_v, d), head-major within each third.
        let qkv = self
            .qkv
            .forward(x)?
            .reshape((n, 3, self.heads, self.head_dim))?;
        let dtype = x.dtype();
        let q = qkv.narrow(1, 0, 1)?.squeeze(1)?;
        let k = qkv.narrow(1, 1, 1)?.squeeze(1)?;
        let v = qkv.narrow(1, 2, 1)?.squeeze(1)?;
        // 2. Rotate q and k in f32, then back to the activation dtype.
        let q = rope_rows(&q.to_dtype(DType::F32)?, cos, sin)?.to_dtype(dtype)?;
        let k = rope_rows(&k.to_dtype(DType::F32)?, cos, sin)?.to_dtype(dtype)?;
        // 3. (H_v, N_p, d) and full attention inside each image segment.
        let q = q.transpose(0, 1)?.contiguous()?;
        let k = k.transpose(0, 1)?.contiguous()?;
        let v = v.transpose(0, 1)?.contiguous()?;
        let scale = (self.head_dim as f64).powf(-0.5);
        let mut outs = Vec::with_capacity(segments.len());
        let mut start = 0;
        for &len in segments {
            let qs = q.narrow(1, start, len)?;
            let ks = k.narrow(1, start, len)?;
            let vs = v.narrow(1, start, len)?;
            outs.push(if opts.bounded(len, len) {
                attend(&qs, &ks, &vs, scale, &KeyMask::Full, opts.block_rows(len))?
            } else {
                attend_full(&qs, &ks, &vs, scale, None)?
            });
            start += len;
        }
        let o = Tensor::cat(&outs, 1)?; // (H_v, N_p, d)
        let o = o
            .transpose(0, 1)?
            .reshape((n, self.heads * self.head_dim))?;
        Ok(self.proj.forward(&o)?)
    }
}

#[derive(Debug, Clone)]
struct VisionMlp {
    fc1: Linear,
    fc2: Linear,
    act: Gelu,
}

impl VisionMlp {
    fn new(cfg: &VisionConfig, vb: VarBuilder) -> Result<Self> {
        let act = if cfg.hidden_act == "gelu" {
            Gelu::Erf
        } else {
            Gelu::Tanh
        };
        Ok(Self {
            fc1: Linear::new(
                cfg.hidden_size,
                cfg.intermediate_size,
                true,
                vb.pp("linear_fc1"),
            )?,
            fc2: Linear::new(
                cfg.intermediate_size,
                cfg.hidden_size,
                true,
                vb.pp("linear_fc2"),
            )?,
            act,
        })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(self.fc2.forward(&self.act.apply(&self.fc1.forward(x)?)?)?)
    }
}

#[derive(Debug, Clone)]
struct VisionBlock {
    norm1: LayerNorm,
    norm2: LayerNorm,
    attn: VisionAttention,
    mlp: VisionMlp,
}

impl VisionBlock {
    fn new(cfg: &VisionConfig, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            norm1: LayerNorm::new(cfg.hidden_size, 1e-6, vb.pp("norm1"))?,
            norm2: LayerNorm::new(cfg.hidden_size, 1e-6, vb.pp("norm2"))?,
            attn: VisionAttention::new(cfg, vb.pp("attn"))?,
            mlp: VisionMlp::new(cfg, vb.pp("mlp"))?,
        })
    }

    fn forward(
        &self,
        x: &Tensor,
        cos: &Tensor,
        sin: &Tensor,
        segments: &[usize],
        opts: &AttentionOptions,
    ) -> Result<Tensor> {
        let h = (x + self
            .attn
            .forward(&self.norm1.forward(x)?, cos, sin, segments, opts)?)?;
        Ok((&h + self.mlp.forward(&self.norm2.forward(&h)?)?)?)
    }
}

/// `Qwen3VLVisionPatchMerger`: 2×2 blocks of D_v → D. `postshuffle` (deepstack) normalises
/// the concatenated 4·D_v vector; the final merger normalises each patch first.
#[derive(Debug, Clone)]
struct PatchMerger {
    norm: LayerNorm,
    fc1: Linear,
    fc2: Linear,
    merged_dim: usize,
    postshuffle: bool,
}

impl PatchMerger {
    fn new(cfg: &VisionConfig, postshuffle: bool, vb: VarBuilder) -> Result<Self> {
        let merged_dim = cfg.hidden_size * cfg.spatial_merge_size * cfg.spatial_merge_size;
        let norm_dim = if postshuffle {
            merged_dim
        } else {
            cfg.hidden_size
        };
        Ok(Self {
            norm: LayerNorm::new(norm_dim, 1e-6, vb.pp("norm"))?,
            fc1: Linear::new(merged_dim, merged_dim, true, vb.pp("linear_fc1"))?,
            fc2: Linear::new(merged_dim, cfg.out_hidden_size, true, vb.pp("linear_fc2"))?,
            merged_dim,
            postshuffle,
        })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let x = if self.postshuffle {
            self.norm.forward(&x.reshape(((), self.merged_dim))?)?
        } else {
            self.norm.forward(x)?.reshape(((), self.merged_dim))?
        };
        Ok(self
            .fc2
            .forward(&Gelu::Erf.apply(&self.fc1.forward(&x)?)?)?)
    }
}

/// The vision tower, weights under `model.visual`.
#[derive(Debug, Clone)]
pub(crate) struct VisionModel {
    patch_weight: Tensor,
    patch_bias: Tensor,
    pos_embed: Tensor,
    blocks: Vec<VisionBlock>,
    merger: PatchMerger,
    deepstack_mergers: Vec<PatchMerger>,
    deepstack_indexes: Vec<usize>,
    /// The compute dtype the patch embedding casts to (the builder's unless set).
    dtype: DType,
    side: usize,
    merge: usize,
    head_dim: usize,
    rope_theta: f64,
    in_dim: usize,
    attention: AttentionOptions,
}

impl VisionModel {
    /// Loads the tower; `vb` points at `model.visual`.
    pub(crate) fn new(cfg: &Config, vb: VarBuilder) -> Result<Self> {
        let v = &cfg.vision_config;
        let (d, p, t) = (v.hidden_size, v.patch_size, v.temporal_patch_size);
        let in_dim = v.in_channels * t * p * p;
        let std = Init::Randn {
            mean: 0.0,
            stdev: 0.02,
        };
        // Conv3d with kernel = stride = (T, P, P) is a linear map on the flattened patch.
        let patch_weight = vb
            .pp("patch_embed.proj")
            .get_with_hints((d, v.in_channels, t, p, p), "weight", std)?
            .reshape((d, in_dim))?;
        let patch_bias = vb
            .pp("patch_embed.proj")
            .get_with_hints(d, "bias", Init::Const(0.0))?;
        let pos_embed =
            vb.pp("pos_embed")
                .get_with_hints((v.num_position_embeddings, d), "weight", std)?;
        let blocks = (0..v.depth)
            .map(|i| VisionBlock::new(v, vb.pp(format!("blocks.{i}"))))
            .collect::<Result<Vec<_>>>()?;
        let merger = PatchMerger::new(v, false, vb.pp("merger"))?;
        let deepstack_mergers = (0..v.deepstack_visual_indexes.len())
            .map(|i| PatchMerger::new(v, true, vb.pp(format!("deepstack_merger_list.{i}"))))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            patch_weight,
            patch_bias,
            pos_embed,
            blocks,
            merger,
            deepstack_mergers,
            deepstack_indexes: v.deepstack_visual_indexes.clone(),
            dtype: vb.dtype(),
            side: (v.num_position_embeddings as f64).sqrt() as usize,
            merge: v.spatial_merge_size,
            head_dim: d / v.num_heads,
            rope_theta: cfg.vision_rope_theta(),
            in_dim,
            attention: AttentionOptions::default(),
        })
    }

    /// Sets the compute dtype (`Qwen3Vl::with_compute_dtype`).
    pub(crate) fn set_dtype(&mut self, dtype: DType) {
        self.dtype = dtype;
    }

    /// Sets when attention takes the memory-bounded path.
    pub(crate) fn set_attention(&mut self, opts: AttentionOptions) {
        self.attention = opts;
    }

    /// Bilinear (align_corners = True) resampling of the square position table to each grid,
    /// in merge-block order: `(N_p, D_v)`.
    ///
    /// Reproduced detail: the source coordinate is `i·(S−1)/(n−1)` in f32 (transformers 5.x's
    /// closed form of `linspace`), taps clamp at the border, and the four weighted rows are summed
    /// in the order (h0,w0), (h0,w1), (h1,w0), (h1,w1).
    fn pos_embeds(&self, grids: &[GridThw]) -> Result<Tensor> {
        let s = self.side;
        let m = self.merge;
        let axis = |i: usize, n: usize| -> ([u32; 2], [f32; 2]) {
            let src = i as f32 * (s - 1) as f32 / (n.max(2) - 1) as f32;
            let f = src.floor();
            let lo = (f as usize).min(s - 1);
            let hi = (f as usize + 1).min(s - 1);
            let d = src - f;
            (
                [lo as u32, hi as u32],
                [(1.0 - d).max(0.0), (1.0 - (1.0 - d).abs()).max(0.0)],
            )
        };
        let mut idx = Vec::new();
        let mut wts = Vec::new();
        for g in grids {
            for _ in 0..g.t {
                for bh in 0..g.h / m {
                    for bw in 0..g.w / m {
                        for ih in 0..m {
                            for iw in 0..m {
                                let (ht, hw) = axis(bh * m + ih, g.h);
                                let (wt, ww) = axis(bw * m + iw, g.w);
                                for a in 0..2 {
                                    for b in 0..2 {
                                        idx.push(ht[a] * s as u32 + wt[b]);
                                        wts.push(hw[a] * ww[b]);
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        let n = idx.len() / 4;
        let dev = self.pos_embed.device();
        let idx = Tensor::from_vec(idx, n * 4, dev)?;
        let wts = Tensor::from_vec(wts, (n, 4, 1), dev)?;
        let rows = self.pos_embed.index_select(&idx, 0)?.to_dtype(DType::F32)?;
        let d = rows.dim(1)?;
        Ok(rows.reshape((n, 4, d))?.broadcast_mul(&wts)?.sum(1)?)
    }

    /// `pixel_values` `(N_p, C_in)` for `grids` (packed in order) → embeddings and deepstack.
    pub(crate) fn forward(&self, pixel_values: &Tensor, grids: &[GridThw]) -> Result<VisionOutput> {
        let (n, cols) = pixel_values.dims2()?;
        let expected: usize = grids.iter().map(|g| g.patches()).sum();
        if cols != self.in_dim || n != expected {
            return Err(ModelError::PixelValuesShape {
                found: [n, cols],
                expected: [expected, self.in_dim],
                grids: grids.to_vec(),
            });
        }
        if let Some(g) = grids
            .iter()
            .find(|g| g.h % self.merge != 0 || g.w % self.merge != 0)
        {
            return Err(ModelError::GridNotMergeable {
                grid: *g,
                merge: self.merge,
            });
        }
        let dtype = self.dtype;
        // 1. Patch embedding (N_p, D_v) in the compute dtype plus the resampled absolute
        //    position table (resampled in f32, then cast).
        let x = pixel_values
            .to_dtype(dtype)?
            .matmul(&self.patch_weight.to_dtype(dtype)?.t()?)?
            .broadcast_add(&self.patch_bias.to_dtype(dtype)?)?;
        let x = (x + self.pos_embeds(grids)?.to_dtype(dtype)?)?;
        // 2. Rope tables (N_p, d) in f32; attention segments = one per image frame.
        let (cos, sin) = vision_cos_sin(
            grids,
            self.merge,
            self.head_dim,
            self.rope_theta,
            x.device(),
        )?;
        let segments: Vec<usize> = grids
            .iter()
            .flat_map(|g| std::iter::repeat_n(g.h * g.w, g.t))
            .collect();
        // 3. Blocks, tapping deepstack features.
        let mut x = x;
        let mut deepstack = Vec::with_capacity(self.deepstack_mergers.len());
        for (i, block) in self.blocks.iter().enumerate() {
            x = block.forward(&x, &cos, &sin, &segments, &self.attention)?;
            if let Some(j) = self.deepstack_indexes.iter().position(|&k| k == i) {
                deepstack.push(self.deepstack_mergers[j].forward(&x)?);
            }
        }
        // 4. Final merger (N, D).
        let embeds = self.merger.forward(&x)?;
        Ok(VisionOutput {
            embeds,
            deepstack,
            grids: grids.to_vec(),
        })
    }
}
