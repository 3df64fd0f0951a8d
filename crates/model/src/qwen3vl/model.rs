//! `Qwen3Vl`: the whole model (`Qwen3VLForConditionalGeneration`) and the forward API that
//! FocusDrive builds on (spec §4, §6.3–6.4).
//!
//! What it is: token embedding, `<|image_pad|>` scatter of the merged image embeddings,
//! optional overriding of input embeddings at chosen positions (visual-reference tokens are
//! fed that way), MRoPE positions, the decoder with deepstack, final hidden states for every
//! position, and logits through the tied (or separate) head. Every op is differentiable.
//! Batches may mix lengths: they are right-padded to the longest sequence, with per-row
//! positions and a causal + key-padding mask, so that each row's states equal those of its
//! own one-row forward (transformers' forward with an `attention_mask`, right padding).
//! What it is not: the sampling loop (`generate.rs`) or the PaDT prototype head
//! (`padt::FocusModel` extends the head with `logits_with_extra`).
//!
//! Compute dtype: activations run in [`Qwen3Vl::dtype`], the builder's dtype unless
//! [`Qwen3Vl::with_compute_dtype`] sets another. Each parameter is cast to it where it meets
//! an activation (the embedding rows after the lookup, the patch embedding, every linear and
//! norm weight, the head), so f32 trainable variables can run a bf16 forward whose gradients
//! come back to them in f32 (mixed precision with f32 master weights; `ops` module doc).
//!
//! Dimension letters: B batch, L positions, D text width, V vocabulary rows, N image tokens.

use super::attention::AttentionOptions;
use super::cache::RowSpans;
use super::config::Config;
use super::ops::replace_rows;
use super::processor::GridThw;
use super::rope::{get_rope_index, MropePositions, MropeSlice, TextRotary};
use super::text::{Deepstack, KvCache, TextModel};
use super::vision::{VisionModel, VisionOutput};
use crate::error::{ModelError, Result};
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
    /// Token ids, one `Vec` per sample. Lengths may differ: the batch is right-padded to the
    /// longest, L, and the output rows past a sample's own length are padding (meaningless
    /// values). With a cache, a sample may have no new tokens if it has cached ones (a
    /// finished row).
    pub input_ids: &'a [Vec<u32>],
    /// Vision output whose embeddings fill the `<|image_pad|>` positions (row-major over
    /// `(b, pos)`) and whose deepstack features are added after the first decoder layers.
    pub vision: Option<&'a VisionOutput>,
    /// Replacement input embeddings (applied after the image scatter).
    pub overrides: Option<&'a EmbedOverride>,
    /// MRoPE positions per sample, of its new tokens or of its cached + new ones; `None` =
    /// text positions `cache_len_b + rope_delta_b + i` (`cache_len_b` = the row's own length).
    pub positions: Option<&'a [MropePositions]>,
    /// Per-sample rope delta for text positions when `positions` is `None` (decode steps).
    pub rope_deltas: Option<&'a [i64]>,
    /// Cut the autograd graph at the embeddings and after every decoder layer, so that none
    /// of it is kept (a frozen reference policy's forward on trainable weights).
    pub detach: bool,
}

/// The result of a forward call.
#[derive(Debug, Clone)]
pub struct ForwardOutput {
    /// Final post-norm hidden states `(B, L, D)` at every position.
    pub hidden: Tensor,
}

/// The most rows [`Qwen3Vl::decode_logits`] computes with the head as stored (a GRPO group of 16).
const STEP_ROWS: usize = 16;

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

    /// Sets when the vision tower's and the decoder's attention take the memory-bounded path
    /// (default [`AttentionOptions::default`]).
    pub fn set_attention(&mut self, opts: AttentionOptions) {
        self.visual.set_attention(opts);
        self.text.set_attention(opts);
    }

    /// The config.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// Activation (compute) dtype.
    pub fn dtype(&self) -> DType {
        self.dtype
    }

    /// The model computing in `dtype` (f32, bf16 or f16), whatever dtype its weights have:
    /// each weight is cast at its use (module doc), the f32 islands stay f32. The same dtype as
    /// before changes nothing. Errors on a dtype that is not a float of at most 32 bits.
    pub fn with_compute_dtype(mut self, dtype: DType) -> Result<Self> {
        if !matches!(dtype, DType::F32 | DType::BF16 | DType::F16) {
            return Err(ModelError::Dtype { dtype });
        }
        self.dtype = dtype;
        self.visual.set_dtype(dtype);
        Ok(self)
    }

    /// Device.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// A fresh KV cache for this model (in place, grown as needed).
    pub fn new_cache(&self) -> KvCache {
        KvCache::new(self.text.n_layers())
    }

    /// A fresh in-place KV cache holding `capacity` positions per row without reallocating.
    pub(crate) fn new_cache_with_capacity(&self, capacity: usize) -> KvCache {
        KvCache::with_capacity(self.text.n_layers(), capacity)
    }

    /// A fresh KV cache that keeps the autograd graph (see [`KvCache::keeping_graph`]).
    pub(crate) fn new_graph_cache(&self) -> KvCache {
        KvCache::keeping_graph(self.text.n_layers())
    }

    /// The input embedding table `(V, D)` (also the tied head).
    pub fn embed_table(&self) -> &Tensor {
        &self.embed_tokens
    }

    /// Runs the vision tower: `pixel_values` `(N_p, C_in)` f32 → merged embeddings `(N, D)`
    /// and deepstack features, in the compute dtype.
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

    /// Token embeddings `(B·L, D)` of the batch right-padded to `l` (row b has `lens[b]`
    /// tokens), with images scattered and overrides applied; and the image rows.
    fn input_embeds(
        &self,
        input: &ForwardInput<'_>,
        lens: &[usize],
        l: usize,
    ) -> Result<(Tensor, Vec<u32>)> {
        let v = self.cfg.text_config.vocab_size as u32;
        let image_id = self.cfg.image_token_id;
        // Padding embeds as any id but `<|image_pad|>`; its rows are never attended to.
        let pad = u32::from(image_id == 0);
        let mut flat = Vec::with_capacity(lens.len() * l);
        for (b, seq) in input.input_ids.iter().enumerate() {
            if let Some(p) = seq.iter().position(|&t| t >= v) {
                return Err(ModelError::TokenOutsideTable {
                    id: seq[p],
                    row: b,
                    position: p,
                    table: v as usize,
                });
            }
            flat.extend_from_slice(seq);
            flat.extend(std::iter::repeat_n(pad, l - seq.len()));
        }
        let ids = Tensor::from_slice(&flat, flat.len(), &self.device)?;
        // The looked-up rows in the compute dtype (the table keeps its own).
        let mut x = self
            .embed_tokens
            .index_select(&ids, 0)?
            .to_dtype(self.dtype)?;
        let image_rows: Vec<u32> = flat
            .iter()
            .enumerate()
            .filter(|(_, &t)| t == image_id)
            .map(|(i, _)| i as u32)
            .collect();
        if let Some(vis) = input.vision {
            let n = vis.embeds.dim(0)?;
            if n != image_rows.len() {
                return Err(ModelError::ImageFeatures {
                    tokens: image_rows.len(),
                    features: n,
                });
            }
            x = replace_rows(&x, &image_rows, &vis.embeds)?;
        }
        if let Some(ov) = input.overrides {
            let rows: Vec<u32> = ov
                .positions
                .iter()
                .map(|&(b, p)| match lens.get(b) {
                    Some(&n) if p < n => Ok((b * l + p) as u32),
                    _ => Err(ModelError::OverrideOutside {
                        row: b,
                        position: p,
                        lens: lens.to_vec(),
                    }),
                })
                .collect::<Result<_>>()?;
            if ov.rows.dim(0)? != rows.len() {
                return Err(ModelError::OverrideRows {
                    positions: rows.len(),
                    rows: ov.rows.dim(0)?,
                });
            }
            x = replace_rows(&x, &rows, &ov.rows)?;
        }
        Ok((x, image_rows))
    }

    /// Forward over new tokens, appending to `cache` when given. Returns the final hidden
    /// states `(B, L, D)` of every new position (L = the longest sample; see
    /// [`ForwardInput::input_ids`] for padding).
    pub fn forward(
        &self,
        input: &ForwardInput<'_>,
        mut cache: Option<&mut KvCache>,
    ) -> Result<ForwardOutput> {
        let b = input.input_ids.len();
        let lens: Vec<usize> = input.input_ids.iter().map(Vec::len).collect();
        let l = lens.iter().copied().max().unwrap_or(0);
        if l == 0 {
            return Err(ModelError::EmptyBatch);
        }
        // 1. Where each row's tokens go: after its cached positions, in a block of L.
        let spans = match cache.as_deref_mut() {
            Some(c) => c.plan(self.text.n_layers(), &lens, l)?,
            None => {
                if let Some(row) = lens.iter().position(|&n| n == 0) {
                    return Err(ModelError::EmptySequence { row });
                }
                RowSpans::fresh(&lens, l)
            }
        };
        let d = self.cfg.text_config.hidden_size;
        // 2. Embeddings (B·L, D) with images and overrides.
        let (x, image_rows) = self.input_embeds(input, &lens, l)?;
        let x = x.reshape((b, l, d))?;
        // 3. Rope tables (B, L, d) from explicit MRoPE positions or text positions.
        let slices: Vec<MropeSlice<'_>> = match input.positions {
            Some(ps) => {
                if ps.len() != b {
                    return Err(ModelError::PerSample {
                        what: "position sets",
                        given: ps.len(),
                        batch: b,
                    });
                }
                ps.iter()
                    .zip(spans.past.iter().zip(&lens))
                    .enumerate()
                    .map(|(row, (p, (&past, &n)))| {
                        let have = p.axes[0].len();
                        if have != past + n && have != n {
                            return Err(ModelError::PositionCount {
                                row,
                                given: have,
                                new: n,
                                total: past + n,
                            });
                        }
                        Ok(MropeSlice::Axes(&p.axes, have - n, n))
                    })
                    .collect::<Result<_>>()?
            }
            None => (0..b)
                .map(|i| MropeSlice::Uniform {
                    start: spans.past[i] as i64
                        + input
                            .rope_deltas
                            .and_then(|r| r.get(i))
                            .copied()
                            .unwrap_or(0),
                    len: lens[i],
                })
                .collect(),
        };
        let (cos, sin) = self.rotary.cos_sin(&slices, l, self.dtype, &self.device)?;
        // 4. Decoder with deepstack at the image rows.
        let deepstack = input.vision.map(|v| Deepstack {
            rows: &image_rows,
            features: &v.deepstack,
        });
        let hidden = self
            .text
            .forward(&x, (&cos, &sin), &spans, cache, deepstack, input.detach)?;
        Ok(ForwardOutput { hidden })
    }

    /// Logits `(…, V)` = `hidden · Wᵀ` with W the tied embedding table or `lm_head`, in the
    /// dtype of `hidden` (a loss casts them to f32 before its log-softmax, as transformers'
    /// `logits.float()`).
    pub fn logits(&self, hidden: &Tensor) -> Result<Tensor> {
        let w = self.lm_head.as_ref().unwrap_or(&self.embed_tokens);
        Ok(hidden.broadcast_matmul(&w.to_dtype(hidden.dtype())?.t()?)?)
    }

    /// [`Self::logits`] of a decode step's rows, `hidden` `(R, D)`: the same values bit for bit
    /// (tested), faster for a few rows. Up to 16 rows (a GRPO group) they are computed as
    /// `(W · hiddenᵀ)ᵀ`: gemm then streams the `(V, D)` head as it is stored, where
    /// `hidden · Wᵀ` has it copy the whole head into its packed layout first (151 936 × 512
    /// floats, 311 MB, at the mid config) for only R rows of work. Each logit is the same
    /// sequence of multiply-adds over D either way. Measured on the mid head, 1 thread: 47 against
    /// 91 ms at 16 rows, 18 against 21 ms at one; from 64 rows the packed product is the faster.
    pub fn decode_logits(&self, hidden: &Tensor) -> Result<Tensor> {
        let rows = hidden.dims().first().copied().unwrap_or(0);
        if hidden.rank() != 2 || rows > STEP_ROWS {
            return self.logits(hidden);
        }
        let w = self.lm_head.as_ref().unwrap_or(&self.embed_tokens);
        Ok(w.to_dtype(hidden.dtype())?
            .matmul(&hidden.t()?)?
            .t()?
            .contiguous()?)
    }

    /// Logits over the vocabulary followed by `extra` rows `(E, D)` (e.g. PaDT patch
    /// prototypes, spec §6.4): `hidden · [W; extra]ᵀ` → `(…, V + E)`, in the dtype of `hidden`.
    pub fn logits_with_extra(&self, hidden: &Tensor, extra: &Tensor) -> Result<Tensor> {
        let dtype = hidden.dtype();
        let w = self.lm_head.as_ref().unwrap_or(&self.embed_tokens);
        let w = Tensor::cat(&[&w.to_dtype(dtype)?, &extra.to_dtype(dtype)?], 0)?;
        Ok(hidden.broadcast_matmul(&w.t()?)?)
    }
}
