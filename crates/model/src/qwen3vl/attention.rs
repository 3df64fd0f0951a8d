//! Scaled dot-product attention of the text decoder and the vision tower: the full path, and a
//! memory-bounded path for long sequences.
//!
//! What it is: [`attend_full`] computes the whole score matrix `(…, R·L, S)` at once and lets
//! autograd keep every intermediate (the path the golden tests pin to transformers).
//! [`attend`] gives the same result in memory bounded by a block of query rows: the forward
//! runs block by block on detached tensors, so only `(…, block, S)` scores exist at a time, and
//! the result is attached to q, k and v through a custom op whose backward recomputes each
//! block's probabilities (FlashAttention-2's recompute backward, Dao 2023, Algorithm 2, written
//! with whole-row softmax instead of its online rescaling): with P = softmax(q·kᵀ·scale + mask),
//! dV = Σ Pᵀ·dO, dP = dO·Vᵀ, dS = P ⊙ (dP − rowsum(dO ⊙ O)), dQ = dS·K·scale,
//! dK = Σ dSᵀ·Q·scale. Nothing of size L×S lives from the forward to the backward: the graph
//! holds q, k, v and the output. Both paths are candle tensor ops only, so they run on every
//! device; [`AttentionOptions`] says when a forward takes the bounded path.
//!
//! Numerics follow transformers' eager attention (`eager_attention_forward`): scores in the
//! query dtype, masked scores at `torch.finfo(dtype).min` (`f32::MIN` in f32) added to the scaled
//! scores, the softmax in f32 and cast back to the query dtype; each block runs exactly the ops
//! the full path runs on its rows (so forward rows agree to the last bits of the matrix
//! products). The backward's softmax part runs in f32 and dK, dV accumulate in f32.
//!
//! What it is not: a fused kernel (candle 0.11 has none outside `candle-flash-attn`, which is
//! not used), online softmax over key blocks (a block holds whole score rows, so memory grows
//! with S, not S²), or dropout.
//!
//! Dimension letters: B batch, K key/value heads, R query heads per key head, L new positions,
//! S keys, d head width; the vision tower calls with `(H_v, N_p, d)` per image (no mask).

use super::ops::{scale_scores, scaled_softmax_last, softmax_last};
use crate::error::{ModelError, Result};
use candle_core::backend::BackendStorage;
use candle_core::{
    CpuStorage, CudaStorage, CustomOp3, DType, Device, Layout, MetalStorage, Shape, Storage,
    Tensor, D,
};
use std::ops::Range;
use std::sync::Mutex;

/// Score elements per head (queries × keys) from which a forward takes the bounded path:
/// 1024 × 1024. Below it a layer's full scores are small (under 4 MiB per head in f32, a few
/// copies kept for autograd) and the full path, the golden-tested one, stays: every test and
/// benchmark shape of the tiny and mid configs is below. At the threshold the bounded path is
/// already cheaper on CPU (one forward + backward at 16 heads of width 128, 2 threads: 338 ms
/// and 132 MiB against 586 ms and 625 MiB); the real configuration (Qwen3-VL-2B on a
/// 1920×1088 frame: ~8 160 patches per image, ~2.8k text tokens) is far above.
pub(crate) const BOUNDED_FROM: usize = 1 << 20;

/// Score elements per head (query rows × keys of one key head's score matrix) in a query block
/// of the bounded path: 512 Ki, 2 MiB per head in f32, so rows per block = `BLOCK_SCORES / S`:
/// 187 at Qwen3-VL-2B's 2.8k-token text shape (16 MiB per score-sized tensor over its 8 key
/// heads, of which a block holds a few at once), 64 at its vision shape (8 160 patches, 32 MiB
/// over 16 heads). Measured on CPU (`benches/attention.rs`, 2 threads, one forward + backward):
/// at the text shape 64–256 rows per block took 2.6–3.1 s and 512 / 1024 rows 4.7 / 5.1 s
/// (the full path: 4.1 s); at the vision shape 64 rows took 15.3 s against 19.5 s for 32 and
/// 21–29 s for 128–1024.
pub(crate) const BLOCK_SCORES: usize = 1 << 19;

/// When and how attention takes the memory-bounded path (defaults: [`BOUNDED_FROM`],
/// [`BLOCK_SCORES`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AttentionOptions {
    /// Score elements per head (queries × keys) from which the bounded path is taken; 0
    /// takes it for every forward of more than one query (tests).
    pub bounded_from: usize,
    /// Score elements per head (query rows × keys) in a query block of the bounded path (at
    /// least one row per block).
    pub block_scores: usize,
}

impl Default for AttentionOptions {
    fn default() -> Self {
        Self {
            bounded_from: BOUNDED_FROM,
            block_scores: BLOCK_SCORES,
        }
    }
}

impl AttentionOptions {
    /// Whether `queries` × `keys` per head takes the bounded path. One query (a KV-cache
    /// decode step) always takes the full path: its scores are one row.
    pub fn bounded(&self, queries: usize, keys: usize) -> bool {
        queries > 1 && queries.saturating_mul(keys) >= self.bounded_from
    }

    /// Query rows per block over `keys` keys: `block_scores / keys`, at least 1.
    pub fn block_rows(&self, keys: usize) -> usize {
        (self.block_scores / keys.max(1)).max(1)
    }
}

/// Which keys each query sees.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum KeyMask {
    /// Every key (vision attention within one image).
    Full,
    /// The text decoder's causal mask plus key padding, for queries `(B, K, R·L, d)`: query
    /// row `r·L + i` of batch row b (every query head r alike) sees the keys
    /// `j ≤ past[b] + i` with `j < past[b] + new[b]` (transformers' `create_causal_mask` with
    /// an attention mask, right padding).
    Causal {
        /// Cached positions of each batch row before the new ones.
        past: Vec<usize>,
        /// Real new positions of each batch row (the rest of the `width` is padding).
        new: Vec<usize>,
        /// New positions L per row (padded).
        width: usize,
    },
}

impl KeyMask {
    /// Whether every row has the same past and a full block (no padding): one mask row then
    /// serves all, and a single new position sees every key.
    fn uniform(past: &[usize], new: &[usize], width: usize) -> bool {
        let p0 = past.first().copied().unwrap_or(0);
        past.iter().all(|&p| p == p0) && new.iter().all(|&n| n == width)
    }

    /// The full path's additive mask over `keys` keys: 0 where a query sees a key,
    /// `dtype`'s finite minimum elsewhere, `(1, 1, 1, L, S)` when all rows are alike, else
    /// `(B, 1, 1, L, S)`, in `dtype`. `None` for [`KeyMask::Full`] and for a single new
    /// position of alike rows (every cached key is visible).
    pub fn additive(&self, keys: usize, dtype: DType, device: &Device) -> Result<Option<Tensor>> {
        let KeyMask::Causal { past, new, width } = self else {
            return Ok(None);
        };
        let (l, s) = (*width, keys);
        let uniform = Self::uniform(past, new, l);
        if uniform && l == 1 {
            return Ok(None);
        }
        let rows = if uniform { 1 } else { past.len() };
        let min = finfo_min(dtype);
        let mut m = vec![0f32; rows * l * s];
        for (row, block) in m.chunks_mut(l * s).enumerate() {
            let (past, new) = (past[row], new[row]);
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

    /// The additive mask `(B or 1, 1, n, S)` of query rows `rows` (of R·L), built on the
    /// device from one visible-key bound per row: key j is visible iff
    /// `j < min(past_b + i + 1, past_b + new_b)`. `None` for [`KeyMask::Full`].
    fn block(
        &self,
        rows: Range<usize>,
        keys: usize,
        dtype: DType,
        device: &Device,
    ) -> candle_core::Result<Option<Tensor>> {
        let KeyMask::Causal { past, new, width } = self else {
            return Ok(None);
        };
        let n = rows.len();
        let batch = if Self::uniform(past, new, *width) {
            1
        } else {
            past.len()
        };
        let bounds: Vec<u32> = (0..batch)
            .flat_map(|b| {
                let (p, m) = (past[b], new[b]);
                rows.clone()
                    .map(move |r| (p + r % width + 1).min(p + m) as u32)
            })
            .collect();
        let bounds = Tensor::from_vec(bounds, (batch, 1, n, 1), device)?;
        let cols = Tensor::arange(0u32, keys as u32, device)?.reshape((1, 1, 1, keys))?;
        // visible (1) → 1·(−min) + min = 0 exactly; hidden (0) → min, the full path's values.
        let min = f64::from(finfo_min(dtype));
        let mask = cols
            .broadcast_lt(&bounds)?
            .to_dtype(DType::F32)?
            .affine(-min, min)?;
        Ok(Some(mask.to_dtype(dtype)?))
    }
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

/// The full path: `softmax(q·kᵀ·scale + mask)·v` with the whole score matrix, every
/// intermediate kept by autograd. q `(…, R·L, d)`, k and v `(…, S, d)`; `mask` the additive
/// mask of [`KeyMask::additive`] `(B or 1, 1, 1, L, S)` for q `(B, K, R·L, d)`, or `None`
/// (unmasked; the CPU f32 softmax then fuses the scaling).
pub fn attend_full(
    q: &Tensor,
    k: &Tensor,
    v: &Tensor,
    scale: f64,
    mask: Option<&Tensor>,
) -> Result<Tensor> {
    let att = q.matmul(&k.t()?)?; // (…, R·L, S)
    let att = match mask {
        Some(m) => {
            let (b, heads, rows, s) = att.dims4()?;
            let l = m.dim(3)?;
            if l == 0 || rows % l != 0 {
                return Err(ModelError::MaskRows { rows, positions: l });
            }
            masked_softmax(&att.reshape((b, heads, rows / l, l, s))?, scale, Some(m))?
                .reshape((b, heads, rows, s))?
        }
        None => masked_softmax(&att, scale, None)?,
    };
    Ok(att.matmul(v)?)
}

/// `softmax(scores·scale + mask)` over the last dimension (`mask` broadcast onto `scores`), or
/// the fused scaled softmax without a mask: the ops both paths run on their scores.
fn masked_softmax(
    scores: &Tensor,
    scale: f64,
    mask: Option<&Tensor>,
) -> candle_core::Result<Tensor> {
    match mask {
        Some(m) => softmax_last(&scale_scores(scores, scale)?.broadcast_add(m)?),
        None => scaled_softmax_last(scores, scale),
    }
}

/// The bounded path: the result of [`attend_full`] (with `mask` as [`KeyMask::additive`] builds
/// it) computed `block_rows` query rows at a time, forward and backward (see the module doc).
/// q `(…, R·L, d)`, k and v `(…, S, d)` with equal leading dimensions; a [`KeyMask::Causal`]
/// mask needs q `(B, K, R·L, d)`. Gradients reach whichever of q, k, v are tracked.
pub fn attend(
    q: &Tensor,
    k: &Tensor,
    v: &Tensor,
    scale: f64,
    mask: &KeyMask,
    block_rows: usize,
) -> Result<Tensor> {
    check(q, k, v, mask, block_rows)?;
    let op = BoundedAttention {
        out: Mutex::new(None),
        scale,
        mask: mask.clone(),
        block: block_rows,
    };
    let out = op.forward(&q.detach(), &k.detach(), &v.detach())?;
    if ![q, k, v].iter().any(|t| t.track_op()) {
        return Ok(out);
    }
    *op.out.lock().map_err(|_| poisoned())? = Some(out);
    Ok(q.apply_op3(k, v, op)?)
}

/// Shape checks of [`attend`], with the shapes seen.
fn check(q: &Tensor, k: &Tensor, v: &Tensor, mask: &KeyMask, block_rows: usize) -> Result<()> {
    let bad = |what: String| {
        Err(ModelError::AttentionShapes {
            problem: what,
            q: q.dims().to_vec(),
            k: k.dims().to_vec(),
            v: v.dims().to_vec(),
        })
    };
    let rank = q.rank();
    if rank < 3 || k.rank() != rank || v.rank() != rank {
        return bad("q, k and v need one rank ≥ 3".into());
    }
    let lead = &q.dims()[..rank - 2];
    if &k.dims()[..rank - 2] != lead || &v.dims()[..rank - 2] != lead {
        return bad("the leading dimensions differ".into());
    }
    let (rows, keys) = (q.dim(rank - 2)?, k.dim(rank - 2)?);
    if k.dim(rank - 1)? != q.dim(rank - 1)? || v.dim(rank - 2)? != keys {
        return bad("k needs q's head width and v k's key count".into());
    }
    if rows == 0 || keys == 0 {
        return bad("attention needs at least one query and one key".into());
    }
    if block_rows == 0 {
        return bad("a block needs at least one query row".into());
    }
    if let KeyMask::Causal { past, new, width } = mask {
        if rank != 4 || past.len() != lead[0] || new.len() != lead[0] {
            return bad(format!(
                "a causal mask of {} past and {} new lengths needs q (B, K, R·L, d) with \
                 B rows",
                past.len(),
                new.len()
            ));
        }
        if *width == 0 || rows % width != 0 {
            return bad(format!(
                "{rows} query rows are not a multiple of the mask's {width} positions"
            ));
        }
        if let Some(b) = (0..past.len()).find(|&b| new[b] > *width || past[b] + new[b] > keys) {
            return bad(format!(
                "row {b} has {} past + {} new positions in a block of {width}, but there are \
                 {keys} keys",
                past[b], new[b]
            ));
        }
    }
    Ok(())
}

fn poisoned() -> candle_core::Error {
    candle_core::Error::Msg("bounded attention: the output slot's lock is poisoned".into())
}

/// The custom op attaching the blockwise result to q, k, v: its device forward copies the
/// precomputed output (taken out of `out`, so the graph does not hold it twice), its backward
/// recomputes block by block.
struct BoundedAttention {
    out: Mutex<Option<Tensor>>,
    scale: f64,
    mask: KeyMask,
    block: usize,
}

impl BoundedAttention {
    /// The probabilities `(…, n, S)` of query rows `rows`: the full path's ops on those rows.
    fn probs(
        &self,
        q: &Tensor,
        kt: &Tensor,
        rows: Range<usize>,
        keys: usize,
    ) -> candle_core::Result<Tensor> {
        let rd = q.rank() - 2;
        let qb = q.narrow(rd, rows.start, rows.len())?.contiguous()?;
        let mask = self.mask.block(rows, keys, q.dtype(), q.device())?;
        masked_softmax(&qb.matmul(kt)?, self.scale, mask.as_ref())
    }

    /// Query blocks of `block` rows, ending at `rows`.
    fn blocks(&self, rows: usize) -> impl Iterator<Item = Range<usize>> + '_ {
        (0..rows)
            .step_by(self.block)
            .map(move |r| r..(r + self.block).min(rows))
    }

    /// The output `(…, R·L, d)` block by block, from detached inputs.
    fn forward(&self, q: &Tensor, k: &Tensor, v: &Tensor) -> candle_core::Result<Tensor> {
        let rd = q.rank() - 2;
        let (rows, keys) = (q.dim(rd)?, k.dim(rd)?);
        let kt = k.t()?;
        let outs = self
            .blocks(rows)
            .map(|r| self.probs(q, &kt, r, keys)?.matmul(v))
            .collect::<candle_core::Result<Vec<_>>>()?;
        Tensor::cat(&outs, rd)
    }

    /// A copy of the precomputed output's storage on the device of `S`, via `pick`.
    fn take_output<S: BackendStorage>(
        &self,
        pick: impl FnOnce(&Storage) -> Option<&S>,
    ) -> candle_core::Result<(S, Shape)> {
        let out = self
            .out
            .lock()
            .map_err(|_| poisoned())?
            .take()
            .ok_or_else(|| {
                candle_core::Error::Msg("bounded attention: the output was already taken".into())
            })?;
        let (storage, layout) = out.storage_and_layout();
        // `out` is a fresh `cat` / `matmul` result: its storage is exactly its elements.
        if !layout.is_contiguous() || layout.start_offset() != 0 {
            candle_core::bail!("bounded attention: the precomputed output is not contiguous");
        }
        match pick(&storage) {
            Some(s) => Ok((s.try_clone(layout)?, layout.shape().clone())),
            None => candle_core::bail!(
                "bounded attention: the output lives on {:?}, not on the inputs' device",
                storage.device().location()
            ),
        }
    }
}

impl CustomOp3 for BoundedAttention {
    fn name(&self) -> &'static str {
        "bounded-attention"
    }

    fn cpu_fwd(
        &self,
        _: &CpuStorage,
        _: &Layout,
        _: &CpuStorage,
        _: &Layout,
        _: &CpuStorage,
        _: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        self.take_output(|s| match s {
            Storage::Cpu(s) => Some(s),
            _ => None,
        })
    }

    fn cuda_fwd(
        &self,
        _: &CudaStorage,
        _: &Layout,
        _: &CudaStorage,
        _: &Layout,
        _: &CudaStorage,
        _: &Layout,
    ) -> candle_core::Result<(CudaStorage, Shape)> {
        self.take_output(|s| match s {
            Storage::Cuda(s) => Some(s),
            _ => None,
        })
    }

    fn metal_fwd(
        &self,
        _: &MetalStorage,
        _: &Layout,
        _: &MetalStorage,
        _: &Layout,
        _: &MetalStorage,
        _: &Layout,
    ) -> candle_core::Result<(MetalStorage, Shape)> {
        self.take_output(|s| match s {
            Storage::Metal(s) => Some(s),
            _ => None,
        })
    }

    fn bwd(
        &self,
        q0: &Tensor,
        k0: &Tensor,
        v0: &Tensor,
        out: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        // Detached, so that no block's intermediates hang on the gradients' graph.
        let (q, k, v) = (q0.detach(), k0.detach(), v0.detach());
        let (o, g) = (out.detach(), grad.detach());
        let (want_q, want_k, want_v) = (q0.track_op(), k0.track_op(), v0.track_op());
        let (dtype, rd) = (q.dtype(), q.rank() - 2);
        let (rows, keys) = (q.dim(rd)?, k.dim(rd)?);
        let (kt, vt) = (k.t()?, v.t()?);
        let add = |acc: Option<Tensor>, t: Tensor| -> candle_core::Result<Option<Tensor>> {
            let t = t.to_dtype(DType::F32)?;
            Ok(Some(match acc {
                Some(a) => (a + t)?,
                None => t,
            }))
        };
        let (mut dq, mut dk, mut dv) = (Vec::new(), None, None);
        for r in self.blocks(rows) {
            let (r0, n) = (r.start, r.len());
            let p = self.probs(&q, &kt, r, keys)?; // (…, n, S)
            let gb = g.narrow(rd, r0, n)?.contiguous()?;
            if want_v {
                dv = add(dv, p.t()?.matmul(&gb)?)?;
            }
            if !(want_q || want_k) {
                continue;
            }
            // dS = P ⊙ (dP − rowsum(dO ⊙ O)) in f32, then the scores' gradient in `dtype`.
            let dp = gb.matmul(&vt)?.to_dtype(DType::F32)?;
            let ob = o.narrow(rd, r0, n)?.to_dtype(DType::F32)?;
            let delta = (gb.to_dtype(DType::F32)? * ob)?.sum_keepdim(D::Minus1)?;
            let ds = (p.to_dtype(DType::F32)? * dp.broadcast_sub(&delta)?)?;
            let ds = (ds.to_dtype(dtype)? * self.scale)?;
            if want_q {
                dq.push(ds.matmul(&k)?);
            }
            if want_k {
                let qb = q.narrow(rd, r0, n)?.contiguous()?;
                dk = add(dk, ds.t()?.matmul(&qb)?)?;
            }
        }
        let dq = if want_q {
            Some(Tensor::cat(&dq, rd)?)
        } else {
            None
        };
        let cast = |t: Option<Tensor>| t.map(|t| t.to_dtype(dtype)).transpose();
        Ok((dq, cast(dk)?, cast(dv)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_masks_are_finite_in_every_float_dtype() {
        let mask = KeyMask::Causal {
            past: vec![0],
            new: vec![3],
            width: 3,
        };
        let values = |t: Tensor| -> Vec<f32> {
            t.to_dtype(DType::F32)
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap()
        };
        for (dtype, want) in [
            (DType::F32, f32::MIN),
            (DType::BF16, -(2.0 - 2f32.powi(-7)) * 2f32.powi(127)),
            (DType::F16, -65504.0),
        ] {
            let full = values(mask.additive(3, dtype, &Device::Cpu).unwrap().unwrap());
            let block = values(mask.block(0..3, 3, dtype, &Device::Cpu).unwrap().unwrap());
            for m in [full, block] {
                let lowest = m.iter().copied().fold(0f32, f32::min);
                assert_eq!(lowest, want, "{dtype:?}");
                assert!(m.iter().all(|v| v.is_finite()), "{dtype:?}: {m:?}");
            }
        }
    }

    #[test]
    fn the_mask_is_causal_plus_key_padding() {
        // Row 0: 2 cached + 2 new; row 1: 1 cached + 1 new (one pad).
        let mask = KeyMask::Causal {
            past: vec![2, 1],
            new: vec![2, 1],
            width: 2,
        };
        let m = mask.additive(4, DType::F32, &Device::Cpu).unwrap().unwrap();
        assert_eq!(m.dims(), &[2, 1, 1, 2, 4]);
        let seen = |m: &Tensor| -> Vec<Vec<bool>> {
            m.flatten_to(2)
                .unwrap()
                .reshape((4, 4))
                .unwrap()
                .to_vec2::<f32>()
                .unwrap()
                .iter()
                .map(|r| r.iter().map(|&v| v == 0.0).collect())
                .collect()
        };
        let full = seen(&m);
        let (t, f) = (true, false);
        assert_eq!(full[0], [t, t, t, f]);
        assert_eq!(full[1], [t, t, t, t]);
        assert_eq!(full[2], [t, t, f, f]);
        assert_eq!(
            full[3],
            [t, t, f, f],
            "the pad query sees its row's keys only"
        );
        // The bounded path's block masks, one query row at a time, hold the same values.
        for i in 0..2 {
            let b = mask
                .block(i..i + 1, 4, DType::F32, &Device::Cpu)
                .unwrap()
                .unwrap();
            let want = m.narrow(3, i, 1).unwrap().squeeze(1).unwrap();
            let diff: Vec<f32> = (b - want)
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1()
                .unwrap();
            assert!(diff.iter().all(|&d| d == 0.0), "row {i}: {diff:?}");
        }
        let decode = KeyMask::Causal {
            past: vec![5, 5],
            new: vec![1, 1],
            width: 1,
        };
        assert!(decode
            .additive(6, DType::F32, &Device::Cpu)
            .unwrap()
            .is_none());
    }

    #[test]
    fn the_threshold_keeps_decode_steps_and_small_shapes_on_the_full_path() {
        let o = AttentionOptions::default();
        assert!(!o.bounded(1, 1 << 30), "a decode step");
        assert!(!o.bounded(1000, 1000));
        assert!(o.bounded(1024, 1024));
        assert!(o.bounded(2800, 2800));
        assert_eq!(o.block_rows(2800), 187);
        assert_eq!(o.block_rows(8160), 64);
        assert_eq!(o.block_rows(1 << 30), 1);
    }
}
