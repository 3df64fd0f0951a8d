//! FocusDrive patch (patches/candle-core/PATCH.md, `bf16_convert.diff`): bf16 ↔ f32 conversions
//! of a tensor in one vectorised pass, on rayon's pool when the tensor is large.
//!
//! Upstream converts element by element through `half`'s functions, whose branches (a NaN test,
//! a rounding test) keep the loop scalar; a bf16 model on the CPU converts at every softmax, norm
//! and activation that computes in f32, so on a Qwen3-VL image prefill the conversions took a
//! sixth of the time. [`widen`] and [`round`] compute `half`'s bits without branches.
//!
//! What it is not: a change of any value. Strided layouts keep upstream's element-by-element map
//! (with the same functions).

use super::utils::unary_map;
use crate::Layout;
use half::bf16;
use rayon::prelude::*;
use std::mem::MaybeUninit;

/// Elements per task of a parallel conversion (256 KiB of f32).
const CHUNK: usize = 1 << 16;

/// bf16 → f32 as `bf16::to_f32`: exact, a NaN made quiet; without branches, so that a loop of it
/// is vectorised (`candle_core::cpu_backend::widen_bf16`).
#[inline(always)]
pub fn widen(x: bf16) -> f32 {
    let b = u32::from(x.to_bits());
    let quiet = if b & 0x7fff > 0x7f80 { b | 0x40 } else { b };
    f32::from_bits(quiet << 16)
}

/// f32 → bf16 as `bf16::from_f32`: to nearest, ties to even, a NaN kept quiet; without branches
/// (`candle_core::cpu_backend::round_to_bf16`).
#[inline(always)]
pub fn round(x: f32) -> bf16 {
    let b = x.to_bits();
    let nearest = b.wrapping_add(0x7fff + ((b >> 16) & 1)) >> 16;
    let quiet_nan = (b >> 16) | 0x40;
    bf16::from_bits((if b & 0x7fff_ffff > 0x7f80_0000 { quiet_nan } else { nearest }) as u16)
}

/// The tensor `vs` (`layout`) widened to f32.
pub(super) fn to_f32(vs: &[bf16], layout: &Layout) -> Vec<f32> {
    match layout.contiguous_offsets() {
        Some((start, end)) => map(&vs[start..end], widen),
        None => unary_map(vs, layout, widen),
    }
}

/// The tensor `vs` (`layout`) rounded to bf16.
pub(super) fn to_bf16(vs: &[f32], layout: &Layout) -> Vec<bf16> {
    match layout.contiguous_offsets() {
        Some((start, end)) => map(&vs[start..end], round),
        None => unary_map(vs, layout, round),
    }
}

/// `f` of every element of `src`, chunks of [`CHUNK`] in parallel.
fn map<T: Copy + Sync, U: Send>(src: &[T], f: impl Fn(T) -> U + Sync) -> Vec<U> {
    let mut out: Vec<U> = Vec::with_capacity(src.len());
    let convert = |(dst, src): (&mut [MaybeUninit<U>], &[T])| {
        for (d, &s) in dst.iter_mut().zip(src) {
            d.write(f(s));
        }
    };
    let dst = &mut out.spare_capacity_mut()[..src.len()];
    if src.len() > CHUNK {
        dst.par_chunks_mut(CHUNK)
            .zip(src.par_chunks(CHUNK))
            .for_each(convert);
    } else {
        convert((dst, src));
    }
    // SAFETY: the loops above wrote each of the first src.len() elements.
    unsafe { out.set_len(src.len()) };
    out
}
