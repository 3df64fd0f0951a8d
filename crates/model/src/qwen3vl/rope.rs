//! Rotary position tables: the text decoder's interleaved MRoPE with `get_rope_index`
//! (spec §4.1–4.2) and the vision tower's 2-D rope (spec §3.2).
//!
//! What it is: plain-Rust computation of position ids and of cos/sin tables in f32 (as
//! transformers computes them), turned into candle tensors at the end.
//! What it is not: video positions (per-frame timestamps) — out of scope here.

use super::processor::GridThw;
use crate::error::{ModelError, Result};
use candle_core::{DType, Device, Tensor};

/// MRoPE position ids of one sequence: three axes (t, h, w), each of the sequence length.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MropePositions {
    /// `[t, h, w]` rows, each `L` long.
    pub axes: [Vec<i64>; 3],
    /// `max(all positions) + 1 − L`; a decode step at cache position p uses `p + delta` on every axis.
    pub delta: i64,
}

/// `get_rope_index` for one sequence without padding: text runs count up on all three axes;
/// each maximal run of `image_token_id` consumes the next grid and gets `t = s0`,
/// `h = s0 + row`, `w = s0 + col` over its merged grid, and the next text starts at max + 1.
///
/// Reproduced quirk: two images with no token between their pad runs would form one run and
/// consume a single grid (transformers groups by token type the same way); here that surfaces
/// as a token-count error instead of silently wrong positions.
pub(crate) fn get_rope_index(
    ids: &[u32],
    image_token_id: u32,
    grids: &[GridThw],
    merge: usize,
) -> Result<MropePositions> {
    let l = ids.len();
    let mut axes = [vec![0i64; l], vec![0i64; l], vec![0i64; l]];
    let mut grid_iter = grids.iter();
    let mut current: i64 = 0;
    let mut i = 0usize;
    let mut max_pos: i64 = -1;
    while i < l {
        if ids[i] != image_token_id {
            for a in &mut axes {
                a[i] = current;
            }
            max_pos = max_pos.max(current);
            current += 1;
            i += 1;
            continue;
        }
        let start = i;
        while i < l && ids[i] == image_token_id {
            i += 1;
        }
        let run = i - start;
        let grid = grid_iter
            .next()
            .ok_or_else(|| ModelError::ImageRunWithoutGrid {
                start,
                grids: grids.len(),
            })?;
        let (gt, gh, gw) = (grid.t, grid.h / merge, grid.w / merge);
        if run != gt * gh * gw {
            return Err(ModelError::ImageRunLength {
                start,
                run,
                grid: *grid,
                needs: gt * gh * gw,
            });
        }
        let mut k = start;
        let mut run_max = current;
        for t in 0..gt {
            for r in 0..gh {
                for c in 0..gw {
                    let p = [current + t as i64, current + r as i64, current + c as i64];
                    for (a, v) in axes.iter_mut().zip(p) {
                        a[k] = v;
                        run_max = run_max.max(v);
                    }
                    k += 1;
                }
            }
        }
        max_pos = max_pos.max(run_max);
        current = run_max + 1;
    }
    if grid_iter.next().is_some() {
        return Err(ModelError::ExtraImageGrids { grids: grids.len() });
    }
    Ok(MropePositions {
        axes,
        delta: max_pos + 1 - l as i64,
    })
}

/// Text rope: inverse frequencies and the interleaved axis of each frequency slot.
#[derive(Debug, Clone)]
pub(crate) struct TextRotary {
    inv_freq: Vec<f32>,
    /// Axis (0 = T, 1 = H, 2 = W) of each slot j < head_dim / 2.
    axis: Vec<usize>,
}

impl TextRotary {
    /// `inv_freq[j] = θ^(−2j/head_dim)` (computed in f32 as torch does) and the
    /// `THW THW … TTTT` slot pattern from `mrope_section`.
    pub(crate) fn new(head_dim: usize, theta: f64, section: [usize; 3]) -> Self {
        let half = head_dim / 2;
        let inv_freq = (0..half)
            .map(|j| {
                let e = (2 * j) as f32 / head_dim as f32;
                1.0 / (theta as f32).powf(e)
            })
            .collect();
        let axis = (0..half)
            .map(|j| {
                if j % 3 == 1 && j < 3 * section[1] {
                    1
                } else if j % 3 == 2 && j < 3 * section[2] {
                    2
                } else {
                    0
                }
            })
            .collect();
        Self { inv_freq, axis }
    }

    /// cos and sin tables `(B, L, head_dim)` for per-sample positions, cast to `dtype`; a
    /// sample with fewer than `width` = L positions is right-padded with position 0 (its
    /// padding is masked out of attention, so any finite value would do).
    pub(crate) fn cos_sin(
        &self,
        positions: &[MropeSlice<'_>],
        width: usize,
        dtype: DType,
        device: &Device,
    ) -> Result<(Tensor, Tensor)> {
        let half = self.inv_freq.len();
        let b = positions.len();
        let mut cos = Vec::with_capacity(b * width * 2 * half);
        let mut sin = Vec::with_capacity(b * width * 2 * half);
        let mut theta = vec![0f32; half];
        for (row, p) in positions.iter().enumerate() {
            if p.len() > width {
                return Err(ModelError::PositionsWiderThanBatch {
                    row,
                    positions: p.len(),
                    width,
                });
            }
            for i in 0..p.len() {
                for (j, th) in theta.iter_mut().enumerate() {
                    *th = p.at(self.axis[j], i) as f32 * self.inv_freq[j];
                }
                for _ in 0..2 {
                    cos.extend(theta.iter().map(|t| t.cos()));
                    sin.extend(theta.iter().map(|t| t.sin()));
                }
            }
            let pad = (width - p.len()) * 2 * half;
            cos.extend(std::iter::repeat_n(1f32, pad));
            sin.extend(std::iter::repeat_n(0f32, pad));
        }
        let shape = (b, width, 2 * half);
        let cos = Tensor::from_vec(cos, shape, device)?.to_dtype(dtype)?;
        let sin = Tensor::from_vec(sin, shape, device)?.to_dtype(dtype)?;
        Ok((cos, sin))
    }
}

/// Positions of one sequence for a forward call: either an explicit MRoPE slice (prefill) or
/// a uniform offset on all axes (text-only and decode steps).
#[derive(Debug, Clone, Copy)]
pub(crate) enum MropeSlice<'a> {
    /// Three explicit axes, each `L` long.
    Axes(&'a [Vec<i64>; 3], usize, usize),
    /// All axes equal to `start + i`, `len` positions.
    Uniform {
        /// First position.
        start: i64,
        /// Number of positions.
        len: usize,
    },
}

impl MropeSlice<'_> {
    fn len(&self) -> usize {
        match self {
            MropeSlice::Axes(_, _, len) => *len,
            MropeSlice::Uniform { len, .. } => *len,
        }
    }
    fn at(&self, axis: usize, i: usize) -> i64 {
        match self {
            MropeSlice::Axes(a, start, _) => a[axis][start + i],
            MropeSlice::Uniform { start, .. } => start + i as i64,
        }
    }
}

/// Vision 2-D rope tables `(N_p, head_dim)` in block order: `θ = [row·f (D/4), col·f (D/4)]`,
/// `emb = cat(θ, θ)`, with `f[k] = θ_base^(−2k/(D/2))`.
pub(crate) fn vision_cos_sin(
    grids: &[GridThw],
    merge: usize,
    head_dim: usize,
    theta: f64,
    device: &Device,
) -> Result<(Tensor, Tensor)> {
    let dim = head_dim / 2;
    let quarter = dim / 2;
    let inv_freq: Vec<f32> = (0..quarter)
        .map(|k| 1.0 / (theta as f32).powf((2 * k) as f32 / dim as f32))
        .collect();
    let n: usize = grids.iter().map(|g| g.patches()).sum();
    let mut cos = Vec::with_capacity(n * head_dim);
    let mut sin = Vec::with_capacity(n * head_dim);
    let mut th = vec![0f32; dim];
    for g in grids {
        for _ in 0..g.t {
            for bh in 0..g.h / merge {
                for bw in 0..g.w / merge {
                    for ih in 0..merge {
                        for iw in 0..merge {
                            let (row, col) = ((bh * merge + ih) as f32, (bw * merge + iw) as f32);
                            for k in 0..quarter {
                                th[k] = row * inv_freq[k];
                                th[quarter + k] = col * inv_freq[k];
                            }
                            for _ in 0..2 {
                                cos.extend(th.iter().map(|t| t.cos()));
                                sin.extend(th.iter().map(|t| t.sin()));
                            }
                        }
                    }
                }
            }
        }
    }
    Ok((
        Tensor::from_vec(cos, (n, head_dim), device)?,
        Tensor::from_vec(sin, (n, head_dim), device)?,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_example_18_by_32() {
        // <|im_start|>user\n<|vision_start|> + 18×32 merged image + <|vision_end|>.
        let img = 99u32;
        let mut ids = vec![1, 2, 3, 4];
        ids.extend(std::iter::repeat_n(img, 18 * 32));
        ids.push(5);
        let g = GridThw { t: 1, h: 36, w: 64 };
        let p = get_rope_index(&ids, img, &[g], 2).unwrap();
        assert_eq!(&p.axes[0][..4], &[0, 1, 2, 3]);
        assert!(p.axes[0][4..4 + 576].iter().all(|&t| t == 4));
        assert_eq!(p.axes[1][4], 4);
        assert_eq!(p.axes[1][4 + 575], 21);
        assert_eq!(p.axes[2][4 + 31], 35);
        assert_eq!(p.axes[0][580], 36);
        // One image: delta = max(Hm, Wm) − Hm·Wm.
        assert_eq!(p.delta, 32 - 576);
    }

    #[test]
    fn slot_pattern_is_thw_then_t() {
        let r = TextRotary::new(128, 5e6, [24, 20, 20]);
        assert_eq!(&r.axis[..6], &[0, 1, 2, 0, 1, 2]);
        assert!(r.axis[60..].iter().all(|&a| a == 0));
        assert_eq!(r.axis.iter().filter(|&&a| a == 0).count(), 24);
        assert_eq!(r.axis.iter().filter(|&&a| a == 1).count(), 20);
    }

    #[test]
    fn grid_count_mismatch_is_an_error() {
        let g = GridThw { t: 1, h: 4, w: 4 };
        let e = get_rope_index(&[7, 7, 7], 7, &[g], 2).unwrap_err();
        assert!(e.to_string().contains("needs 4"), "{e}");
    }
}
