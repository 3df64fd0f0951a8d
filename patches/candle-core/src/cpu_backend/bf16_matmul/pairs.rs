//! FocusDrive patch (patches/candle-core/PATCH.md, `bf16_matmul.diff`): bf16 products with more
//! than [`SMALL`] rows and columns, summed over k in pairs — on `vdpbf16ps` where the CPU has
//! AVX-512 BF16, and by the f32 gemm elsewhere, with the same bits.
//!
//! The order, on every CPU: k is cut into [`blocks`] (⌈k / 512⌉ of them, each of an even length,
//! the last one shorter); within a block each element's sum starts at zero and adds, pair after
//! pair of indices (2p, 2p + 1), the product of index 2p + 1 and then the product of index 2p
//! (the order in which `vdpbf16ps` adds a pair, Intel SDM); the blocks' sums are added in order;
//! the sum is rounded once to bf16. A bf16 × bf16 product is exact in f32, so each addition
//! rounds once whether or not it is fused with its multiplication. Inputs below 2⁻¹²⁶ in
//! magnitude (bf16 subnormals) count as zero, as `vdpbf16ps` counts them.
//! - [`vdpbf16ps`]: one operand read in place as rows along k (its pairs broadcast), the other
//!   packed as pairs into 32-column tiles, `a · b` or `(bᵀ · aᵀ)ᵀ` (whichever moves fewer
//!   elements), 12 × 32 tiles in parallel; no widening.
//! - [`portable`]: the left operand widened once with each pair of columns swapped, the right one
//!   a panel at a time with each pair of rows swapped, and each block through the f32 gemm,
//!   whose microkernel sums every element in k order with one fused multiply-add per term.
//!
//! What it is not: a claim about running sums below 2⁻¹²⁶ in magnitude — `vdpbf16ps` flushes
//! them to zero, gemm keeps them subnormal, so there the two may differ; or about products with
//! at most [`SMALL`] rows or columns, which gemm sums in other orders (they take the other paths
//! of [`super::matmul`] unless both operands are strided).

use super::{round, widen, Map2, MatMul, View, PANEL, SMALL};
use crate::{Layout, Result};
use half::bf16;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// Whether products may run on `vdpbf16ps` where the CPU has it ([`use_bf16_instructions`]).
static BF16_INSTRUCTIONS: AtomicBool = AtomicBool::new(true);

/// Lets bf16 matrix products use the CPU's AVX-512 BF16 instructions (the default) or keeps them
/// on the portable path. Both give the same bits (module doc), so this changes speed only; it is
/// there to compare the two.
pub fn use_bf16_instructions(on: bool) {
    BF16_INSTRUCTIONS.store(on, Ordering::Relaxed);
}

/// The sum's blocks over k: `(start, length)`, every start even.
fn blocks(k: usize) -> impl Iterator<Item = (usize, usize)> {
    let count = k.div_ceil(512).max(1);
    let len = k.div_ceil(count).next_multiple_of(2).max(2);
    (0..k).step_by(len).map(move |k0| (k0, len.min(k - k0)))
}

/// `out (m, n)` = `a (m, k) · b (k, n)` in the module's order.
pub(super) fn product(a: View, b: View, m: usize, n: usize, k: usize, out: &mut [bf16]) -> Result<()> {
    #[cfg(target_arch = "x86_64")]
    {
        if m > SMALL
            && n > SMALL
            && k > 2
            && BF16_INSTRUCTIONS.load(Ordering::Relaxed)
            && std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512bf16")
        {
            vdpbf16ps(a, b, m, n, k, out);
            return Ok(());
        }
    }
    portable(a, b, m, n, k, out)
}

/// bf16 → f32 with subnormals as zero (their sign kept).
#[inline(always)]
fn widen_daz(x: bf16) -> f32 {
    if x.to_bits() & 0x7f80 == 0 {
        f32::from_bits(u32::from(x.to_bits() & 0x8000) << 16)
    } else {
        widen(x)
    }
}

/// Index `t` of the swapped order: the partner in its pair (2p ↔ 2p + 1), or itself when it is
/// the last index of an odd `k`.
#[inline(always)]
fn swapped(t: usize, k: usize) -> usize {
    let s = t ^ 1;
    if s < k {
        s
    } else {
        t
    }
}

/// The portable path: widened operands in the swapped order through the f32 gemm, block by block.
fn portable(a: View, b: View, m: usize, n: usize, k: usize, out: &mut [bf16]) -> Result<()> {
    let mut a32 = Vec::with_capacity(m * k);
    for r in 0..m {
        a32.extend((0..k).map(|t| widen_daz(a.data[r * a.rs + swapped(t, k) * a.cs])));
    }
    let width = (PANEL / k).clamp(1, n);
    let mut c0 = 0;
    while c0 < n {
        let w = width.min(n - c0);
        // Columns c0.. of b as (k, w), read along whichever of its dimensions is contiguous.
        let (panel, along_k) = if b.cs == 1 {
            let mut p = Vec::with_capacity(k * w);
            for t in 0..k {
                let row = swapped(t, k) * b.rs + c0;
                p.extend(b.data[row..row + w].iter().map(|&x| widen_daz(x)));
            }
            (p, false)
        } else {
            let mut p = Vec::with_capacity(k * w);
            for c in c0..c0 + w {
                p.extend((0..k).map(|t| widen_daz(b.data[swapped(t, k) * b.rs + c * b.cs])));
            }
            (p, true)
        };
        let mut sums: Option<Vec<f32>> = None;
        for (k0, kb) in blocks(k) {
            let a_l = Layout::new((m, kb).into(), vec![k, 1], k0);
            let p_l = if along_k {
                Layout::new((kb, w).into(), vec![1, k], k0)
            } else {
                Layout::new((kb, w).into(), vec![w, 1], k0 * w)
            };
            // kb <= 512: one gemm call, the block's sums from zero.
            let block = MatMul((1, m, w, kb)).f::<f32>(&a32, &a_l, &panel, &p_l)?;
            match &mut sums {
                None => sums = Some(block),
                Some(s) => s.iter_mut().zip(&block).for_each(|(s, x)| *s += x),
            }
        }
        let sums = sums.unwrap_or_else(|| vec![0f32; m * w]);
        for (r, row) in sums.chunks_exact(w).enumerate() {
            for (d, &x) in out[r * n + c0..r * n + c0 + w].iter_mut().zip(row) {
                *d = round(x);
            }
        }
        c0 += w;
    }
    Ok(())
}

/// Rows of a tile of [`vdpbf16ps`] (its 12 × 2 running sums are 24 of the 32 registers).
const MR: usize = 12;
/// Columns of a tile (two registers of 16 f32).
const NR: usize = 32;
/// The most row groups per task (fewer when that leaves under four tasks per thread), and columns
/// per pass over a block of k (its pairs of the packed operand, 256 × 256 × 4 bytes, stay in the
/// L2 cache).
const GROUPS_PER_TASK: usize = 4;
const COLUMNS_PER_PASS: usize = 256;

/// Rows per task for `rows` rows: whole groups, [`GROUPS_PER_TASK`] at most.
fn rows_per_task(rows: usize) -> usize {
    let tasks = 4 * rayon::current_num_threads().max(1);
    rows.div_ceil(MR).div_ceil(tasks).clamp(1, GROUPS_PER_TASK) * MR
}

/// A pair of bf16 as `vdpbf16ps` reads it: index 2p in the low half.
#[inline(always)]
fn pair(lo: bf16, hi: bf16) -> u32 {
    u32::from(lo.to_bits()) | u32::from(hi.to_bits()) << 16
}

/// The `vdpbf16ps` path. One operand is read in place as rows along k, whose pairs are
/// broadcast (copied first into contiguous rows if it runs along k in neither), the other is
/// packed as tiles of [`NR`] columns, `[tile][pair][column]` (zero past the edges). It computes
/// `a · b` or, when that moves fewer elements, `(bᵀ · aᵀ)ᵀ`; the order of every sum is the same.
#[cfg(target_arch = "x86_64")]
fn vdpbf16ps(a: View, b: View, m: usize, n: usize, k: usize, out: &mut [bf16]) {
    // Elements moved before the products: the packed operand, the other one where it must be
    // copied, and the transposed result.
    let moved_as_is = k * n + if a.cs == 1 { 0 } else { m * k };
    let moved_transposed = k * m + if b.rs == 1 { 0 } else { n * k } + m * n;
    if moved_as_is <= moved_transposed {
        let rows = Rows::new(a, m, k);
        let tiles = Tiles::new(b, k, n);
        let per_task = rows_per_task(m);
        out.par_chunks_mut(per_task * n)
            .enumerate()
            .for_each(|(task, out)| rows_times_tiles(&rows, task * per_task, &tiles, out));
    } else {
        // outᵀ (n, m) = bᵀ · aᵀ, a task's rows of it being columns of out.
        let rows = Rows::new(b.t(), n, k);
        let tiles = Tiles::new(a.t(), k, m);
        let per_task = rows_per_task(n);
        let blocks: Vec<Vec<bf16>> = (0..n.div_ceil(per_task))
            .into_par_iter()
            .map(|task| {
                let mut block = vec![bf16::ZERO; per_task.min(n - task * per_task) * m];
                rows_times_tiles(&rows, task * per_task, &tiles, &mut block);
                block
            })
            .collect();
        // Row by row of out, each task's columns a contiguous run of it.
        out.par_chunks_mut(n).enumerate().for_each(|(i, out)| {
            for (run, block) in out.chunks_mut(per_task).zip(&blocks) {
                for (jj, d) in run.iter_mut().enumerate() {
                    *d = block[jj * m + i];
                }
            }
        });
    }
}

/// The operand whose pairs are broadcast: `count` rows of `k`, row r at `data[r * rs..]`.
struct Rows<'a> {
    data: std::borrow::Cow<'a, [bf16]>,
    rs: usize,
    count: usize,
    k: usize,
}

impl<'a> Rows<'a> {
    /// The rows of `v` (`count × k`) in place when they run along k, else copied contiguous.
    fn new(v: View<'a>, count: usize, k: usize) -> Self {
        if v.cs == 1 {
            return Self { data: v.data.into(), rs: v.rs, count, k };
        }
        let mut data = Vec::with_capacity(count * k);
        for r in 0..count {
            data.extend((0..k).map(|t| v.data[r * v.rs + t * v.cs]));
        }
        Self { data: data.into(), rs: k, count, k }
    }

    /// Row `r`, clamped to the last row (a group's rows past the end are computed and dropped).
    fn row(&self, r: usize) -> &[bf16] {
        let r = r.min(self.count - 1);
        &self.data[r * self.rs..r * self.rs + self.k]
    }
}

/// The packed operand: `[tile][pair][column]`, [`NR`] columns per tile.
struct Tiles {
    data: Vec<u32>,
    pairs: usize,
    cols: usize,
}

impl Tiles {
    /// Packs `v` (`k × cols`), a tile per task: reading two rows at a time when `v` runs along
    /// the columns, a column's pairs at a time when it runs along k.
    fn new(v: View, k: usize, cols: usize) -> Self {
        let pairs = k.div_ceil(2);
        let full = k / 2;
        let at = |t: usize, c: usize| v.data[t * v.rs + c * v.cs];
        let mut data = vec![0u32; cols.div_ceil(NR) * pairs * NR];
        data.par_chunks_mut(pairs * NR).enumerate().for_each(|(tile, dst)| {
            let (c0, w) = (tile * NR, NR.min(cols - tile * NR));
            if v.cs == 1 {
                for (p, dst) in dst.chunks_exact_mut(NR).enumerate() {
                    let lo = &v.data[2 * p * v.rs + c0..][..w];
                    if 2 * p + 1 < k {
                        let hi = &v.data[(2 * p + 1) * v.rs + c0..][..w];
                        for ((d, &l), &h) in dst.iter_mut().zip(lo).zip(hi) {
                            *d = pair(l, h);
                        }
                    } else {
                        for (d, &l) in dst.iter_mut().zip(lo) {
                            *d = pair(l, bf16::ZERO);
                        }
                    }
                }
            } else {
                for j in 0..w {
                    let c = c0 + j;
                    if v.rs == 1 {
                        let col = &v.data[c * v.cs..][..k];
                        for (p, two) in col.chunks_exact(2).enumerate() {
                            dst[p * NR + j] = pair(two[0], two[1]);
                        }
                    } else {
                        for p in 0..full {
                            dst[p * NR + j] = pair(at(2 * p, c), at(2 * p + 1, c));
                        }
                    }
                    if full < pairs {
                        dst[full * NR + j] = pair(at(k - 1, c), bf16::ZERO);
                    }
                }
            }
        });
        Self { data, pairs, cols }
    }

    /// Pairs `p0..p0 + np` of tile `tile`.
    fn tile(&self, tile: usize, p0: usize, np: usize) -> &[u32] {
        &self.data[(tile * self.pairs + p0) * NR..][..np * NR]
    }
}

/// Rows `r0..` of `rows · tiles`, as many as `out` holds (`out.len() / tiles.cols` of them),
/// rounded to bf16 into `out`.
#[cfg(target_arch = "x86_64")]
fn rows_times_tiles(rows: &Rows, r0: usize, tiles: &Tiles, out: &mut [bf16]) {
    let (k, n) = (rows.k, tiles.cols);
    let count = out.len() / n;
    let groups = count.div_ceil(MR);
    // The running sums, whole tiles wide: (groups · MR, COLUMNS_PER_PASS).
    let mut sums = vec![0f32; groups * MR * COLUMNS_PER_PASS];
    for c0 in (0..n).step_by(COLUMNS_PER_PASS) {
        let w = COLUMNS_PER_PASS.min(n - c0);
        for (bi, (k0, kb)) in blocks(k).enumerate() {
            let (p0, np) = (k0 / 2, kb.div_ceil(2));
            // The last pair of an odd k has one index: its other half is zero.
            let odd = kb % 2 == 1;
            for g in 0..groups {
                let group: [&[bf16]; MR] =
                    std::array::from_fn(|i| &rows.row(r0 + g * MR + i)[k0..k0 + kb]);
                for c in (0..w).step_by(NR) {
                    let b_t = tiles.tile((c0 + c) / NR, p0, np);
                    let s = &mut sums[g * MR * COLUMNS_PER_PASS + c..]
                        [..(MR - 1) * COLUMNS_PER_PASS + NR];
                    // SAFETY: the CPU has AVX-512 F, BW and BF16 (checked by `product`).
                    unsafe { tile_avx512bf16(&group, odd, b_t, s, bi == 0) };
                }
            }
        }
        for r in 0..count {
            // SAFETY: the CPU has AVX-512 F and BW (checked by `product`).
            unsafe { round_avx512(&mut out[r * n + c0..][..w], &sums[r * COLUMNS_PER_PASS..][..w]) };
        }
    }
}

/// `round` of every element, compiled for AVX-512 (integer operations: the same bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn round_avx512(out: &mut [bf16], src: &[f32]) {
    for (d, &x) in out.iter_mut().zip(src) {
        *d = round(x);
    }
}

/// One tile's sums: rows `a[i]` (one block of k each, an odd one ending in a lone index when
/// `odd`) times the block's pairs `b[p][j]`, each pair adding index 2p + 1 and then 2p
/// (`vdpbf16ps`), from zero; stored in `sums[i * COLUMNS_PER_PASS + j]` when `first`, added to
/// it otherwise.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bf16")]
unsafe fn tile_avx512bf16(a: &[&[bf16]; MR], odd: bool, b: &[u32], sums: &mut [f32], first: bool) {
    use std::arch::x86_64::{
        __m512, __m512bh, _mm512_add_ps, _mm512_dpbf16_ps, _mm512_loadu_ps, _mm512_loadu_si512,
        _mm512_set1_epi32, _mm512_setzero_ps, _mm512_storeu_ps,
    };
    let kb = a[0].len();
    let full = kb / 2;
    assert!(a.iter().all(|r| r.len() == kb) && b.len() >= kb.div_ceil(2) * NR && odd == (kb % 2 == 1));
    assert!(sums.len() >= (MR - 1) * COLUMNS_PER_PASS + NR);
    let rows: [*const u16; MR] = std::array::from_fn(|i| a[i].as_ptr() as *const u16);
    let mut acc: [[__m512; 2]; MR] = [[_mm512_setzero_ps(); 2]; MR];
    // One pair for every row: `$x(i)` is row i's pair, as `vdpbf16ps` reads it.
    macro_rules! step {
        ($p:expr, $x:expr) => {
            // SAFETY: $p < kb.div_ceil(2), so $p * NR + 32 <= b.len() (asserted above); the
            // reinterpretations are between 512-bit vectors.
            unsafe {
                let bv = b.as_ptr().add($p * NR);
                let b0: __m512bh = std::mem::transmute(_mm512_loadu_si512(bv as *const _));
                let b1: __m512bh = std::mem::transmute(_mm512_loadu_si512(bv.add(16) as *const _));
                for (i, acc) in acc.iter_mut().enumerate() {
                    let x: __m512bh = std::mem::transmute(_mm512_set1_epi32($x(i) as i32));
                    acc[0] = _mm512_dpbf16_ps(acc[0], x, b0);
                    acc[1] = _mm512_dpbf16_ps(acc[1], x, b1);
                }
            }
        };
    }
    for p in 0..full {
        // SAFETY: 2p + 1 < kb: both halves of the pair lie in each row.
        step!(p, |i: usize| (rows[i].add(2 * p) as *const u32).read_unaligned());
    }
    if odd {
        // SAFETY: kb - 1 is the rows' last index.
        step!(full, |i: usize| u32::from(*rows[i].add(kb - 1)));
    }
    for (i, acc) in acc.iter().enumerate() {
        // SAFETY: row i's 32 sums start at i * COLUMNS_PER_PASS < sums.len() - 31 (asserted).
        unsafe {
            let s = sums.as_mut_ptr().add(i * COLUMNS_PER_PASS);
            for (h, &v) in acc.iter().enumerate() {
                let d = s.add(16 * h);
                let v = if first { v } else { _mm512_add_ps(_mm512_loadu_ps(d), v) };
                _mm512_storeu_ps(d, v);
            }
        }
    }
}
