//! FocusDrive patch (patches/candle-core/PATCH.md, `bf16_matmul.diff`): bf16 matrix products on
//! the CPU without widening whole operands.
//!
//! Upstream multiplies two bf16 operands by widening both, whole, to f32, running the f32 gemm
//! and rounding the result to bf16. A decoding step of a bf16 model then widens the whole head
//! (151 936 × 2048 on Qwen3-VL-2B: a 1.2 GB f32 copy) to compute one row of logits, so the bf16
//! weights bring neither the memory nor the speed they should. Here, per batch:
//! - a product with at most [`SMALL`] rows or columns on one side, whose other operand runs
//!   contiguously along k (a weight matrix: `x · Wᵀ` in a decoding step, `W · hᵀ` for a step's
//!   logits, `q · Kᵀ` over a cache), is a set of dot products: each vector of the large operand
//!   is widened once as it is read and dotted with every widened vector of the small side
//!   ([`dot`]: 32 running sums, multiply then add, one fixed order — the same bits on every
//!   x86-64 CPU, with or without AVX2);
//! - a product with at most [`SMALL`] rows whose right operand runs contiguously along n (a
//!   weight stored transposed, `Wᵀ`, as loaded checkpoints hold them, or `p · V` over a cache)
//!   adds each widened row of it, scaled, into the rows' running sums ([`axpy_rows`]: one sum
//!   per element over k in order, again the same bits on every CPU);
//! - any other product is summed over k in pairs ([`pairs`]): on `vdpbf16ps` where the CPU has
//!   AVX-512 BF16, elsewhere by widening the left operand once and the right one a panel of at
//!   most [`PANEL`] elements at a time through the f32 gemm, the same bits either way.
//!
//! Each element of the result is an f32 sum rounded once to bf16, as upstream's is; the order of
//! the f32 sum differs from upstream's in the dot-product and pair cases.

mod pairs;

pub use pairs::use_bf16_instructions;
use super::bf16_convert::{round, widen};
use super::{Map2, MatMul};
use crate::{Layout, Result};
use half::bf16;
use rayon::prelude::*;

/// The most rows (or columns) of the small side of a product computed as dot products.
pub(super) const SMALL: usize = 16;
/// The most elements of the right operand widened at a time (16 MiB of f32).
pub(super) const PANEL: usize = 1 << 22;
/// Running sums of a dot product (four AVX2 registers: enough to hide the additions' latency).
const LANES: usize = 32;

/// One operand of one batch: element `(r, c)` is `data[r * rs + c * cs]`.
#[derive(Clone, Copy)]
struct View<'a> {
    data: &'a [bf16],
    rs: usize,
    cs: usize,
}

impl View<'_> {
    /// Rows `r0..r0 + rows` of the first `cols` columns as contiguous row-major f32.
    fn widen(&self, r0: usize, rows: usize, cols: usize) -> Vec<f32> {
        let mut out = Vec::with_capacity(rows * cols);
        for r in r0..r0 + rows {
            let base = r * self.rs;
            if self.cs == 1 {
                out.extend(self.data[base..base + cols].iter().map(|&x| widen(x)));
            } else {
                out.extend((0..cols).map(|c| widen(self.data[base + c * self.cs])));
            }
        }
        out
    }

    /// The transposed view: element `(r, c)` of the result is `(c, r)` of `self`.
    fn t(self) -> Self {
        Self {
            data: self.data,
            rs: self.cs,
            cs: self.rs,
        }
    }
}

/// `lhs · rhs` of bf16 operands, `(b, m, k) · (b, k, n)` → `(b, m, n)` (module doc).
pub(super) fn matmul(
    bmnk: (usize, usize, usize, usize),
    lhs: &[bf16],
    lhs_l: &Layout,
    rhs: &[bf16],
    rhs_l: &Layout,
) -> Result<Vec<bf16>> {
    let (b, m, n, k) = bmnk;
    let (a_skip, b_skip) = MatMul(bmnk).ab_skip(lhs_l, rhs_l)?;
    let (ls, rs) = (lhs_l.stride(), rhs_l.stride());
    let rank = ls.len();
    let mut dst = vec![bf16::ZERO; b * m * n];
    if m * n == 0 {
        return Ok(dst);
    }
    // The batches in parallel too (each product splits its own work as well): attention's heads
    // are products too small to keep every thread busy one after the other.
    dst.par_chunks_mut(m * n).enumerate().try_for_each(|(step, out)| -> Result<()> {
        let a = View {
            data: &lhs[lhs_l.start_offset() + step * a_skip..],
            rs: ls[rank - 2],
            cs: ls[rank - 1],
        };
        let bv = View {
            data: &rhs[rhs_l.start_offset() + step * b_skip..],
            rs: rs[rank - 2],
            cs: rs[rank - 1],
        };
        if k == 0 {
            return Ok(());
        }
        if n <= SMALL && a.cs == 1 {
            // Rows of `a` are contiguous along k: dot each with the n columns of `bv`.
            let small = bv.t().widen(0, n, k);
            dot_rows(a.data, a.rs, m, k, &small, n, out);
        } else if m <= SMALL && bv.rs == 1 {
            // Columns of `bv` are contiguous along k: outᵀ = bvᵀ · aᵀ as above.
            let small = a.widen(0, m, k);
            let mut t = vec![bf16::ZERO; n * m];
            dot_rows(bv.data, bv.cs, n, k, &small, m, &mut t);
            for (j, row) in t.chunks_exact(m).enumerate() {
                for (i, &x) in row.iter().enumerate() {
                    out[i * n + j] = x;
                }
            }
        } else if m <= SMALL && bv.cs == 1 {
            // Rows of `bv` are contiguous along n (a weight stored transposed, `Wᵀ`).
            axpy_rows(&a.widen(0, m, k), m, bv, n, k, out);
        } else {
            pairs::product(a, bv, m, n, k, out)?;
        }
        Ok(())
    })?;
    Ok(dst)
}

/// `out (rows, s)` = rows of `big` (row r at `big[r * stride..][..k]`) dotted with the `s`
/// contiguous f32 vectors of `small` (each k long), rounded to bf16; rows in parallel.
fn dot_rows(
    big: &[bf16],
    stride: usize,
    rows: usize,
    k: usize,
    small: &[f32],
    s: usize,
    out: &mut [bf16],
) {
    let threads = rayon::current_num_threads().max(1);
    // Enough rows per task to amortise the task (≥ 64 Ki multiply-adds), a few tasks per thread.
    let per_task = rows
        .div_ceil(4 * threads)
        .max((1 << 16) / (k * s).max(1))
        .max(1);
    out.par_chunks_mut(per_task * s)
        .enumerate()
        .for_each(|(task, chunk)| {
            let first = task * per_task;
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU has AVX2; the body is the portable one, with wider vectors.
                    return unsafe { dot_task_avx2(big, stride, first, k, small, s, chunk) };
                }
            }
            dot_task(big, stride, first, k, small, s, chunk, dot)
        });
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn dot_task_avx2(
    big: &[bf16],
    stride: usize,
    first: usize,
    k: usize,
    small: &[f32],
    s: usize,
    out: &mut [bf16],
) {
    if s == 1 {
        // One vector on the small side (a decoding step): widen in registers, no buffer.
        for (local, d) in out.iter_mut().enumerate() {
            let r = first + local;
            // SAFETY: the CPU has AVX2 (this function's contract).
            *d = round(unsafe { dot_bf16_avx2(&big[r * stride..r * stride + k], small) });
        }
        return;
    }
    // SAFETY: the CPU has AVX2 (this function's contract).
    dot_task(big, stride, first, k, small, s, out, |a, b| unsafe { dot_avx2(a, b) })
}

/// [`dot`] of a widened `a` and `b`, widening `a` in registers: the same operations on the
/// same values in the same order, so the same bits (the shift leaves a signalling NaN
/// signalling where [`widen`] makes it quiet; the product makes it quiet either way).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn dot_bf16_avx2(a: &[bf16], b: &[f32]) -> f32 {
    use std::arch::x86_64::{
        __m128i, _mm256_add_ps, _mm256_castsi256_ps, _mm256_cvtepu16_epi32, _mm256_loadu_ps,
        _mm256_mul_ps, _mm256_setzero_ps, _mm256_slli_epi32, _mm256_storeu_ps, _mm_loadu_si128,
    };
    let full = a.len().min(b.len()) / LANES * LANES;
    let mut s = [_mm256_setzero_ps(); LANES / 8];
    let mut i = 0;
    while i < full {
        for (q, sq) in s.iter_mut().enumerate() {
            // SAFETY: i + 8q + 8 <= full <= the length of both slices; bf16 is 16 bits.
            let (raw, y) = unsafe {
                (
                    _mm_loadu_si128(a.as_ptr().add(i + 8 * q) as *const __m128i),
                    _mm256_loadu_ps(b.as_ptr().add(i + 8 * q)),
                )
            };
            let x = _mm256_castsi256_ps(_mm256_slli_epi32::<16>(_mm256_cvtepu16_epi32(raw)));
            *sq = _mm256_add_ps(*sq, _mm256_mul_ps(x, y));
        }
        i += LANES;
    }
    let mut acc = [0f32; LANES];
    for (q, sq) in s.iter().enumerate() {
        // SAFETY: acc has LANES = 8 · s.len() elements.
        unsafe { _mm256_storeu_ps(acc.as_mut_ptr().add(8 * q), *sq) };
    }
    let mut tail = [0f32; LANES];
    for (t, &x) in tail.iter_mut().zip(&a[full..]) {
        *t = widen(x);
    }
    dot_finish(acc, &tail[..a.len() - full], &b[full..])
}

/// Rows `first..` of [`dot_rows`], as many as `out` holds, each product by `dot`.
#[inline(always)]
fn dot_task(
    big: &[bf16],
    stride: usize,
    first: usize,
    k: usize,
    small: &[f32],
    s: usize,
    out: &mut [bf16],
    dot: impl Fn(&[f32], &[f32]) -> f32,
) {
    let mut buf = vec![0f32; k];
    for (local, dst) in out.chunks_exact_mut(s).enumerate() {
        let r = first + local;
        let src = &big[r * stride..r * stride + k];
        for (d, &x) in buf.iter_mut().zip(src) {
            *d = widen(x);
        }
        for (j, d) in dst.iter_mut().enumerate() {
            *d = round(dot(&buf, &small[j * k..(j + 1) * k]));
        }
    }
}

/// `Σ a_i b_i` in f32: lane l sums the products of the indices ≡ l (mod 32) in index order
/// (multiply, then add: no fused multiply-add, so every CPU rounds alike), then the lanes are
/// added pairwise (l + 16, then + 8, + 4, + 2, + 1). [`dot_avx2`] is the same with four
/// registers of eight lanes.
#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let full = a.len() / LANES * LANES;
    let mut acc = [0f32; LANES];
    for (x, y) in a[..full].chunks_exact(LANES).zip(b[..full].chunks_exact(LANES)) {
        for l in 0..LANES {
            acc[l] += x[l] * y[l];
        }
    }
    dot_finish(acc, &a[full..], &b[full..])
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn dot_avx2(a: &[f32], b: &[f32]) -> f32 {
    use std::arch::x86_64::{_mm256_add_ps, _mm256_loadu_ps, _mm256_mul_ps, _mm256_setzero_ps, _mm256_storeu_ps};
    let full = a.len().min(b.len()) / LANES * LANES;
    let mut s = [_mm256_setzero_ps(); LANES / 8];
    let mut i = 0;
    while i < full {
        for (q, sq) in s.iter_mut().enumerate() {
            // SAFETY: i + 8q + 8 <= full <= the length of both slices.
            let (x, y) = unsafe {
                (
                    _mm256_loadu_ps(a.as_ptr().add(i + 8 * q)),
                    _mm256_loadu_ps(b.as_ptr().add(i + 8 * q)),
                )
            };
            *sq = _mm256_add_ps(*sq, _mm256_mul_ps(x, y));
        }
        i += LANES;
    }
    let mut acc = [0f32; LANES];
    for (q, sq) in s.iter().enumerate() {
        // SAFETY: acc has LANES = 8 · s.len() elements.
        unsafe { _mm256_storeu_ps(acc.as_mut_ptr().add(8 * q), *sq) };
    }
    dot_finish(acc, &a[full..], &b[full..])
}

/// The tail (fewer than 32 terms) into lanes 0.., then the pairwise sum of the lanes.
#[inline(always)]
fn dot_finish(mut acc: [f32; LANES], at: &[f32], bt: &[f32]) -> f32 {
    for (l, (x, y)) in at.iter().zip(bt).enumerate() {
        acc[l] += x * y;
    }
    let mut width = LANES / 2;
    while width > 0 {
        for l in 0..width {
            acc[l] += acc[l + width];
        }
        width /= 2;
    }
    acc[0]
}

/// Columns of `out` computed together (16 rows × 512 of them: 32 KiB of running sums).
const AXPY_COLUMNS: usize = 512;

/// `out (m, n)` = `a32 (m, k) · b (k, n)` for rows of `b` contiguous along n: for each k in
/// order, the widened row `b[k, ..]` times `a32[i, k]` is added to row i's running sums (one
/// sum per element, over k in index order; multiply, then add); blocks of columns in parallel.
fn axpy_rows(a32: &[f32], m: usize, b: View, n: usize, k: usize, out: &mut [bf16]) {
    let blocks = n.div_ceil(AXPY_COLUMNS);
    let sums: Vec<Vec<f32>> = (0..blocks)
        .into_par_iter()
        .map(|block| {
            let c0 = block * AXPY_COLUMNS;
            let w = AXPY_COLUMNS.min(n - c0);
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU has AVX2; the body is the portable one, with wider vectors.
                    return unsafe { axpy_block_avx2(a32, m, b, c0, w, k) };
                }
            }
            axpy_block(a32, m, b, c0, w, k)
        })
        .collect();
    for (block, acc) in sums.iter().enumerate() {
        let c0 = block * AXPY_COLUMNS;
        let w = AXPY_COLUMNS.min(n - c0);
        for i in 0..m {
            for (d, &x) in out[i * n + c0..i * n + c0 + w]
                .iter_mut()
                .zip(&acc[i * w..(i + 1) * w])
            {
                *d = round(x);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn axpy_block_avx2(a32: &[f32], m: usize, b: View, c0: usize, w: usize, k: usize) -> Vec<f32> {
    axpy_block(a32, m, b, c0, w, k)
}

/// The running sums `(m, w)` of columns `c0..c0 + w` ([`axpy_rows`]).
#[inline(always)]
fn axpy_block(a32: &[f32], m: usize, b: View, c0: usize, w: usize, k: usize) -> Vec<f32> {
    let mut acc = vec![0f32; m * w];
    let mut row = vec![0f32; w];
    for t in 0..k {
        let src = &b.data[t * b.rs + c0..t * b.rs + c0 + w];
        for (d, &x) in row.iter_mut().zip(src) {
            *d = widen(x);
        }
        for i in 0..m {
            let s = a32[i * k + t];
            for (d, &x) in acc[i * w..(i + 1) * w].iter_mut().zip(&row) {
                *d += s * x;
            }
        }
    }
    acc
}
