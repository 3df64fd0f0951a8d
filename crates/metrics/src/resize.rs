//! Map resizing exactly as the W3DA loader resizes ground truth: Pillow's
//! `Image.resize(size, BILINEAR)` (what `torchvision.transforms.Resize((256, 256))`
//! calls on a PIL image), i.e. Pillow's `ImagingResample` with the triangle filter.
//!
//! Pillow's bilinear is a separable convolution whose support widens with the
//! downscale factor (so it antialiases), applied horizontally, then vertically.
//! For 8-bit maps every pass uses Pillow's 22-bit fixed-point coefficients and
//! rounds to a level, so results are bit-identical to Pillow. 16-bit maps are
//! resampled as Pillow's 32-bit integer mode "I" (float64 coefficients, each pass
//! rounded half away from zero), which is what a 16-bit PNG becomes when converted
//! to "I" before resizing.

/// Pillow's `precompute_coeffs` for the bilinear (triangle, support 1) filter:
/// per output index, the first input index and the weights.
fn coefficients(in_size: usize, out_size: usize) -> Vec<(usize, Vec<f64>)> {
    let scale = in_size as f64 / out_size as f64;
    let filter_scale = scale.max(1.0);
    let support = filter_scale; // triangle support 1.0 × filter scale
    (0..out_size)
        .map(|xx| {
            let center = (xx as f64 + 0.5) * scale;
            let inv = 1.0 / filter_scale;
            // C's `(int)` truncates toward zero; negatives are then clamped to 0.
            let xmin = ((center - support + 0.5) as i64).max(0) as usize;
            let xmax = ((center + support + 0.5) as i64).min(in_size as i64) as usize;
            let mut w: Vec<f64> = (xmin..xmax)
                .map(|x| {
                    let t = ((x as f64 - center + 0.5) * inv).abs();
                    if t < 1.0 {
                        1.0 - t
                    } else {
                        0.0
                    }
                })
                .collect();
            let total: f64 = w.iter().sum();
            if total != 0.0 {
                w.iter_mut().for_each(|v| *v /= total);
            }
            (xmin, w)
        })
        .collect()
}

const PRECISION_BITS: u32 = 32 - 8 - 2;

/// Pillow's `normalize_coeffs_8bpc`: weights to fixed point, rounded half away from 0.
fn fixed_point(w: &[f64]) -> Vec<i32> {
    let one = (1u32 << PRECISION_BITS) as f64;
    w.iter()
        .map(|&v| {
            if v < 0.0 {
                (-0.5 + v * one) as i32
            } else {
                (0.5 + v * one) as i32
            }
        })
        .collect()
}

fn clip8(v: i32) -> u32 {
    if v >= (1 << PRECISION_BITS << 8) {
        255
    } else if v <= 0 {
        0
    } else {
        (v >> PRECISION_BITS) as u32
    }
}

/// One separable pass over `levels` (`w × h`) along one axis.
fn pass(
    levels: &[u32],
    (w, h): (usize, usize),
    out_len: usize,
    horizontal: bool,
    eight_bit: bool,
) -> Vec<u32> {
    let in_len = if horizontal { w } else { h };
    let taps = coefficients(in_len, out_len);
    let (ow, oh) = if horizontal {
        (out_len, h)
    } else {
        (w, out_len)
    };
    let mut out = vec![0u32; ow * oh];
    let at = |x: usize, y: usize| levels[y * w + x];
    for (o, (start, wts)) in taps.iter().enumerate() {
        let fixed = eight_bit.then(|| fixed_point(wts));
        let other = if horizontal { oh } else { ow };
        for j in 0..other {
            let sample = |i: usize| {
                if horizontal {
                    at(start + i, j)
                } else {
                    at(j, start + i)
                }
            };
            let value = match &fixed {
                Some(k) => {
                    let mut ss: i32 = 1 << (PRECISION_BITS - 1);
                    for (i, &c) in k.iter().enumerate() {
                        ss = ss.wrapping_add((sample(i) as i32).wrapping_mul(c));
                    }
                    clip8(ss)
                }
                None => {
                    let ss: f64 = wts
                        .iter()
                        .enumerate()
                        .map(|(i, &c)| sample(i) as f64 * c)
                        .sum();
                    // ROUND_UP, then the 16-bit range of the source.
                    (ss + 0.5).floor().clamp(0.0, 65_535.0) as u32
                }
            };
            let idx = if horizontal { j * ow + o } else { o * ow + j };
            out[idx] = value;
        }
    }
    out
}

/// Resizes integer levels (`width × height`, row-major) to `out_w × out_h` with
/// Pillow's bilinear filter. `eight_bit` selects Pillow's 8-bit fixed-point path;
/// otherwise the levels are treated as Pillow's mode "I".
pub fn resize_levels(
    levels: &[u32],
    (width, height): (usize, usize),
    (out_w, out_h): (usize, usize),
    eight_bit: bool,
) -> Vec<u32> {
    let mut cur = levels.to_vec();
    let mut w = width;
    if out_w != width {
        cur = pass(&cur, (w, height), out_w, true, eight_bit);
        w = out_w;
    }
    if out_h != height {
        cur = pass(&cur, (w, height), out_h, false, eight_bit);
    }
    cur
}
