//! FocusDrive patch (patches/candle-core/PATCH.md, `f32_matmul.diff`): f32 matrix products on
//! AVX-512 with the bits of gemm's AVX2 kernels.
//!
//! gemm's AVX-512 kernels sum in other orders than its AVX2 ones, so the build keeps gemm on AVX2
//! (docs/development.md, "Reproducible across CPUs") and an AVX-512 CPU ran products at half its
//! width. This path computes the products that gemm's AVX2 microkernel computes, in its order, 16
//! lanes wide. That order, for every element of the result: k is cut into ⌈k / 512⌉ blocks of
//! ⌈k / ⌈k / 512⌉⌉ (the last one shorter), as `MatMul` cuts it before calling gemm; within a block
//! the sum starts at +0 and adds each term `a[i][t] · b[t][j]` in order of t with one fused
//! multiply-add; the first block's sum is stored, each later one added to it. gemm's microkernel
//! (gemm-common 0.19, `microkernel!`) does the same: zeroed accumulators, `mul_add` per term, then
//! `beta · acc` (β = 1, exact) for the first block and `beta · acc + dst` (one rounding) for the
//! others.
//! - One operand is read in place, whatever its strides, and its elements broadcast, 12 rows at a
//!   time; the other is packed into tiles of 16 or 32 columns, `[tile][t][column]`. The product
//!   is `a · b` or `(bᵀ · aᵀ)ᵀ`, whichever moves fewer elements. Groups of rows run in parallel
//!   when the product is at least gemm's threshold for threads.
//! - Tested: `candle_patch::f32_products_give_the_bits_of_gemms_avx2_order_with_and_without_the_
//!   avx512_path` (model suite) against a scalar computation of the order, on both paths;
//!   `scripts/isa-check.sh` compares a training run on this path with one under AVX2 (gemm).
//!
//! What it is not: a path for the products gemm computes otherwise — k ≤ 2 (its `gevv`), one row
//! or one column (`gemv`, other orders), at most 256 elements with both operands along k (its
//! horizontal kernels, dot products); these, products of fewer than [`MIN_TILE`] rows or columns,
//! and every product on a CPU without AVX-512 F stay on gemm (the caller's path). NaN payloads may
//! differ from gemm's (which operand's NaN an FMA keeps depends on the operand order).

use super::MatMul;
use crate::{Layout, Result};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// Whether f32 products may take this path ([`use_avx512_f32_products`]).
static AVX512_PRODUCTS: AtomicBool = AtomicBool::new(true);

/// Lets f32 matrix products run on this AVX-512 path where the CPU has AVX-512 F (the default), or
/// keeps them all on gemm's AVX2 kernels. Both give the same bits (module doc), so this changes
/// speed only; it is there to compare the two.
pub fn use_avx512_f32_products(on: bool) {
    AVX512_PRODUCTS.store(on, Ordering::Relaxed);
}

/// Rows of a tile (its 12 × 2 running sums are 24 of the 32 registers).
const MR: usize = 12;
/// The fewest rows and columns for which this path beats gemm's AVX2 kernels (a 12 × 16 tile
/// then has at most a quarter of its lanes idle).
const MIN_TILE: usize = 12;
/// Columns per pass over a block of k: its packed tiles (512 × 256 × 4 bytes) stay in the L2 cache.
const COLUMNS_PER_PASS: usize = 256;
/// The most row groups per task (fewer when that leaves under four tasks per thread).
const GROUPS_PER_TASK: usize = 4;

/// One operand of one batch: element `(r, c)` is `data[r * rs + c * cs]`.
#[derive(Clone, Copy)]
struct View<'a> {
    data: &'a [f32],
    rs: usize,
    cs: usize,
}

impl View<'_> {
    /// The transposed view.
    fn t(self) -> Self {
        Self { data: self.data, rs: self.cs, cs: self.rs }
    }
}

/// `lhs · rhs`, `(b, m, k) · (b, k, n)` → `(b, m, n)`, on this path; `None` when the product is
/// one gemm computes in another order, too narrow for this path, or the CPU lacks AVX-512 F.
pub(super) fn matmul(
    bmnk: (usize, usize, usize, usize),
    lhs: &[f32],
    lhs_l: &Layout,
    rhs: &[f32],
    rhs_l: &Layout,
) -> Result<Option<Vec<f32>>> {
    let (b, m, n, k) = bmnk;
    if !applies(m, n, k) {
        return Ok(None);
    }
    let (a_skip, b_skip) = MatMul(bmnk).ab_skip(lhs_l, rhs_l)?;
    let (ls, rs) = (lhs_l.stride(), rhs_l.stride());
    let rank = ls.len();
    let mut dst = uninit(b * m * n);
    // The batches (attention's heads) in parallel too, when together they are work enough.
    let split = Split::for_work(m * n * k);
    Split::for_work(b * m * n * k).chunks(&mut dst, m * n, |step, out| {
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
        #[cfg(target_arch = "x86_64")]
        product(a, bv, m, n, k, out, split);
    });
    Ok(Some(dst))
}

/// A buffer of `len` f32 for results that are written in full before they are read.
fn uninit(len: usize) -> Vec<f32> {
    let mut v = Vec::with_capacity(len);
    // SAFETY: as `MatMul`'s own output: f32 is Copy, not Drop, and every bit pattern is a value.
    #[allow(clippy::uninit_vec)]
    unsafe {
        v.set_len(len)
    };
    v
}

/// Whether `(m, k) · (k, n)` takes this path (module doc).
fn applies(m: usize, n: usize, k: usize) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        k > 2
            && m.min(n) >= MIN_TILE
            && m * n > 256
            && AVX512_PRODUCTS.load(Ordering::Relaxed)
            && std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (m, n, k);
        false
    }
}

/// The sum's blocks over k, `(start, length)`: `MatMul`'s cut of k before gemm.
fn blocks(k: usize) -> impl Iterator<Item = (usize, usize)> {
    let len = k.div_ceil(k.div_ceil(512).max(1));
    (0..k).step_by(len).map(move |k0| (k0, len.min(k - k0)))
}

/// How a product's work runs: on rayon's pool, or in order on the calling thread.
#[derive(Clone, Copy)]
enum Split {
    Serial,
    Parallel,
}

impl Split {
    /// Parallel with more than one thread and at least gemm's own threshold of work, in
    /// multiply-adds (gemm runs products of m·n·k < 48·48·256 on one thread): less work costs
    /// less than handing it to the pool from a thread outside it.
    fn for_work(multiply_adds: usize) -> Self {
        if rayon::current_num_threads() > 1 && multiply_adds >= 48 * 48 * 256 {
            Self::Parallel
        } else {
            Self::Serial
        }
    }

    /// `f(index, chunk)` for each chunk of `len` elements of `data` (the last one shorter).
    fn chunks<T: Send>(self, data: &mut [T], len: usize, f: impl Fn(usize, &mut [T]) + Sync) {
        match self {
            Self::Serial => data.chunks_mut(len).enumerate().for_each(|(i, c)| f(i, c)),
            Self::Parallel => data.par_chunks_mut(len).enumerate().for_each(|(i, c)| f(i, c)),
        }
    }

    /// Rows per task for `rows` rows: whole groups, [`GROUPS_PER_TASK`] at most (all of them in
    /// one task when serial).
    fn rows_per_task(self, rows: usize) -> usize {
        let groups = rows.div_ceil(MR);
        match self {
            Self::Serial => groups * MR,
            Self::Parallel => {
                let tasks = 4 * rayon::current_num_threads();
                groups.div_ceil(tasks).clamp(1, GROUPS_PER_TASK) * MR
            }
        }
    }
}

/// One product: `a · b` or `(bᵀ · aᵀ)ᵀ`, whichever moves fewer elements before the products
/// (the packed operand, and the transposed result).
#[cfg(target_arch = "x86_64")]
fn product(a: View, b: View, m: usize, n: usize, k: usize, out: &mut [f32], split: Split) {
    if k * n <= k * m + m * n {
        let rows = Rows { view: a, count: m, k };
        let tiles = Tiles::new(b, k, n, split);
        let per_task = split.rows_per_task(m);
        split.chunks(out, per_task * n, |task, out| {
            rows_times_tiles(&rows, task * per_task, &tiles, out)
        });
    } else {
        // outᵀ (n, m) = bᵀ · aᵀ, a task's rows of it being columns of out.
        let rows = Rows { view: b.t(), count: n, k };
        let tiles = Tiles::new(a.t(), k, m, split);
        let per_task = split.rows_per_task(n);
        let mut transposed = uninit(n * m);
        split.chunks(&mut transposed, per_task * m, |task, block| {
            rows_times_tiles(&rows, task * per_task, &tiles, block)
        });
        split.chunks(out, n, |i, out| {
            for (d, col) in out.iter_mut().zip(transposed.chunks_exact(m)) {
                *d = col[i];
            }
        });
    }
}

/// The operand whose elements are broadcast, read in place: `count` rows of `k`, element
/// `(r, t)` at `view.data[r * rs + t * cs]`.
struct Rows<'a> {
    view: View<'a>,
    count: usize,
    k: usize,
}

/// The packed operand: `[tile][t][column]`, `width` (16 or 32) columns per tile, zero past the
/// last column.
struct Tiles {
    data: Vec<f32>,
    width: usize,
    k: usize,
    cols: usize,
}

impl Tiles {
    /// Packs `v` (`k × cols`), a tile per task.
    fn new(v: View, k: usize, cols: usize, split: Split) -> Self {
        let width = if cols > 16 { 32 } else { 16 };
        let mut data = uninit(cols.div_ceil(width) * k * width);
        split.chunks(&mut data, k * width, |tile, dst| {
            let (c0, w) = (tile * width, width.min(cols - tile * width));
            for (t, dst) in dst.chunks_exact_mut(width).enumerate() {
                if v.cs == 1 {
                    dst[..w].copy_from_slice(&v.data[t * v.rs + c0..][..w]);
                } else {
                    let row = &v.data[t * v.rs + c0 * v.cs..];
                    for (j, d) in dst[..w].iter_mut().enumerate() {
                        *d = row[j * v.cs];
                    }
                }
                dst[w..].fill(0.0);
            }
        });
        Self { data, width, k, cols }
    }

    /// Indices `k0..k0 + kb` of tile `tile`.
    fn tile(&self, tile: usize, k0: usize, kb: usize) -> &[f32] {
        &self.data[(tile * self.k + k0) * self.width..][..kb * self.width]
    }
}

/// Rows `r0..` of `rows · tiles`, as many as `out` holds (`out.len() / tiles.cols` of them).
#[cfg(target_arch = "x86_64")]
fn rows_times_tiles(rows: &Rows, r0: usize, tiles: &Tiles, out: &mut [f32]) {
    let (k, n) = (rows.k, tiles.cols);
    let count = out.len() / n;
    let groups = count.div_ceil(MR);
    // A last group past the operand's last row reads a copy of its rows, zero-padded, made once.
    let last = r0 + (groups - 1) * MR;
    let padded: Option<Vec<f32>> = (last + MR > rows.count).then(|| {
        let v = rows.view;
        let at = |r: usize, t: usize| if r < rows.count { v.data[r * v.rs + t * v.cs] } else { 0.0 };
        (last..last + MR).flat_map(|r| (0..k).map(move |t| at(r, t))).collect()
    });
    for c0 in (0..n).step_by(COLUMNS_PER_PASS) {
        let w = COLUMNS_PER_PASS.min(n - c0);
        for (bi, (k0, kb)) in blocks(k).enumerate() {
            for g in 0..groups {
                let live = MR.min(count - g * MR);
                let first_row = r0 + g * MR;
                let (a, start) = match &padded {
                    Some(rows_copy) if first_row == last => {
                        (View { data: rows_copy, rs: k, cs: 1 }, k0)
                    }
                    _ => (rows.view, first_row * rows.view.rs + k0 * rows.view.cs),
                };
                for c in (0..w).step_by(tiles.width) {
                    let cols = tiles.width.min(w - c);
                    let o = &mut out[g * MR * n + c0 + c..][..(live - 1) * n + cols];
                    let tile = Tile {
                        a,
                        start,
                        kb,
                        b: tiles.tile((c0 + c) / tiles.width, k0, kb),
                        rs: n,
                        live,
                        cols,
                        first: bi == 0,
                    };
                    // SAFETY: the CPU has AVX-512 F (checked by `applies`).
                    unsafe {
                        if tiles.width == 32 {
                            tile_avx512::<2>(&tile, o)
                        } else {
                            tile_avx512::<1>(&tile, o)
                        }
                    }
                }
            }
        }
    }
}

/// One tile's operands: rows `a.data[start + i · a.rs + t · a.cs]` (`i < MR`, `t < kb`: one
/// block of k), the block's packed columns `b[t][j]` (`16 · V` per t), and where the sums go:
/// the first `live` rows' first `cols` at `out[i * rs + j]`, stored when `first`, added
/// otherwise.
struct Tile<'a> {
    a: View<'a>,
    start: usize,
    kb: usize,
    b: &'a [f32],
    rs: usize,
    live: usize,
    cols: usize,
    first: bool,
}

/// One tile's sums, each from +0 with one fused multiply-add per term in order of t.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn tile_avx512<const V: usize>(tile: &Tile, out: &mut [f32]) {
    use std::arch::x86_64::{
        __m512, _mm512_add_ps, _mm512_fmadd_ps, _mm512_loadu_ps, _mm512_mask_storeu_ps,
        _mm512_maskz_loadu_ps, _mm512_set1_ps, _mm512_setzero_ps,
    };
    let Tile { a, start, kb, b, rs, live, cols, first } = *tile;
    assert!(kb > 0 && start + (MR - 1) * a.rs + (kb - 1) * a.cs < a.data.len());
    assert!(b.len() >= kb * 16 * V);
    assert!((1..=MR).contains(&live) && (1..=16 * V).contains(&cols));
    assert!(out.len() >= (live - 1) * rs + cols);
    let p = a.data.as_ptr().wrapping_add(start);
    let mut acc: [[__m512; V]; MR] = [[_mm512_setzero_ps(); V]; MR];
    for t in 0..kb {
        // SAFETY: t < kb: (t + 1) · 16V <= b.len() and element (i, t) of the rows lies in a.data
        // (asserted above).
        unsafe {
            let bt = b.as_ptr().add(t * 16 * V);
            let bv: [__m512; V] = std::array::from_fn(|h| _mm512_loadu_ps(bt.add(16 * h)));
            let pt = p.add(t * a.cs);
            for (i, acc) in acc.iter_mut().enumerate() {
                let x = _mm512_set1_ps(*pt.add(i * a.rs));
                for (acc, &bv) in acc.iter_mut().zip(&bv) {
                    *acc = _mm512_fmadd_ps(x, bv, *acc);
                }
            }
        }
    }
    for (i, acc) in acc.iter().enumerate().take(live) {
        for (h, &v) in acc.iter().enumerate() {
            let lanes = cols.saturating_sub(16 * h).min(16);
            if lanes == 0 {
                continue;
            }
            let mask = (((1u32 << lanes) - 1) & 0xffff) as u16;
            // SAFETY: lanes of row i from column 16h lie in out (asserted above: i < live).
            unsafe {
                let d = out.as_mut_ptr().add(i * rs + 16 * h);
                let v = if first { v } else { _mm512_add_ps(_mm512_maskz_loadu_ps(mask, d), v) };
                _mm512_mask_storeu_ps(d, mask, v);
            }
        }
    }
}
