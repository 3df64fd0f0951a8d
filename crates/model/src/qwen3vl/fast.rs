//! CPU fast paths, with their own backward, for the elementwise hot spots: the tanh GELU of
//! the vision MLP, the erf GELU of the mergers, the SiLU of the text MLP, the row softmax of
//! attention, the rotary embedding of queries and keys, and the RMSNorm / LayerNorm rows.
//!
//! What it is: candle custom ops whose f32 CPU forward runs in parallel over rows (rayon)
//! and whose backward is written in differentiable candle ops, so training still gets exact
//! gradients. Measured on the mid benchmark config (576 patches, 1 thread): candle's `gelu`
//! took 14 ms per (576, 1024) activation and the five-op softmax 11 ms per (4, 576, 576)
//! score block — most of the vision tower's non-matmul time. The fused loops with libm's scalar
//! `expf` and serial row reductions still took 1.7 ms (GELU), 7.0 ms (softmax) and 0.63 ms
//! (SiLU, (178, 1536)); with the vectorisable [`exp_f32`], lane-wise reductions and AVX-512
//! dispatch: 0.48, 1.96 and 0.16 ms (best of 15, 1 thread).
//! What it is not: a replacement on other devices or dtypes — callers use the elementary ops
//! there (see `ops.rs`), except that a bf16 activation on the CPU takes its GELU or SiLU here,
//! widened to f32 and rounded back once, as PyTorch's bf16 kernel does. Numerics: `tanh(u) = 1 − 2 / (e^{2u} + 1)`, `silu(x) = x / (1 + e^{−x})`
//! (candle's and PyTorch's form), the Cephes `expf` polynomial and ATen's Abramowitz–Stegun
//! `erf`, within a few f32 ulps of PyTorch's vectorised kernels; reductions use eight
//! interleaved partial sums, so sums differ from candle's serial ones in the last bits.

use candle_core::cpu_backend::{round_to_bf16, widen_bf16};
use candle_core::{CpuStorage, CustomOp1, CustomOp3, Layout, Result, Shape, Tensor, D};
use focusdrive_simd::wide_fn;
use half::bf16;
use rayon::prelude::*;

const SQRT_2_OVER_PI: f32 = 0.797_884_6;

/// The fewest elements one parallel job of these ops takes (candle's own element-wise maps split
/// from 64 Ki elements too): a smaller map runs in one job on the calling thread. A job of a few
/// thousand elements takes a microsecond or two, less than waking another thread for it costs, and
/// the tiny and demo models' activations (e.g. 576 × 32 vision, 317 × 64 text) are all below it.
pub(crate) const PAR_GRAIN: usize = 64 * 1024;

/// The fewest units of `unit` elements each (rows, chunks, planes) one parallel job takes.
pub(crate) fn min_units(unit: usize) -> usize {
    PAR_GRAIN.div_ceil(unit.max(1))
}

/// `eˣ` in f32 with the Cephes `expf` range reduction and degree-5 polynomial (≤ 2 ulp on
/// the normal range), written branch-free so that loops over slices vectorise. Inputs below
/// −87 (where `eˣ` is subnormal) give 0, `−∞` included; inputs above 88 saturate at `e⁸⁸`.
#[inline(always)]
pub(crate) fn exp_f32(x: f32) -> f32 {
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // 1.5·2²³: adding it rounds to the nearest integer n and leaves n in the low mantissa bits.
    const ROUND: f32 = 12_582_912.0;
    let xc = x.clamp(-87.0, 88.0);
    let t = xc * std::f32::consts::LOG2_E + ROUND;
    let n = t - ROUND;
    let r = (xc - n * LN2_HI) - n * LN2_LO;
    let mut p = 1.987_569_1e-4;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5; // Cephes 5.0000001201e-1, which is 0.5 in f32
    let y = p * r * r + r + 1.0;
    let k = (t.to_bits() as i32).wrapping_sub(ROUND.to_bits() as i32);
    let scale = f32::from_bits(((k + 127) as u32) << 23);
    if x < -87.0 {
        0.0
    } else {
        y * scale
    }
}

/// Maximum of a row, eight lanes at a time (NaNs are skipped, as `f32::max` does).
#[inline(always)]
fn row_max(x: &[f32]) -> f32 {
    let mut lanes = [f32::NEG_INFINITY; 8];
    let chunks = x.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (m, &v) in lanes.iter_mut().zip(c) {
            *m = if v > *m { v } else { *m };
        }
    }
    lanes
        .iter()
        .chain(rest)
        .copied()
        .fold(f32::NEG_INFINITY, f32::max)
}

/// Sum of a row in eight interleaved partial sums (the order vectorised kernels use).
#[inline(always)]
fn row_sum(x: &[f32]) -> f32 {
    let mut lanes = [0f32; 8];
    let chunks = x.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (s, &v) in lanes.iter_mut().zip(c) {
            *s += v;
        }
    }
    lanes.iter().chain(rest).sum()
}

pub(crate) fn contiguous_f32<'a>(s: &'a CpuStorage, l: &Layout, op: &str) -> Result<&'a [f32]> {
    let data = match s {
        CpuStorage::F32(d) => d,
        _ => candle_core::bail!("{op}: only f32 is handled by the fast path"),
    };
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&data[a..b]),
        None => candle_core::bail!("{op}: input must be contiguous"),
    }
}

wide_fn! {
    /// `ln Σ eˣ` over a slice (`−∞` when empty): max-shifted, `exp` as [`exp_f32`], the sum in
    /// f64 over eight interleaved partial sums.
    pub fn log_sum_exp(x: &[f32]) -> f32 {
        let max = row_max(x);
        let mut lanes = [0f64; 8];
        let chunks = x.chunks_exact(8);
        let rest: f64 = chunks
            .remainder()
            .iter()
            .map(|&v| f64::from(exp_f32(v - max)))
            .sum();
        for c in chunks {
            for (s, &v) in lanes.iter_mut().zip(c) {
                *s += f64::from(exp_f32(v - max));
            }
        }
        ((lanes.iter().sum::<f64>() + rest).ln() as f32) + max
    }
}

wide_fn! {
    /// [`GeluTanh`] over a chunk.
    fn gelu_tanh_chunk(o: &mut [f32], x: &[f32]) {
        for (o, &v) in o.iter_mut().zip(x) {
            let u = SQRT_2_OVER_PI * (v + 0.044715 * v * v * v);
            let t = 1.0 - 2.0 / (exp_f32(2.0 * u) + 1.0);
            *o = 0.5 * v * (1.0 + t);
        }
    }
}

/// `gelu_pytorch_tanh`: `0.5x(1 + tanh(√(2/π)(x + 0.044715x³)))`.
pub(crate) struct GeluTanh;

impl CustomOp1 for GeluTanh {
    fn name(&self) -> &'static str {
        "gelu-tanh-fast"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s, l, self.name())?;
        let mut out = vec![0f32; x.len()];
        out.par_chunks_mut(4096)
            .zip(x.par_chunks(4096))
            .with_min_len(min_units(4096))
            .for_each(|(o, x)| {
                gelu_tanh_chunk(o, x);
            });
        Ok((CpuStorage::F32(out), l.shape().clone()))
    }

    fn bwd(&self, x: &Tensor, _res: &Tensor, g: &Tensor) -> Result<Option<Tensor>> {
        // d/dx = 0.5(1 + t) + 0.5x(1 − t²)·√(2/π)(1 + 3·0.044715x²), t = tanh(u).
        let x2 = x.sqr()?;
        let u = ((x * (x2.clone() * 0.044715)?.affine(1.0, 1.0)?)? * f64::from(SQRT_2_OVER_PI))?;
        let t = u.tanh()?;
        let du = ((x2 * (3.0 * 0.044715))?.affine(1.0, 1.0)? * f64::from(SQRT_2_OVER_PI))?;
        let sech2 = t.sqr()?.affine(-1.0, 1.0)?;
        let d = ((t.affine(0.5, 0.5))? + ((x * 0.5)? * sech2)?.mul(&du)?)?;
        Ok(Some(g.mul(&d)?))
    }
}

/// Exact-erf GELU `0.5x(1 + erf(x/√2))`, f32, with erf as Abramowitz–Stegun 7.1.26
/// (|error| ≤ 1.5·10⁻⁷), the formula of ATen's vectorised CPU `erf`.
pub(crate) struct GeluErf;

impl CustomOp1 for GeluErf {
    fn name(&self) -> &'static str {
        "gelu-erf-fast"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s, l, self.name())?;
        let mut out = vec![0f32; x.len()];
        out.par_chunks_mut(4096)
            .zip(x.par_chunks(4096))
            .with_min_len(min_units(4096))
            .for_each(|(o, x)| gelu_erf_chunk(o, x));
        Ok((CpuStorage::F32(out), l.shape().clone()))
    }

    fn bwd(&self, x: &Tensor, _res: &Tensor, g: &Tensor) -> Result<Option<Tensor>> {
        // d/dx = 0.5(1 + erf(x/√2)) + x·e^{−x²/2}/√(2π).
        let cdf = x
            .affine(std::f64::consts::FRAC_1_SQRT_2, 0.0)?
            .erf()?
            .affine(0.5, 0.5)?;
        let pdf = (x.sqr()? * -0.5)?.exp()?
            * (0.5 * std::f64::consts::FRAC_2_SQRT_PI * std::f64::consts::FRAC_1_SQRT_2);
        let d = (cdf + x.mul(&pdf?)?)?;
        Ok(Some(g.mul(&d)?))
    }
}

wide_fn! {
    /// [`GeluErf`] over a chunk.
    fn gelu_erf_chunk(o: &mut [f32], x: &[f32]) {
        const P: f32 = 0.327_591_1;
        const A: [f32; 5] = [
            0.254_829_6,
            -0.284_496_72,
            1.421_413_8,
            -1.453_152_1,
            1.061_405_4,
        ];
        for (o, &v) in o.iter_mut().zip(x) {
            let z = v * std::f32::consts::FRAC_1_SQRT_2;
            let a = z.abs();
            let t = 1.0 / (1.0 + P * a);
            let poly = ((((A[4] * t + A[3]) * t + A[2]) * t + A[1]) * t + A[0]) * t;
            let erf_abs = 1.0 - poly * exp_f32(-a * a);
            let erf = if z < 0.0 { -erf_abs } else { erf_abs };
            *o = 0.5 * v * (1.0 + erf);
        }
    }
}

/// Row normalisation over the last dimension, f32, without the affine part: RMSNorm's
/// `x / √(mean(x²) + ε)` or, with `centre`, LayerNorm's `(x − μ) / √(mean((x − μ)²) + ε)`
/// (biased variance). Means are sums times `1/n`, as candle's `mean_keepdim`.
pub(crate) struct Normalize {
    /// Subtract the row mean first (LayerNorm) or not (RMSNorm).
    pub centre: bool,
    /// ε added to the mean square.
    pub eps: f64,
}

impl CustomOp1 for Normalize {
    fn name(&self) -> &'static str {
        "normalize-fast"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s, l, self.name())?;
        let n = row_len(l);
        let inv_n = (1.0 / n as f64) as f32;
        let (centre, eps) = (self.centre, self.eps as f32);
        let mut out = vec![0f32; x.len()];
        par_rows(&mut out, x, n).for_each(|(o, x)| normalize_row(o, x, centre, inv_n, eps));
        Ok((CpuStorage::F32(out), l.shape().clone()))
    }

    fn bwd(&self, x: &Tensor, y: &Tensor, g: &Tensor) -> Result<Option<Tensor>> {
        // r = 1/√(var + ε): RMS dx = r·(g − y·mean(g·y)); LayerNorm also subtracts mean(g).
        let xc = if self.centre {
            x.broadcast_sub(&x.mean_keepdim(D::Minus1)?)?
        } else {
            x.clone()
        };
        let r = (xc.sqr()?.mean_keepdim(D::Minus1)? + self.eps)?
            .sqrt()?
            .recip()?;
        let gy = (g * y)?.mean_keepdim(D::Minus1)?;
        let mut inner = g.broadcast_sub(&y.broadcast_mul(&gy)?)?;
        if self.centre {
            inner = inner.broadcast_sub(&g.mean_keepdim(D::Minus1)?)?;
        }
        Ok(Some(inner.broadcast_mul(&r)?))
    }
}

wide_fn! {
    /// [`Normalize`] of one row: centred on its mean or not, divided by `√(var + ε)`.
    fn normalize_row(o: &mut [f32], x: &[f32], centre: bool, inv_n: f32, eps: f32) {
        let mean = if centre { row_sum(x) * inv_n } else { 0.0 };
        for (o, &v) in o.iter_mut().zip(x) {
            *o = v - mean;
        }
        let mut sq = [0f32; 8];
        let chunks = o.chunks_exact(8);
        let rest: f32 = chunks.remainder().iter().map(|v| v * v).sum();
        for c in chunks {
            for (s, &v) in sq.iter_mut().zip(c) {
                *s += v * v;
            }
        }
        let var = (sq.iter().sum::<f32>() + rest) * inv_n;
        let den = (var + eps).sqrt();
        for o in o.iter_mut() {
            *o /= den;
        }
    }
}

/// SiLU `x / (1 + e^{−x})`, f32.
pub(crate) struct Silu;

impl CustomOp1 for Silu {
    fn name(&self) -> &'static str {
        "silu-fast"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s, l, self.name())?;
        let mut out = vec![0f32; x.len()];
        out.par_chunks_mut(4096)
            .zip(x.par_chunks(4096))
            .with_min_len(min_units(4096))
            .for_each(|(o, x)| silu_chunk(o, x));
        Ok((CpuStorage::F32(out), l.shape().clone()))
    }

    fn bwd(&self, x: &Tensor, _res: &Tensor, g: &Tensor) -> Result<Option<Tensor>> {
        // d/dx = σ(x)·(1 + x·(1 − σ(x))).
        let sig = candle_nn::ops::sigmoid(x)?;
        let d = sig.mul(&(x * sig.affine(-1.0, 1.0)?)?.affine(1.0, 1.0)?)?;
        Ok(Some(g.mul(&d)?))
    }
}

wide_fn! {
    /// [`Silu`] over a chunk.
    fn silu_chunk(o: &mut [f32], x: &[f32]) {
        for (o, &v) in o.iter_mut().zip(x) {
            *o = v / (1.0 + exp_f32(-v));
        }
    }
}

/// The length of the rows a row-wise op runs over: the last dimension (at least 1).
fn row_len(l: &Layout) -> usize {
    l.shape().dims().last().copied().unwrap_or(1).max(1)
}

/// The rows of `n` elements of `out` and `x`, paired, in parallel jobs of at least
/// [`PAR_GRAIN`] elements.
fn par_rows<'a, O: Send, I: Sync>(
    out: &'a mut [O],
    x: &'a [I],
    n: usize,
) -> impl IndexedParallelIterator<Item = (&'a mut [O], &'a [I])> {
    out.par_chunks_mut(n)
        .zip(x.par_chunks(n))
        .with_min_len(min_units(n))
}

/// `scale`, or an error naming `op` unless it is positive and finite (the softmax's row
/// maximum must be the scaled row maximum).
fn positive_scale(op: &str, scale: f32) -> Result<f32> {
    if !(scale > 0.0 && scale.is_finite()) {
        candle_core::bail!("{op}: scale {scale} must be positive");
    }
    Ok(scale)
}

/// Softmax over the last dimension of `x · scale`, f32, `scale > 0`. The scaled scores are
/// the same f32 products `x · scale` that a separate multiply gives (and, `scale` being
/// positive, their row maximum is the scaled row maximum).
pub(crate) struct SoftmaxLast {
    /// Factor applied to the scores first (1 for a plain softmax).
    pub scale: f32,
}

impl CustomOp1 for SoftmaxLast {
    fn name(&self) -> &'static str {
        "softmax-last-fast"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s, l, self.name())?;
        let scale = positive_scale(self.name(), self.scale)?;
        let n = row_len(l);
        let mut out = vec![0f32; x.len()];
        par_rows(&mut out, x, n).for_each(|(o, x)| softmax_row(o, x, scale));
        Ok((CpuStorage::F32(out), l.shape().clone()))
    }

    fn bwd(&self, _x: &Tensor, y: &Tensor, g: &Tensor) -> Result<Option<Tensor>> {
        // dx = scale·y·(g − Σ g·y).
        let dot = (g * y)?.sum_keepdim(D::Minus1)?;
        Ok(Some(
            (y.mul(&g.broadcast_sub(&dot)?)? * f64::from(self.scale))?,
        ))
    }
}

/// Softmax over the last dimension of bf16 scores `x · scale`, forward only (no gradient): the
/// bits of the elementary bf16 chain `ops::scaled_softmax_last` runs otherwise — `x` widened,
/// times the f32 `scale` (`x · scale + 0`, candle's f32 `affine`), rounded to bf16 (PyTorch's
/// `scores * scaling`), widened, [`SoftmaxLast`] in f32, rounded to bf16 — in one pass per row
/// instead of four conversions, a multiply and a softmax over the whole block.
pub(crate) struct ScaledSoftmaxBf16 {
    /// Factor applied to the scores first, rounded to f32 as candle's `affine` rounds it.
    pub scale: f32,
}

impl CustomOp1 for ScaledSoftmaxBf16 {
    fn name(&self) -> &'static str {
        "scaled-softmax-bf16-fast"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let (CpuStorage::BF16(data), Some((start, end))) = (s, l.contiguous_offsets()) else {
            candle_core::bail!("{}: only contiguous bf16 is handled", self.name());
        };
        let scale = positive_scale(self.name(), self.scale)?;
        let x = &data[start..end];
        let n = row_len(l);
        let mut out = vec![bf16::ZERO; x.len()];
        par_rows(&mut out, x, n).for_each_init(
            || (vec![0f32; n], vec![0f32; n]),
            |(scaled, probs), (o, x)| {
                scaled_bf16_row(scaled, x, scale);
                softmax_row(probs, scaled, 1.0);
                round_row(o, probs);
            },
        );
        Ok((CpuStorage::BF16(out), l.shape().clone()))
    }
}

wide_fn! {
    /// `x · scale + 0` rounded to bf16 and widened back ([`ScaledSoftmaxBf16`]).
    fn scaled_bf16_row(o: &mut [f32], x: &[bf16], scale: f32) {
        for (d, &v) in o.iter_mut().zip(x) {
            *d = widen_bf16(round_to_bf16(widen_bf16(v) * scale + 0.0));
        }
    }
}

wide_fn! {
    /// `x` rounded to bf16.
    fn round_row(o: &mut [bf16], x: &[f32]) {
        for (d, &v) in o.iter_mut().zip(x) {
            *d = round_to_bf16(v);
        }
    }
}

wide_fn! {
    /// [`SoftmaxLast`] of one row.
    fn softmax_row(o: &mut [f32], x: &[f32], scale: f32) {
        let max = row_max(x) * scale;
        for (o, &v) in o.iter_mut().zip(x) {
            *o = exp_f32(v * scale - max);
        }
        let sum = row_sum(o);
        for o in o.iter_mut() {
            *o /= sum;
        }
    }
}

/// Rotary embedding of `x` `(R, H, d)` with per-row tables `cos`, `sin` `(R, d)`, all
/// contiguous f32: `x·cos + rotate_half(x)·sin`, the same products and sum, element by
/// element, as the elementary form in `ops.rs` (so the result is bit-identical).
pub(crate) struct RopeRows;

wide_fn! {
    /// [`RopeRows`] of one row's heads `x` `(H·d)` with its tables `c`, `s` `(d)`.
    fn rope_row(o: &mut [f32], x: &[f32], c: &[f32], s: &[f32], d: usize) {
        let half = d / 2;
        for (o, x) in o.chunks_exact_mut(d).zip(x.chunks_exact(d)) {
            let (x1, x2) = x.split_at(half);
            let (o1, o2) = o.split_at_mut(half);
            let (c1, c2) = c.split_at(half);
            let (s1, s2) = s.split_at(half);
            for i in 0..half {
                o1[i] = x1[i] * c1[i] + (-x2[i]) * s1[i];
                o2[i] = x2[i] * c2[i] + x1[i] * s2[i];
            }
        }
    }
}

impl CustomOp3 for RopeRows {
    fn name(&self) -> &'static str {
        "rope-rows-fast"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s1, l1, self.name())?;
        let cos = contiguous_f32(s2, l2, self.name())?;
        let sin = contiguous_f32(s3, l3, self.name())?;
        let (r, h, d) = l1.shape().dims3()?;
        if l2.shape().dims2()? != (r, d) || l3.shape().dims2()? != (r, d) || d % 2 != 0 {
            candle_core::bail!(
                "{}: x {:?} needs (R, d) tables with even d, got {:?} and {:?}",
                self.name(),
                l1.shape(),
                l2.shape(),
                l3.shape()
            );
        }
        let mut out = vec![0f32; x.len()];
        out.par_chunks_mut(h * d)
            .zip(x.par_chunks(h * d))
            .zip(cos.par_chunks(d).zip(sin.par_chunks(d)))
            .with_min_len(min_units(h * d))
            .for_each(|((o, x), (c, s))| rope_row(o, x, c, s, d));
        Ok((CpuStorage::F32(out), l1.shape().clone()))
    }

    fn bwd(
        &self,
        _x: &Tensor,
        cos: &Tensor,
        sin: &Tensor,
        _res: &Tensor,
        g: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        // y = x·c + R x·s with R = rotate_half, Rᵀ = −R: dx = g·c − R(g·s). The tables are
        // position functions, never trained.
        let (c, s) = (cos.unsqueeze(1)?, sin.unsqueeze(1)?);
        let gs = g.broadcast_mul(&s)?;
        let d = gs.dim(D::Minus1)?;
        let rot = Tensor::cat(
            &[
                &gs.narrow(D::Minus1, d / 2, d - d / 2)?.neg()?,
                &gs.narrow(D::Minus1, 0, d / 2)?,
            ],
            D::Minus1,
        )?;
        Ok((Some((g.broadcast_mul(&c)? - rot)?), None, None))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
        (a - b)
            .unwrap()
            .abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_scalar()
            .unwrap()
    }

    /// Max difference between the input gradients of `fast` and `slow` (both functions
    /// of `x`) under the same random upstream gradient.
    fn grad_diff(x: &Var, fast: &Tensor, slow: &Tensor) -> f32 {
        let w = Tensor::randn(0f32, 1.0, fast.shape(), fast.device()).unwrap();
        let grad = |y: &Tensor| {
            let g = (y * &w).unwrap().sum_all().unwrap().backward().unwrap();
            g.get(x).unwrap().clone()
        };
        max_diff(&grad(fast), &grad(slow))
    }

    #[test]
    fn gelu_matches_candle_forward_and_backward() {
        let x =
            Var::from_tensor(&Tensor::randn(0f32, 2.0, (7, 33), &Device::Cpu).unwrap()).unwrap();
        let fast = x.as_tensor().apply_op1(GeluTanh).unwrap();
        let slow = x.as_tensor().gelu().unwrap();
        assert!(max_diff(&fast, &slow) < 1e-6);
        assert!(grad_diff(&x, &fast, &slow) < 1e-5);
    }

    #[test]
    fn rope_matches_the_elementary_form_forward_and_backward() {
        let dev = &Device::Cpu;
        let x = Var::from_tensor(&Tensor::randn(0f32, 1.0, (6, 3, 8), dev).unwrap()).unwrap();
        let cos = Tensor::randn(0f32, 1.0, (6, 8), dev).unwrap();
        let sin = Tensor::randn(0f32, 1.0, (6, 8), dev).unwrap();
        let fast = x.as_tensor().apply_op3(&cos, &sin, RopeRows).unwrap();
        let (c, s) = (cos.unsqueeze(1).unwrap(), sin.unsqueeze(1).unwrap());
        let slow = crate::qwen3vl::ops::apply_rope(x.as_tensor(), &c, &s).unwrap();
        assert_eq!(max_diff(&fast, &slow), 0.0);
        assert!(grad_diff(&x, &fast, &slow) < 1e-5);
    }

    #[test]
    fn log_sum_exp_matches_the_f64_form() {
        let x: Vec<f32> = (0..1001)
            .map(|i| ((i * 37) % 101) as f32 * 0.3 - 12.0)
            .collect();
        let max = x.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let slow = x
            .iter()
            .map(|&v| f64::from(v - max).exp())
            .sum::<f64>()
            .ln() as f32
            + max;
        assert!((log_sum_exp(&x) - slow).abs() < 1e-5);
    }

    #[test]
    fn exp_matches_libm() {
        let mut worst = 0f32;
        for i in -870_000..=880_000 {
            let x = i as f32 * 1e-4;
            let (a, b) = (exp_f32(x), x.exp());
            worst = worst.max((a - b).abs() / b);
        }
        assert!(worst < 3e-7, "relative error {worst}");
        assert_eq!(exp_f32(f32::NEG_INFINITY), 0.0);
        assert_eq!(exp_f32(-100.0), 0.0);
        assert_eq!(exp_f32(0.0), 1.0);
    }

    #[test]
    fn gelu_erf_matches_candle_forward_and_backward() {
        let x =
            Var::from_tensor(&Tensor::randn(0f32, 3.0, (9, 57), &Device::Cpu).unwrap()).unwrap();
        let fast = x.as_tensor().apply_op1(GeluErf).unwrap();
        let slow = x.as_tensor().gelu_erf().unwrap();
        assert!(max_diff(&fast, &slow) < 1e-6);
        assert!(grad_diff(&x, &fast, &slow) < 1e-5);
    }

    #[test]
    fn normalize_matches_the_elementary_forms_forward_and_backward() {
        let dev = &Device::Cpu;
        let x =
            Var::from_tensor(&(Tensor::randn(0f32, 2.0, (5, 3, 45), dev).unwrap() + 0.7).unwrap())
                .unwrap();
        for centre in [false, true] {
            let fast = x
                .as_tensor()
                .apply_op1(Normalize { centre, eps: 1e-6 })
                .unwrap();
            let xc = if centre {
                let m = x.as_tensor().mean_keepdim(D::Minus1).unwrap();
                x.as_tensor().broadcast_sub(&m).unwrap()
            } else {
                x.as_tensor().clone()
            };
            let var = xc.sqr().unwrap().mean_keepdim(D::Minus1).unwrap();
            let slow = xc
                .broadcast_div(&(var + 1e-6).unwrap().sqrt().unwrap())
                .unwrap();
            assert!(max_diff(&fast, &slow) < 1e-5);
            assert!(grad_diff(&x, &fast, &slow) < 1e-4);
        }
    }

    #[test]
    fn silu_matches_candle_forward_and_backward() {
        let x =
            Var::from_tensor(&Tensor::randn(0f32, 4.0, (9, 31), &Device::Cpu).unwrap()).unwrap();
        let fast = x.as_tensor().apply_op1(Silu).unwrap();
        let slow = x.as_tensor().silu().unwrap();
        assert!(max_diff(&fast, &slow) < 1e-5);
        assert!(grad_diff(&x, &fast, &slow) < 1e-5);
    }

    #[test]
    fn softmax_matches_the_elementary_form_forward_and_backward() {
        let x =
            Var::from_tensor(&Tensor::randn(0f32, 3.0, (2, 5, 17), &Device::Cpu).unwrap()).unwrap();
        for scale in [1.0, 0.125] {
            let fast = x.as_tensor().apply_op1(SoftmaxLast { scale }).unwrap();
            let scaled = (x.as_tensor() * f64::from(scale)).unwrap();
            let slow = candle_nn::ops::softmax(&scaled, D::Minus1).unwrap();
            assert!(max_diff(&fast, &slow) < 1e-6);
            assert!(grad_diff(&x, &fast, &slow) < 1e-5);
        }
    }

    #[test]
    fn bf16_scaled_softmax_has_the_bits_of_the_elementary_chain() {
        // The chain `ops::scaled_softmax_last` runs for a bf16 tensor with a gradient: scale in
        // f32, round, softmax in f32, round. Scores spread over ±40 with a −0 and a −∞.
        let dev = Device::Cpu;
        let mut v: Vec<f32> = Tensor::randn(0f32, 12.0, 3 * 5 * 37, &dev)
            .unwrap()
            .to_vec1()
            .unwrap();
        v[3] = -0.0;
        v[40] = f32::NEG_INFINITY;
        let x = Tensor::from_vec(v, (3, 5, 37), &dev)
            .unwrap()
            .to_dtype(candle_core::DType::BF16)
            .unwrap();
        let bits = |t: &Tensor| -> Vec<u16> {
            let t = t.flatten_all().unwrap().to_vec1::<bf16>().unwrap();
            t.iter().map(|b| b.to_bits()).collect()
        };
        for scale in [1.0, 0.125, 0.3] {
            let fused = x
                .apply_op1(ScaledSoftmaxBf16 {
                    scale: scale as f32,
                })
                .unwrap();
            let chain = crate::qwen3vl::ops::softmax_last(
                &crate::qwen3vl::ops::scale_scores(&x, scale).unwrap(),
            )
            .unwrap();
            assert_eq!(bits(&fused), bits(&chain), "scale {scale}");
        }
    }
}
