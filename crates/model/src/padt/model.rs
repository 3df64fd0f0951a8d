//! `FocusModel`: Qwen3-VL with PaDT reference tokens as input and output (spec §6.3–6.4,
//! paper eq. reference-decoding).
//!
//! What it is: reference ids `V + k` embedded as the sample's own prototype `P_b[k]` (or, for
//! the learned-id control, a table row) through [`EmbedOverride`]; the extended head
//! `[W_text h ; P h]` with other images' columns at −inf; the raw scores `P h`. Batches may
//! mix lengths (right padding, as [`Qwen3Vl::forward`]), each sample with its own image.
//! What it is not: the loss (`loss.rs`) or the decoding loop (`decode.rs`).

use super::projector::VisualProjector;
use super::PadtConfig;
use crate::error::{ModelError, Result};
use crate::qwen3vl::{EmbedOverride, ForwardInput, KvCache, MropePositions, Qwen3Vl, VisionOutput};
use candle_core::{DType, Tensor};
use candle_nn::{Init, VarBuilder};
use std::ops::Range;

/// One forward call of [`FocusModel::forward`].
#[derive(Debug, Clone, Default)]
pub struct FocusInput<'a> {
    /// Token ids (local: `V + k` is cell k of the sample's own image), one `Vec` per sample;
    /// lengths may differ (right-padded as [`ForwardInput::input_ids`]).
    pub input_ids: &'a [Vec<u32>],
    /// Vision output (prefill): fills the `<|image_pad|>` positions and gives the prototypes.
    pub vision: Option<&'a VisionOutput>,
    /// Per sample, the rows of `vision.embeds` that belong to its image (one image per
    /// sample); needed with `vision` when the model has references.
    pub images: &'a [Range<usize>],
    /// Per-sample prototypes `(N_b, D)` from an earlier prefill, for calls without `vision`
    /// (decode steps; PaDT's cached `past_image_embeds`).
    pub prototypes: Option<&'a [Tensor]>,
    /// MRoPE positions per sample (as [`ForwardInput::positions`]).
    pub positions: Option<&'a [MropePositions]>,
    /// Per-sample rope delta for text positions (as [`ForwardInput::rope_deltas`]).
    pub rope_deltas: Option<&'a [i64]>,
    /// Keep no autograd graph (as [`ForwardInput::detach`]).
    pub detach: bool,
}

/// The result of [`FocusModel::forward`].
#[derive(Debug, Clone)]
pub struct FocusOutput {
    /// Final post-norm hidden states `(B, L, D)`.
    pub hidden: Tensor,
    /// Each sample's prototypes `(N_b, D)` (empty for the text-only variants).
    pub prototypes: Vec<Tensor>,
}

/// Qwen3-VL + reference projector (+ learned-id table): the FocusDrive VLM.
#[derive(Debug, Clone)]
pub struct FocusModel {
    vlm: Qwen3Vl,
    projector: Option<VisualProjector>,
    id_table: Option<Tensor>,
    cfg: PadtConfig,
}

impl FocusModel {
    /// Wraps `vlm`. `vb` is rooted at the checkpoint root: the projector lives at
    /// `vis_norm.*`, `vis_proj.*` and the learned table (learned-id mode only) at
    /// `vrt_id_embed.weight` `(table_size, D)` (normal(0, 0.02) at init, as the embedding
    /// table). The text-only variants read nothing from `vb`.
    pub fn new(vlm: Qwen3Vl, cfg: &PadtConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate()?;
        let d = vlm.config().text_config.hidden_size;
        let (projector, id_table) = if cfg.has_references() {
            let projector = VisualProjector::new(d, cfg, vb.clone())?;
            let table = if cfg.variant.learned_ids() {
                Some(vb.pp("vrt_id_embed").get_with_hints(
                    (cfg.learned_id_rows, d),
                    "weight",
                    Init::Randn {
                        mean: 0.0,
                        stdev: 0.02,
                    },
                )?)
            } else {
                None
            };
            (Some(projector), table)
        } else {
            (None, None)
        };
        Ok(Self {
            vlm,
            projector,
            id_table,
            cfg: cfg.clone(),
        })
    }

    /// The wrapped Qwen3-VL.
    pub fn vlm(&self) -> &Qwen3Vl {
        &self.vlm
    }

    /// The model computing in `dtype` ([`Qwen3Vl::with_compute_dtype`]): the projector's
    /// parameters are cast at their use as the VLM's are, the learned-id table's rows where
    /// they replace input embeddings.
    pub fn with_compute_dtype(mut self, dtype: DType) -> Result<Self> {
        self.vlm = self.vlm.with_compute_dtype(dtype)?;
        Ok(self)
    }

    /// The reference configuration.
    pub fn config(&self) -> &PadtConfig {
        &self.cfg
    }

    /// V = embedding rows; `<|VRT_k|>` is id `V + k`.
    pub fn vrt_base(&self) -> u32 {
        self.vlm.config().text_config.vocab_size as u32
    }

    fn projector(&self) -> Result<&VisualProjector> {
        self.projector
            .as_ref()
            .ok_or_else(|| ModelError::NoReferences {
                variant: self.cfg.variant,
            })
    }

    /// `P(I)` `(N, D)` from the merged embeddings `vision.embeds` (deepstack not part of P).
    pub fn prototypes(&self, vision: &VisionOutput) -> Result<Tensor> {
        self.projector()?.forward(&vision.embeds)
    }

    /// Each sample's prototypes: from `vision` split by `images`, or the given ones.
    fn sample_prototypes(&self, input: &FocusInput<'_>) -> Result<Vec<Tensor>> {
        let b = input.input_ids.len();
        if !self.cfg.has_references() {
            return Ok(Vec::new());
        }
        let protos = match (input.vision, input.prototypes) {
            (Some(vision), _) => {
                let n = vision.embeds.dim(0)?;
                if input.images.len() != b {
                    return Err(ModelError::PerSample {
                        what: "image row ranges",
                        given: input.images.len(),
                        batch: b,
                    });
                }
                if let Some(r) = input.images.iter().find(|r| r.start > r.end || r.end > n) {
                    return Err(ModelError::ImageRows {
                        rows: r.clone(),
                        embeds: n,
                    });
                }
                let all = self.prototypes(vision)?;
                input
                    .images
                    .iter()
                    .map(|r| Ok(all.narrow(0, r.start, r.end - r.start)?))
                    .collect::<Result<Vec<_>>>()?
            }
            (None, Some(p)) if p.len() == b => p.to_vec(),
            (None, Some(p)) => {
                return Err(ModelError::PerSample {
                    what: "prototype sets",
                    given: p.len(),
                    batch: b,
                })
            }
            (None, None) => Vec::new(),
        };
        Ok(protos)
    }

    /// Input-embedding overrides for the reference ids, and the ids with placeholders.
    fn reference_overrides(
        &self,
        ids: &[Vec<u32>],
        protos: &[Tensor],
    ) -> Result<(Vec<Vec<u32>>, Option<EmbedOverride>)> {
        let v = self.vrt_base();
        let mut positions = Vec::new();
        let mut rows = Vec::new();
        let offsets = offsets(protos)?;
        // Any id other than `<|image_pad|>` works: its embedding is replaced.
        let placeholder = u32::from(self.vlm.config().image_token_id == 0);
        let mut fed = ids.to_vec();
        for (b, seq) in fed.iter_mut().enumerate() {
            for (p, id) in seq.iter_mut().enumerate() {
                if *id < v {
                    continue;
                }
                let k = (*id - v) as usize;
                if !self.cfg.has_references() {
                    return Err(ModelError::ReferenceInTextVariant {
                        id: *id,
                        row: b,
                        position: p,
                        variant: self.cfg.variant,
                        vrt_base: v,
                    });
                }
                let n_b = match protos.get(b) {
                    Some(t) => t.dim(0)?,
                    None => {
                        return Err(ModelError::ReferenceWithoutImage {
                            id: *id,
                            row: b,
                            position: p,
                        })
                    }
                };
                if k >= n_b {
                    return Err(ModelError::ReferenceOutsideImage {
                        cell: k,
                        id: *id,
                        row: b,
                        position: p,
                        cells: n_b,
                    });
                }
                rows.push(match &self.id_table {
                    Some(t) if k >= t.dim(0)? => {
                        return Err(ModelError::ReferenceOutsideIdTable {
                            cell: k,
                            row: b,
                            position: p,
                            table: t.dim(0)?,
                        })
                    }
                    Some(_) => k as u32,
                    None => (offsets[b] + k) as u32,
                });
                positions.push((b, p));
                *id = placeholder;
            }
        }
        if positions.is_empty() {
            return Ok((fed, None));
        }
        let source = match &self.id_table {
            Some(t) => t.clone(),
            None => Tensor::cat(protos, 0)?,
        };
        let idx = Tensor::from_slice(&rows, rows.len(), source.device())?;
        let rows = source.index_select(&idx, 0)?;
        Ok((fed, Some(EmbedOverride { positions, rows })))
    }

    /// Teacher-forced / prefill / decode forward of a batch, right-padded when lengths differ
    /// (as [`Qwen3Vl::forward`]). Reference ids embed as the sample's own prototype `P_b[k]`
    /// (learned-id mode: `table[k]`). Returns the final hidden states `(B, L, D)` (rows past a
    /// sample's length are padding) and the prototypes.
    pub fn forward(
        &self,
        input: &FocusInput<'_>,
        cache: Option<&mut KvCache>,
    ) -> Result<FocusOutput> {
        // 1. Prototypes per sample (N_b, D).
        let prototypes = self.sample_prototypes(input)?;
        // 2. Reference ids → placeholder ids + overrides (K, D).
        let (ids, overrides) = self.reference_overrides(input.input_ids, &prototypes)?;
        // 3. The decoder (B, L, D).
        let out = self.vlm.forward(
            &ForwardInput {
                input_ids: &ids,
                vision: input.vision,
                overrides: overrides.as_ref(),
                positions: input.positions,
                rope_deltas: input.rope_deltas,
                detach: input.detach,
            },
            cache,
        )?;
        Ok(FocusOutput {
            hidden: out.hidden,
            prototypes,
        })
    }

    /// The extended head (spec §6.4, paper eq. reference-decoding): `hidden` `(B, L, D)` →
    /// `(B, L, V + N_total)` = `[W_text h ; P h]` over the batch's prototypes at global
    /// columns `V + off_b + k`; sample b's row is −inf on every other image's columns. The
    /// text-only variants return the plain text logits `(B, L, V)` (`protos` must be empty).
    pub fn extended_logits(&self, hidden: &Tensor, protos: &[Tensor]) -> Result<Tensor> {
        if !self.cfg.has_references() || protos.is_empty() {
            if !protos.is_empty() {
                return Err(ModelError::PrototypesWithoutReferences {
                    sets: protos.len(),
                    variant: self.cfg.variant,
                });
            }
            return self.vlm.logits(hidden);
        }
        let (b, _, _) = hidden.dims3()?;
        if protos.len() != b {
            return Err(ModelError::PerSample {
                what: "prototype sets",
                given: protos.len(),
                batch: b,
            });
        }
        let all = Tensor::cat(protos, 0)?;
        // 1. [W h ; P h]                         (B, L, V + N_total)
        let logits = self.vlm.logits_with_extra(hidden, &all)?;
        if b == 1 {
            return Ok(logits);
        }
        // 2. Sample b keeps text and its own columns; the rest is −inf  (B, 1, V + N_total)
        let v = self.vrt_base() as usize;
        let offs = offsets(protos)?;
        let n_total = all.dim(0)?;
        let mut mask = vec![0f32; b * (v + n_total)];
        for (s, row) in mask.chunks_mut(v + n_total).enumerate() {
            let own = offs[s]..offs[s] + protos[s].dim(0)?;
            for (j, m) in row[v..].iter_mut().enumerate() {
                if !own.contains(&j) {
                    *m = f32::NEG_INFINITY;
                }
            }
        }
        let mask = Tensor::from_vec(mask, (b, 1, v + n_total), hidden.device())?
            .to_dtype(logits.dtype())?;
        Ok(logits.broadcast_add(&mask)?)
    }

    /// Scores `z = P(I)·h` `(…, N)` of one sample's hidden rows `(…, D)` against its
    /// prototypes `(N, D)` (the gaze readout input, paper eq. gaze-readout).
    pub fn reference_scores(&self, hidden: &Tensor, protos: &Tensor) -> Result<Tensor> {
        let protos = protos.to_dtype(hidden.dtype())?;
        Ok(hidden.broadcast_matmul(&protos.t()?)?)
    }

    /// Logits `(T, V + N_b)` of one sample's hidden rows `(T, D)` over text and its own
    /// references at local ids (`V + k`); plain text logits without references.
    pub(crate) fn local_logits(&self, hidden: &Tensor, protos: Option<&Tensor>) -> Result<Tensor> {
        match protos {
            Some(p) => self.vlm.logits_with_extra(hidden, p),
            None => self.vlm.logits(hidden),
        }
    }
}

/// Column offsets `off_b = Σ_{j<b} N_j` of each sample's prototypes.
pub(crate) fn offsets(protos: &[Tensor]) -> Result<Vec<usize>> {
    let mut off = 0;
    protos
        .iter()
        .map(|p| {
            let o = off;
            off += p.dim(0)?;
            Ok(o)
        })
        .collect()
}
