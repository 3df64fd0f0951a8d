//! Antialiased bicubic resize of 8-bit RGB images, as the Qwen2-VL fast image processor does it.
//!
//! What it is: our own port of the uint8 path of PyTorch's `_upsample_bicubic2d_aa`
//! (reached through torchvision `F.resize(..., BICUBIC, antialias=True)` on a uint8 tensor):
//! separable, horizontal pass first, an 8-bit intermediate, Keys bicubic with a = −0.5,
//! support scaled by the downscale factor, weights normalised per output pixel and then
//! quantised to int16 with the largest precision that keeps the biggest weight below 2¹⁵.
//! This is also Pillow's algorithm up to the weight precision (Pillow uses a fixed 22 bits).
//! What it is not: a general resampler (no other filters, no alpha, no float output).
//! Written here rather than taken from the `image` crate because `image`'s CatmullRom
//! filter (a = −0.5 too) resamples in f32 without the int16 quantisation and rounding, which
//! gives different levels.

/// Keys cubic kernel with a = −0.5 (PyTorch's antialias bicubic, matching PIL).
fn bicubic(x: f64) -> f64 {
    const A: f64 = -0.5;
    let x = x.abs();
    if x < 1.0 {
        ((A + 2.0) * x - (A + 3.0)) * x * x + 1.0
    } else if x < 2.0 {
        (((x - 5.0) * x + 8.0) * x - 4.0) * A
    } else {
        0.0
    }
}

/// Per-output-pixel taps of one axis: first input index, int16 weights, and the precision.
struct Taps {
    xmin: Vec<usize>,
    weights: Vec<Vec<i32>>,
    precision: u32,
}

fn compute_taps(in_size: usize, out_size: usize) -> Taps {
    let scale = in_size as f64 / out_size as f64;
    let support = if scale >= 1.0 { 2.0 * scale } else { 2.0 };
    let invscale = if scale >= 1.0 { 1.0 / scale } else { 1.0 };
    let mut xmin = Vec::with_capacity(out_size);
    let mut float_w: Vec<Vec<f64>> = Vec::with_capacity(out_size);
    let mut w_max = 0f64;
    for i in 0..out_size {
        let center = scale * (i as f64 + 0.5);
        // Truncation toward zero as the C++ `static_cast<int64_t>`.
        let lo = ((center - support + 0.5) as i64).max(0) as usize;
        let hi = ((center + support + 0.5) as i64).min(in_size as i64) as usize;
        let mut w: Vec<f64> = (lo..hi)
            .map(|j| bicubic((j as f64 - center + 0.5) * invscale))
            .collect();
        let total: f64 = w.iter().sum();
        if total != 0.0 {
            for v in &mut w {
                *v /= total;
                w_max = w_max.max(*v);
            }
        }
        xmin.push(lo);
        float_w.push(w);
    }
    // Largest precision (< 22 bits) whose rounded max weight still fits in int16.
    let mut precision = 0u32;
    while precision < 22 {
        let next = (0.5 + w_max * f64::from(1u32 << (precision + 1))) as i64;
        if next >= 1 << 15 {
            break;
        }
        precision += 1;
    }
    let weights = float_w
        .into_iter()
        .map(|w| {
            w.into_iter()
                .map(|v| {
                    let v = v * f64::from(1u32 << precision);
                    (if v < 0.0 { v - 0.5 } else { v + 0.5 }) as i32
                })
                .collect()
        })
        .collect();
    Taps {
        xmin,
        weights,
        precision,
    }
}

fn clip8(acc: i32, precision: u32) -> u8 {
    // Arithmetic shift (floor for negative sums), then saturate.
    (acc >> precision).clamp(0, 255) as u8
}

fn resize_horizontal(src: &[u8], w: usize, h: usize, out_w: usize) -> Vec<u8> {
    let taps = compute_taps(w, out_w);
    let mut out = vec![0u8; out_w * h * 3];
    let init = 1i32 << (taps.precision.max(1) - 1);
    for y in 0..h {
        let row = &src[y * w * 3..(y + 1) * w * 3];
        for x in 0..out_w {
            let (lo, k) = (taps.xmin[x], &taps.weights[x]);
            for c in 0..3 {
                let mut acc = init;
                for (j, &wt) in k.iter().enumerate() {
                    acc += i32::from(row[(lo + j) * 3 + c]) * wt;
                }
                out[(y * out_w + x) * 3 + c] = clip8(acc, taps.precision);
            }
        }
    }
    out
}

fn resize_vertical(src: &[u8], w: usize, h: usize, out_h: usize) -> Vec<u8> {
    let taps = compute_taps(h, out_h);
    let mut out = vec![0u8; w * out_h * 3];
    let init = 1i32 << (taps.precision.max(1) - 1);
    for y in 0..out_h {
        let (lo, k) = (taps.xmin[y], &taps.weights[y]);
        for x in 0..w * 3 {
            let mut acc = init;
            for (j, &wt) in k.iter().enumerate() {
                acc += i32::from(src[(lo + j) * w * 3 + x]) * wt;
            }
            out[y * w * 3 + x] = clip8(acc, taps.precision);
        }
    }
    out
}

/// Resizes interleaved RGB8 `src` (`w×h`, row-major) to `out_w×out_h`.
/// Same size returns a copy (torchvision skips the resize then).
pub(crate) fn resize_bicubic_rgb8(
    src: &[u8],
    w: usize,
    h: usize,
    out_w: usize,
    out_h: usize,
) -> Vec<u8> {
    let mut buf = src.to_vec();
    if out_w != w {
        buf = resize_horizontal(&buf, w, h, out_w);
    }
    if out_h != h {
        buf = resize_vertical(&buf, out_w, h, out_h);
    }
    buf
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_of_each_output_pixel_sum_to_one_in_fixed_point() {
        for (i, o) in [(100, 96), (37, 64), (300, 128), (90, 96), (7, 3)] {
            let t = compute_taps(i, o);
            for w in &t.weights {
                let s: i32 = w.iter().sum();
                let one = 1i32 << t.precision;
                assert!(
                    (s - one).abs() <= w.len() as i32,
                    "{i}->{o}: sum {s} vs {one}"
                );
            }
        }
    }

    #[test]
    fn constant_image_stays_constant() {
        let src = vec![77u8; 13 * 9 * 3];
        let out = resize_bicubic_rgb8(&src, 13, 9, 32, 5);
        assert!(out.iter().all(|&v| v == 77), "{out:?}");
    }
}
