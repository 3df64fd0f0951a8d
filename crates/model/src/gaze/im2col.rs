//! The 3×3 im2col of the adapter's convolutions, as a CPU op with its own backward.
//!
//! What it is: `(B, C, H, W)` → `(B, C·9, H·W)`, row `c·9 + 3·dy + dx` holding the input
//! shifted by `(dy − 1, dx − 1)` with zero padding 1 — the column layout of a
//! `(C_out, C_in, 3, 3)` weight read row-major — and its adjoint col2im (the nine shifted
//! rows summed back), which is the backward. With them a convolution is one matrix product
//! forward and two backward; built from `narrow`/`stack`, candle's backward would allocate
//! and add a zero-padded copy of the input per shift.
//! What it is not: a general convolution (stride 1, padding 1, 3×3 only); other devices
//! take the `narrow`/`stack` form (same values).

use crate::qwen3vl::fast::{contiguous_f32, min_units};
use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

/// The nine `(dy, dx)` shifts in column order.
fn shifts() -> impl Iterator<Item = (usize, usize)> {
    (0..3).flat_map(|dy| (0..3).map(move |dx| (dy, dx)))
}

/// For output row `y` (or column) and shift `d` ∈ {0, 1, 2}: the source index `y + d − 1`,
/// when inside `0..n`.
fn source(y: usize, d: usize, n: usize) -> Option<usize> {
    (y + d).checked_sub(1).filter(|&s| s < n)
}

/// The valid output range `[lo, hi)` of a shift `d` along a side of `n`, and the source offset
/// of `lo` (`lo + d − 1`).
fn span(d: usize, n: usize) -> (usize, usize) {
    let lo = usize::from(d == 0);
    let hi = if d == 2 { n.saturating_sub(1) } else { n };
    (lo, hi.max(lo))
}

/// im2col of a 3×3, padding-1 convolution (module doc).
pub(super) struct Im2Col3;

impl CustomOp1 for Im2Col3 {
    fn name(&self) -> &'static str {
        "im2col3"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s, l, self.name())?;
        let (b, c, h, w) = l.shape().dims4()?;
        let plane = h * w;
        let mut out = vec![0f32; b * c * 9 * plane];
        // One (b, c) input plane fills nine output rows.
        out.par_chunks_mut(9 * plane)
            .zip(x.par_chunks(plane))
            .with_min_len(min_units(9 * plane))
            .for_each(|(rows, src)| {
                for ((dy, dx), dst) in shifts().zip(rows.chunks_mut(plane)) {
                    let (x0, x1) = span(dx, w);
                    for y in 0..h {
                        let Some(sy) = source(y, dy, h) else { continue };
                        let from = sy * w + x0 + dx - 1;
                        dst[y * w + x0..y * w + x1].copy_from_slice(&src[from..from + x1 - x0]);
                    }
                }
            });
        Ok((CpuStorage::F32(out), Shape::from((b, c * 9, plane))))
    }

    fn bwd(&self, x: &Tensor, _res: &Tensor, g: &Tensor) -> Result<Option<Tensor>> {
        let (_, _, h, w) = x.dims4()?;
        Ok(Some(g.contiguous()?.apply_op1(Col2Im3 { h, w })?))
    }
}

/// col2im: `(B, C·9, H·W)` → `(B, C, H, W)`, the adjoint of [`Im2Col3`].
struct Col2Im3 {
    h: usize,
    w: usize,
}

impl CustomOp1 for Col2Im3 {
    fn name(&self) -> &'static str {
        "col2im3"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let g = contiguous_f32(s, l, self.name())?;
        let (b, c9, _) = l.shape().dims3()?;
        let (h, w) = (self.h, self.w);
        let plane = h * w;
        let c = c9 / 9;
        let mut out = vec![0f32; b * c * plane];
        out.par_chunks_mut(plane)
            .zip(g.par_chunks(9 * plane))
            .with_min_len(min_units(9 * plane))
            .for_each(|(dst, rows)| {
                for ((dy, dx), row) in shifts().zip(rows.chunks(plane)) {
                    let (x0, x1) = span(dx, w);
                    for y in 0..h {
                        let Some(sy) = source(y, dy, h) else { continue };
                        let to = sy * w + x0 + dx - 1;
                        for (o, v) in dst[to..to + x1 - x0]
                            .iter_mut()
                            .zip(&row[y * w + x0..y * w + x1])
                        {
                            *o += v;
                        }
                    }
                }
            });
        Ok((CpuStorage::F32(out), Shape::from((b, c, h, w))))
    }
}

/// im2col of `x` `(B, C, H, W)` f32 → `(B, C·9, H·W)`, differentiable.
pub(super) fn im2col3(x: &Tensor) -> Result<Tensor> {
    let (b, c, h, w) = x.dims4()?;
    if x.device().is_cpu() {
        return x.contiguous()?.apply_op1(Im2Col3);
    }
    let xp = x.pad_with_zeros(2, 1, 1)?.pad_with_zeros(3, 1, 1)?;
    let views = shifts()
        .map(|(dy, dx)| xp.narrow(2, dy, h)?.narrow(3, dx, w))
        .collect::<Result<Vec<_>>>()?;
    Tensor::stack(&views, 2)?.reshape((b, c * 9, h * w))
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    /// The fast op against the `narrow`/`stack` form, values and gradients, on odd sizes
    /// (1-pixel sides included, where every shift but the centre is padding).
    #[test]
    fn fast_path_matches_the_elementary_form_forward_and_backward() {
        for (b, c, h, w) in [(2, 3, 5, 7), (1, 2, 1, 1), (1, 1, 1, 4), (1, 2, 3, 1)] {
            let n = b * c * h * w;
            let data: Vec<f32> = (0..n).map(|i| ((i * 37 % 17) as f32 - 8.0) / 3.0).collect();
            let x = Var::from_vec(data, (b, c, h, w), &Device::Cpu).unwrap();
            let fast = x.as_tensor().apply_op1(Im2Col3).unwrap();
            let xp = x
                .pad_with_zeros(2, 1, 1)
                .unwrap()
                .pad_with_zeros(3, 1, 1)
                .unwrap();
            let views: Vec<Tensor> = shifts()
                .map(|(dy, dx)| xp.narrow(2, dy, h).unwrap().narrow(3, dx, w).unwrap())
                .collect();
            let slow = Tensor::stack(&views, 2)
                .unwrap()
                .reshape((b, c * 9, h * w))
                .unwrap();
            let diff = |a: &Tensor, b: &Tensor| {
                (a - b)
                    .unwrap()
                    .abs()
                    .unwrap()
                    .max_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap()
            };
            assert_eq!(diff(&fast, &slow), 0.0, "{b}×{c}×{h}×{w}");
            let weights = Tensor::arange(0f32, (b * c * 9 * h * w) as f32, &Device::Cpu)
                .unwrap()
                .reshape(fast.dims())
                .unwrap();
            let g_fast = (fast * &weights)
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            let g_slow = (slow * &weights)
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            let (a, b) = (
                g_fast.get(x.as_tensor()).unwrap(),
                g_slow.get(x.as_tensor()).unwrap(),
            );
            assert_eq!(diff(a, b), 0.0, "gradient {b}");
        }
    }
}
