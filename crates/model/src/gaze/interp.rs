//! Bilinear resizing as two matrix products, so that it is differentiable in candle.
//!
//! What it is: PyTorch's `F.interpolate(x, size, mode="bilinear", align_corners=False)`
//! (antialias off, the default) written as `out = A_h · X · A_wᵀ`, where `A_h` `(H_out, H_in)`
//! and `A_w` `(W_out, W_in)` hold the two-tap weights of each output row and column.
//! What it is not: candle's `upsample_bilinear2d`, which has no backward, nor an antialiased
//! (Pillow-style) resize — downscaling reads only the two nearest source samples, as torch does.
//!
//! Reference: `aten/src/ATen/native/UpSample.h` (`area_pixel_compute_source_index`,
//! `compute_indices_weights_linear`): for output index `i`, the source coordinate is
//! `s = max(0, (i + ½)·n_in/n_out − ½)`, taps `⌊s⌋` and `min(⌊s⌋ + 1, n_in − 1)` with weights
//! `1 − (s − ⌊s⌋)` and `s − ⌊s⌋`. With `scale_factor = 2`, torch uses `1/scale = ½ = n_in/n_out`,
//! the same ratio.

use candle_core::{Result, Tensor};

/// The bilinear interpolation matrix `A` `(n_out, n_in)`, row-major: row `i` holds the weights
/// torch's `F.interpolate(mode="bilinear", align_corners=False)` gives the input samples for
/// output sample `i` (at most two nonzero entries per row, summing to 1).
///
/// `n_in == n_out` gives the identity. Either size 0 gives an empty matrix. The weights are
/// computed in f64 and rounded once to f32 (torch computes them in f32; the two differ by at
/// most one f32 rounding step).
pub fn bilinear_matrix(n_in: usize, n_out: usize) -> Vec<f32> {
    let mut a = vec![0f32; n_out * n_in];
    if n_in == 0 {
        return a;
    }
    let scale = n_in as f64 / n_out as f64;
    for (i, row) in a.chunks_exact_mut(n_in).enumerate() {
        // Negative source coordinates clamp to 0 (the first half output pixel of an upscale).
        let src = ((i as f64 + 0.5) * scale - 0.5).max(0.0);
        let i0 = (src.floor() as usize).min(n_in - 1);
        let i1 = (i0 + 1).min(n_in - 1);
        let l1 = src - i0 as f64;
        row[i0] += (1.0 - l1) as f32;
        row[i1] += l1 as f32;
    }
    a
}

/// Resizes `x` `(B, C, H, W)` to `(B, C, H_out, W_out)` bilinearly, as torch's
/// `F.interpolate(x, size=(H_out, W_out), mode="bilinear", align_corners=False)`.
/// A dimension whose size does not change is left as it is (its matrix is the identity).
pub fn resize_bilinear(x: &Tensor, (h_out, w_out): (usize, usize)) -> Result<Tensor> {
    let (b, c, h, w) = x.dims4()?;
    let dev = x.device();
    let dtype = x.dtype();
    let mut y = x.clone();
    if w_out != w {
        // (B·C·H, W) · A_wᵀ (W, W_out)
        let aw_t = Tensor::from_vec(bilinear_matrix(w, w_out), (w_out, w), dev)?
            .to_dtype(dtype)?
            .t()?
            .contiguous()?;
        y = y
            .contiguous()?
            .reshape((b * c * h, w))?
            .matmul(&aw_t)?
            .reshape((b, c, h, w_out))?;
    }
    if h_out != h {
        // (B·C·W_out, H) · A_hᵀ (H, H_out), on the transposed map, then back to (B, C, H_out, W_out)
        let ah_t = Tensor::from_vec(bilinear_matrix(h, h_out), (h_out, h), dev)?
            .to_dtype(dtype)?
            .t()?
            .contiguous()?;
        y = y
            .transpose(2, 3)?
            .contiguous()?
            .reshape((b * c * w_out, h))?
            .matmul(&ah_t)?
            .reshape((b, c, w_out, h_out))?
            .transpose(2, 3)?
            .contiguous()?;
    }
    Ok(y)
}
