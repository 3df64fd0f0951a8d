//! The decoder's key/value cache: per-layer buffers with per-row lengths, written in place,
//! that a prefilled prompt can be copied into G rows and whose finished rows can be dropped.
//!
//! What it is: for every layer, keys and values `(B, K, C, d)` where C is the capacity in
//! positions; row b holds `len_b` cached positions `0..len_b` (rows of a padded batch have
//! their own lengths). A forward writes its new keys at `len_b..` with `slice_set` (no
//! concatenation, no copy of what is cached) and attends to positions `0..max_b(len_b + new_b)`,
//! masking each row's positions past its own length. [`KvCache::expand_rows`] copies a
//! one-row cache (the shared prompt of GRPO's group sampling) to G rows;
//! [`KvCache::mark_finished`] and [`KvCache::drop_finished`] retire rows that stopped.
//! Transformers keeps the same tensors in its `DynamicCache` (grown by `torch.cat`) and
//! `StaticCache` (preallocated, `index_copy_`); this is the latter with per-row lengths.
//!
//! What it is not: differentiable when written in place — the buffers are plain storage, so a
//! decode step's gradient does not reach earlier steps. A forward whose gradient must reach
//! the cached keys (a shared prompt under a GRPO policy loss) uses
//! [`KvCache::keeping_graph`], which concatenates like transformers' `DynamicCache` and keeps
//! the autograd graph; its rows must have equal lengths whenever it is written. Paged or
//! sliding-window caches are not here.
//!
//! Dimension letters as in [`crate::qwen3vl`]: B rows, K key/value heads, C capacity,
//! S attended positions, L new positions, d head width.

use crate::error::{ModelError, Result};
use candle_core::{DType, Device, Tensor};

/// Per-layer cached keys and values with per-row lengths (see the module doc).
#[derive(Debug, Default)]
pub struct KvCache {
    /// Keys and values of each layer: `(B, K, C, d)` in place, `(B, K, S, d)` keeping the graph.
    layers: Vec<Option<(Tensor, Tensor)>>,
    /// Cached positions of each row; empty until the first write fixes the row count.
    lens: Vec<usize>,
    /// Rows that take no more tokens.
    finished: Vec<bool>,
    /// Positions allocated per row (in place); before the first write, the minimum to allocate.
    capacity: usize,
    /// Concatenate (autograd kept) instead of writing in place.
    keep_graph: bool,
}

/// Where each row's new positions go in one forward: row b has `past[b]` cached positions
/// and `new[b]` real new tokens, in a padded block of `width` positions.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct RowSpans {
    /// Cached positions per row before this forward.
    pub past: Vec<usize>,
    /// Real new tokens per row (≤ `width`; the rest of the block is right padding).
    pub new: Vec<usize>,
    /// Padded new positions L of the forward.
    pub width: usize,
}

impl RowSpans {
    /// Spans of a forward without cache.
    pub(crate) fn fresh(new: &[usize], width: usize) -> Self {
        Self {
            past: vec![0; new.len()],
            new: new.to_vec(),
            width,
        }
    }

    /// Attended positions S = max_b(past_b + new_b) (the padding of the longest row included
    /// when all rows share their past).
    pub(crate) fn attended(&self) -> usize {
        let p0 = self.past.first().copied().unwrap_or(0);
        if self.past.iter().all(|&p| p == p0) {
            return p0 + self.width;
        }
        self.past
            .iter()
            .zip(&self.new)
            .map(|(p, n)| p + n)
            .max()
            .unwrap_or(0)
    }
}

impl KvCache {
    /// An empty in-place cache for `n_layers` layers; the buffers are allocated at the first
    /// write (as many rows as that batch, its positions) and doubled when they run out.
    pub fn new(n_layers: usize) -> Self {
        Self::with_capacity(n_layers, 0)
    }

    /// An empty in-place cache whose buffers hold at least `capacity` positions per row
    /// (prompt + new tokens), so that decoding never reallocates.
    pub fn with_capacity(n_layers: usize, capacity: usize) -> Self {
        Self {
            layers: vec![None; n_layers],
            capacity,
            ..Self::default()
        }
    }

    /// An empty cache that concatenates instead of writing in place, so that gradients flow
    /// through cached keys and values (a shared prompt under a policy loss); every write must
    /// find all rows at the same length.
    pub fn keeping_graph(n_layers: usize) -> Self {
        Self {
            layers: vec![None; n_layers],
            keep_graph: true,
            ..Self::default()
        }
    }

    /// Cached positions of each row (empty before the first write).
    pub fn row_lens(&self) -> &[usize] {
        &self.lens
    }

    /// Rows (0 before the first write).
    pub fn rows(&self) -> usize {
        self.lens.len()
    }

    /// Positions allocated per row (in place; for a graph-keeping cache, the cached length).
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Whether row `row` was marked finished.
    pub(crate) fn is_finished(&self, row: usize) -> bool {
        self.finished.get(row).copied().unwrap_or(false)
    }

    /// Marks `row` finished: later forwards must give it no tokens (it is masked and its
    /// length stays), until [`KvCache::drop_finished`] removes it.
    pub fn mark_finished(&mut self, row: usize) -> Result<()> {
        let rows = self.rows();
        let slot = self
            .finished
            .get_mut(row)
            .ok_or_else(|| ModelError::CacheRow {
                action: "finish",
                row,
                rows,
            })?;
        *slot = true;
        Ok(())
    }

    /// Copies the one cached row to `rows` rows (a prefilled shared prompt → G samples).
    /// Differentiable for a graph-keeping cache (the gradients of the rows add up).
    pub fn expand_rows(&mut self, rows: usize) -> Result<()> {
        if self.rows() != 1 || rows == 0 {
            return Err(ModelError::CacheExpand {
                rows,
                cache_rows: self.rows(),
            });
        }
        for (k, v) in self.layers.iter_mut().flatten() {
            let expand = |t: &Tensor| -> Result<Tensor> {
                let (_, heads, s, d) = t.dims4()?;
                Ok(t.broadcast_as((rows, heads, s, d))?.contiguous()?)
            };
            (*k, *v) = (expand(k)?, expand(v)?);
        }
        self.lens = vec![self.lens[0]; rows];
        self.finished = vec![self.finished[0]; rows];
        Ok(())
    }

    /// Keeps rows `keep` (indices into the current rows, in the new order) and drops the others.
    pub(crate) fn select_rows(&mut self, keep: &[usize]) -> Result<()> {
        if let Some(&bad) = keep.iter().find(|&&r| r >= self.rows()) {
            return Err(ModelError::CacheRow {
                action: "keep",
                row: bad,
                rows: self.rows(),
            });
        }
        if keep.is_empty() {
            // Nothing left: an empty cache that can be written afresh.
            let n = self.layers.len();
            self.layers = vec![None; n];
            self.lens.clear();
            self.finished.clear();
            return Ok(());
        }
        if let Some((k, _)) = self.layers.iter().flatten().next() {
            let idx = Tensor::from_vec(
                keep.iter().map(|&r| r as u32).collect::<Vec<_>>(),
                keep.len(),
                k.device(),
            )?;
            for (k, v) in self.layers.iter_mut().flatten() {
                (*k, *v) = (k.index_select(&idx, 0)?, v.index_select(&idx, 0)?);
            }
        }
        self.lens = keep.iter().map(|&r| self.lens[r]).collect();
        self.finished = keep.iter().map(|&r| self.finished[r]).collect();
        Ok(())
    }

    /// Drops the finished rows; returns the former indices of the rows kept, in order.
    pub fn drop_finished(&mut self) -> Result<Vec<usize>> {
        let keep: Vec<usize> = (0..self.rows()).filter(|&r| !self.finished[r]).collect();
        self.select_rows(&keep)?;
        Ok(keep)
    }

    /// Plans a forward of `new[b]` tokens per row in a padded block of `width` positions:
    /// checks the row count, that finished rows get nothing, that a row with no tokens has
    /// cached positions to attend to, and that a graph-keeping cache has equal rows.
    pub(crate) fn plan(
        &mut self,
        n_layers: usize,
        new: &[usize],
        width: usize,
    ) -> Result<RowSpans> {
        if self.layers.len() != n_layers {
            if self.rows() > 0 {
                return Err(ModelError::CacheLayers {
                    cache: self.layers.len(),
                    decoder: n_layers,
                });
            }
            self.layers = vec![None; n_layers];
        }
        let past = if self.rows() == 0 {
            vec![0; new.len()]
        } else if self.rows() == new.len() {
            self.lens.clone()
        } else {
            return Err(ModelError::CacheBatch {
                batch: new.len(),
                rows: self.rows(),
            });
        };
        for (b, (&p, &n)) in past.iter().zip(new).enumerate() {
            if n > 0 && self.is_finished(b) {
                return Err(ModelError::FinishedRow { row: b, tokens: n });
            }
            if n == 0 && p == 0 {
                return Err(ModelError::NoTokens { row: b });
            }
        }
        if self.keep_graph && past.iter().any(|&p| p != past[0]) {
            return Err(ModelError::UnevenGraphCache { lens: past });
        }
        Ok(RowSpans {
            past,
            new: new.to_vec(),
            width,
        })
    }

    /// Stores layer `layer`'s new keys and values `(B, K, L, d)` for `spans` and returns the
    /// keys and values to attend to, `(B, K, S, d)` with S = [`RowSpans::attended`].
    pub(crate) fn append(
        &mut self,
        layer: usize,
        k: &Tensor,
        v: &Tensor,
        spans: &RowSpans,
    ) -> Result<(Tensor, Tensor)> {
        if self.keep_graph {
            let kv = match self.layers[layer].take() {
                Some((pk, pv)) => (Tensor::cat(&[&pk, k], 2)?, Tensor::cat(&[&pv, v], 2)?),
                None => (k.clone(), v.clone()),
            };
            self.layers[layer] = Some(kv.clone());
            return Ok(kv);
        }
        let (b, heads, l, d) = k.dims4()?;
        let need = spans.past.iter().max().copied().unwrap_or(0) + l;
        let fresh = spans.past.iter().all(|&p| p == 0);
        let (kb, vb) = self.buffers(layer, (b, heads, need, d), k.dtype(), k.device())?;
        if spans.past.iter().all(|&p| p == spans.past[0]) {
            // One block for every row (padding included: it lies past each row's length).
            kb.slice_set(k, 2, spans.past[0])?;
            vb.slice_set(v, 2, spans.past[0])?;
        } else {
            for (row, (&p, &n)) in spans.past.iter().zip(&spans.new).enumerate() {
                if n > 0 {
                    kb.narrow(0, row, 1)?
                        .slice_set(&k.narrow(0, row, 1)?, 2, p)?;
                    vb.narrow(0, row, 1)?
                        .slice_set(&v.narrow(0, row, 1)?, 2, p)?;
                }
            }
        }
        if fresh {
            // Nothing was cached: attend to the new keys themselves, which keeps a prefill's
            // own gradient (the buffers are plain storage).
            return Ok((k.clone(), v.clone()));
        }
        let s = spans.attended();
        Ok((kb.narrow(2, 0, s)?, vb.narrow(2, 0, s)?))
    }

    /// Records the lengths after all layers were written.
    pub(crate) fn commit(&mut self, spans: &RowSpans) {
        self.lens = spans
            .past
            .iter()
            .zip(&spans.new)
            .map(|(p, n)| p + n)
            .collect();
        if self.finished.len() != self.lens.len() {
            self.finished = vec![false; self.lens.len()];
        }
        if self.keep_graph {
            self.capacity = spans.past.first().copied().unwrap_or(0) + spans.width;
        }
    }

    /// Layer `layer`'s in-place buffers with room for `need` positions, allocated (zeros) or
    /// grown (doubled, the cached part copied) as needed.
    fn buffers(
        &mut self,
        layer: usize,
        (b, heads, need, d): (usize, usize, usize, usize),
        dtype: DType,
        device: &Device,
    ) -> Result<(Tensor, Tensor)> {
        let have = self.layers[layer]
            .as_ref()
            .map(|(k, _)| k.dim(2))
            .transpose()?;
        if have.is_some_and(|c| c >= need) {
            if let Some((k, v)) = &self.layers[layer] {
                return Ok((k.clone(), v.clone()));
            }
        }
        let cap = match have {
            None => need.max(self.capacity),
            Some(c) => need.max(2 * c),
        };
        if have.is_some() {
            tracing::debug!(layer, from = ?have, to = cap, "KV cache grows");
        }
        let alloc = |old: Option<&Tensor>| -> Result<Tensor> {
            let t = Tensor::zeros((b, heads, cap, d), dtype, device)?;
            if let Some(old) = old {
                t.slice_set(old, 2, 0)?;
            }
            Ok(t)
        };
        let old = self.layers[layer].take();
        let (k, v) = (
            alloc(old.as_ref().map(|(k, _)| k))?,
            alloc(old.as_ref().map(|(_, v)| v))?,
        );
        self.capacity = self.capacity.max(cap);
        self.layers[layer] = Some((k.clone(), v.clone()));
        Ok((k, v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block(b: usize, l: usize, base: f32) -> Tensor {
        // (B, K = 1, L, d = 2) with distinct values per row and position.
        let v: Vec<f32> = (0..b * l * 2).map(|i| base + i as f32).collect();
        Tensor::from_vec(v, (b, 1, l, 2), &Device::Cpu).unwrap()
    }

    fn write(c: &mut KvCache, new: &[usize], width: usize, t: &Tensor) -> (Tensor, Tensor) {
        let spans = c.plan(1, new, width).unwrap();
        let out = c.append(0, t, t, &spans).unwrap();
        c.commit(&spans);
        out
    }

    #[test]
    fn in_place_writes_land_at_each_rows_length() {
        let mut c = KvCache::with_capacity(1, 8);
        assert!(c.lens.iter().all(|&n| n == 0));
        // A padded prefill: row 0 has 3 tokens, row 1 has 1 (2 pads).
        let pre = block(2, 3, 0.0);
        write(&mut c, &[3, 1], 3, &pre);
        assert_eq!(c.row_lens(), &[3, 1]);
        assert_eq!(c.capacity(), 8);
        // One decode step: row 0 writes at 3, row 1 over its first pad at 1.
        let step = block(2, 1, 100.0);
        let (k, _) = write(&mut c, &[1, 1], 1, &step);
        assert_eq!(k.dims(), &[2, 1, 4, 2]);
        let (kb, _) = c.layers[0].clone().unwrap();
        let row = |r: usize, p: usize| -> Vec<f32> {
            kb.get(r)
                .unwrap()
                .get(0)
                .unwrap()
                .get(p)
                .unwrap()
                .to_vec1()
                .unwrap()
        };
        assert_eq!(row(0, 3), vec![100.0, 101.0]);
        assert_eq!(row(1, 1), vec![102.0, 103.0]);
        assert_eq!(row(1, 0), vec![6.0, 7.0], "row 1's prompt is kept");
        assert_eq!(c.row_lens(), &[4, 2]);
    }

    #[test]
    fn buffers_grow_and_keep_what_was_cached() {
        let mut c = KvCache::new(1);
        write(&mut c, &[2], 2, &block(1, 2, 0.0));
        assert_eq!(c.capacity(), 2);
        let (k, _) = write(&mut c, &[1], 1, &block(1, 1, 50.0));
        assert_eq!(c.capacity(), 4);
        let got: Vec<f32> = k.flatten_all().unwrap().to_vec1().unwrap();
        assert_eq!(got, vec![0.0, 1.0, 2.0, 3.0, 50.0, 51.0]);
    }

    #[test]
    fn expansion_copies_the_prompt_and_finished_rows_drop() {
        let mut c = KvCache::with_capacity(1, 4);
        write(&mut c, &[2], 2, &block(1, 2, 0.0));
        c.expand_rows(3).unwrap();
        assert_eq!(c.row_lens(), &[2, 2, 2]);
        write(&mut c, &[1, 1, 1], 1, &block(3, 1, 10.0));
        c.mark_finished(1).unwrap();
        let err = c.plan(1, &[1, 1, 1], 1).unwrap_err().to_string();
        assert!(err.contains("row 1 is finished"), "{err}");
        assert_eq!(c.drop_finished().unwrap(), vec![0, 2]);
        let (kb, _) = c.layers[0].clone().unwrap();
        let last: Vec<f32> = kb
            .get(1)
            .unwrap()
            .get(0)
            .unwrap()
            .get(2)
            .unwrap()
            .to_vec1()
            .unwrap();
        assert_eq!(last, vec![14.0, 15.0], "former row 2 is now row 1");
        let first: Vec<f32> = kb
            .get(1)
            .unwrap()
            .get(0)
            .unwrap()
            .get(0)
            .unwrap()
            .to_vec1()
            .unwrap();
        assert_eq!(first, vec![0.0, 1.0], "the shared prompt was copied");
        assert!(c.expand_rows(2).is_err(), "only a one-row cache expands");
    }

    #[test]
    fn a_graph_cache_needs_equal_rows() {
        let mut c = KvCache::keeping_graph(1);
        write(&mut c, &[2, 1], 2, &block(2, 2, 0.0));
        assert_eq!(c.row_lens(), &[2, 1]);
        let err = c.plan(1, &[1, 1], 1).unwrap_err().to_string();
        assert!(err.contains("equal length"), "{err}");
    }
}
