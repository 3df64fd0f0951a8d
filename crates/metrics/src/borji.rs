//! AUC-Borji exactly as LLada's `utils/sal_metrics.py` (spec
//! `gaze-metrics-and-data.md` §1.3), and the MIT benchmark's properly sorted
//! `AUC_Borji.m` (`cvzoya/saliency`), on the [`AucInputs`] both AUCs share.
//!
//! Each split draws as many pixels as there are fixations with NumPy's exact
//! `randint` stream, so the cost is per draw (100 × nfix of them per map). A draw
//! only needs the bin of its pixel (how many thresholds S passes there): the bins
//! are tabulated once per map, the drawn integers are turned into pixel indices a
//! generator block at a time (a loop that vectorises), and the bins are counted
//! as one-hot bit fields of a `u64`, so that no counter in memory waits on the
//! previous draw's.

use crate::auc::{tp_sorted_trapz, AucInputs};
use crate::mt19937::NumpyLegacyRng;
use crate::numeric::{pairwise_sum, round4, trapz};
use focusdrive_simd::wide_fn;

/// How AUC-Borji orders and compares its ROC points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BorjiFlavour {
    /// LLada's: thresholds 0.1…0.9, TP with ≥, FP with strict >, 4-decimal rounding,
    /// stable sort by TP only (which inflates poor predictions).
    Benchmark,
    /// MIT `AUC_Borji.m`: thresholds `0:0.1:max` descending, ≥ for both, no rounding,
    /// points in threshold order (properly sorted); NaN with ≤ 1 fixation.
    Mit,
}

/// The ROC data of one AUC-Borji call, thresholds ascending. For the benchmark
/// flavour the values are the reference's 4-decimal ones.
#[derive(Debug, Clone, PartialEq)]
pub struct BorjiRun {
    /// TP per threshold (the same for every split).
    pub tp: Vec<f64>,
    /// Per split: FP per threshold, and the split's area.
    pub splits: Vec<(Vec<f64>, f64)>,
}

/// Most thresholds of a flavour (MIT's 0, 0.1, …, 1).
const MAX_LEVELS: usize = 11;

/// A flavour's `levels` thresholds, ascending, each as the least float32 S that
/// passes it, with the TP compare and with the FP compare (padded with +∞, which
/// no S passes).
#[derive(Debug, Clone, Copy)]
struct Cuts {
    levels: usize,
    tp: [f32; MAX_LEVELS],
    fp: [f32; MAX_LEVELS],
}

impl Cuts {
    fn new(flavour: BorjiFlavour) -> Self {
        let mut cuts = Self {
            levels: 0,
            tp: [f32::INFINITY; MAX_LEVELS],
            fp: [f32::INFINITY; MAX_LEVELS],
        };
        match flavour {
            BorjiFlavour::Benchmark => {
                // LLada: float32 compares against float32(0.1 … 0.9) (0.7 becomes
                // 0.69999999); TP `S ≥ t`, FP `S > t`, i.e. S ≥ the next float32.
                cuts.levels = 9;
                for j in 0..cuts.levels {
                    let t = ((j + 1) as f64 / 10.0) as f32;
                    cuts.tp[j] = t;
                    cuts.fp[j] = f32::from_bits(t.to_bits() + 1);
                }
            }
            BorjiFlavour::Mit => {
                // MIT: float64 `S ≥ j · 0.1` for both.
                cuts.levels = MAX_LEVELS;
                for j in 0..cuts.levels {
                    let t = j as f64 * 0.1;
                    let c = t as f32;
                    let c = if (c as f64) < t {
                        f32::from_bits(c.to_bits() + 1)
                    } else {
                        c
                    };
                    (cuts.tp[j], cuts.fp[j]) = (c, c);
                }
            }
        }
        cuts
    }

    /// How many FP thresholds `v` passes.
    #[inline(always)]
    fn fp_bin(&self, v: f32) -> u8 {
        self.fp[..self.levels].iter().map(|&c| (v >= c) as u8).sum()
    }
}

wide_fn! {
    /// `fp_bin(v) · scale` of every pixel, eight at a time (so that the compares
    /// vectorise across pixels).
    fn fp_bins_scaled(cuts: &Cuts, s: &[f32], scale: u8) -> Vec<u8> {
        const CHUNK: usize = 8;
        let mut out = vec![0u8; s.len()];
        let chunks = s.chunks_exact(CHUNK);
        let done = s.len() - chunks.remainder().len();
        for (o, v) in out.chunks_exact_mut(CHUNK).zip(chunks) {
            // All MAX_LEVELS cuts (the unused ones are +∞): a fixed count unrolls.
            // Counted in float32 lanes that start at 2²³, where one unit is the last
            // place, so the count · scale (at most 55) is the low byte of the bits.
            // (Integer lanes would be narrowed to bytes, two packs per compare.)
            const ULP_ONE: f32 = 8_388_608.0;
            let step = scale as f32;
            let mut acc = [ULP_ONE; CHUNK];
            for c in cuts.fp {
                for l in 0..CHUNK {
                    acc[l] += if v[l] >= c { step } else { 0.0 };
                }
            }
            for l in 0..CHUNK {
                o[l] = acc[l].to_bits() as u8;
            }
        }
        for (o, &v) in out[done..].iter_mut().zip(&s[done..]) {
            *o = cuts.fp_bin(v) * scale;
        }
        out
    }
}

/// The pixel the reference reads for a drawn integer `k`: row `(k mod H) − 1`
/// (Python wraps −1 to the last row) and column `⌊k / H⌋`, i.e. a bijection onto
/// the pixels. Shifts and masks when H is a power of two (256 for W3DA maps).
#[derive(Debug, Clone, Copy)]
struct DrawToPixel {
    width: u32,
    height: u32,
    /// `log2(height)` when the height is a power of two.
    shift: Option<u32>,
}

impl DrawToPixel {
    fn new(width: usize, height: usize) -> Self {
        let shift = height.is_power_of_two().then(|| height.trailing_zeros());
        Self {
            width: width as u32,
            height: height as u32,
            shift,
        }
    }

    /// The row-major pixel index of each draw in `ks`, into `out`.
    fn pixels(&self, ks: &[u32], out: &mut [u32]) {
        match self.shift {
            Some(shift) => pixels_pow2(ks, out, self.width, self.height, shift),
            None => {
                let (w, h) = (self.width, self.height);
                for (o, &k) in out.iter_mut().zip(ks) {
                    let r = k % h;
                    let row = if r == 0 { h - 1 } else { r - 1 };
                    *o = row * w + k / h;
                }
            }
        }
    }
}

wide_fn! {
    /// [`DrawToPixel::pixels`] for a height `h = 2^shift`: `(k mod H) − 1`, wrapped,
    /// is `(k − 1) mod H`.
    fn pixels_pow2(ks: &[u32], out: &mut [u32], w: u32, h: u32, shift: u32) {
        for (o, &k) in out.iter_mut().zip(ks) {
            *o = (k.wrapping_sub(1) & (h - 1)) * w + (k >> shift);
        }
    }
}

/// Counts the bins of drawn pixels: bin b adds `1 << (b · width)` to a `u64` of
/// `levels + 1` fields, flushed into the counts before a field can overflow.
struct BinCounter {
    to_pixel: DrawToPixel,
    /// Pixel indices of the current block.
    pixels: Vec<u32>,
    levels: usize,
    width: u32,
}

impl BinCounter {
    fn new(inp: &AucInputs, levels: usize) -> Self {
        Self {
            to_pixel: DrawToPixel::new(inp.width, inp.height),
            pixels: vec![0; NumpyLegacyRng::BLOCK],
            levels,
            width: 64 / (levels as u32 + 1),
        }
    }

    /// Adds the bins of the drawn integers `block` to `counts`; `offset(i)` is
    /// `bin · width` of pixel `i`.
    #[inline(always)]
    fn count(
        &mut self,
        block: &[u32],
        offset: impl Fn(usize) -> u8,
        counts: &mut [usize; MAX_LEVELS + 1],
    ) {
        let idx = &mut self.pixels[..block.len()];
        self.to_pixel.pixels(block, idx);
        let field = (1u64 << self.width) - 1;
        for run in idx.chunks(field as usize) {
            let packed = run
                .iter()
                .fold(0u64, |acc, &i| acc + (1u64 << offset(i as usize)));
            for (b, c) in counts[..=self.levels].iter_mut().enumerate() {
                *c += ((packed >> (b as u32 * self.width)) & field) as usize;
            }
        }
    }
}

/// AUC-Borji over `splits` random splits, each drawing as many pixels as there are
/// fixations, uniformly with replacement from **all** pixels, with NumPy's legacy
/// `randint` on `rng` (split after split, nfix draws each, in the order the
/// reference consumes its stream). NaN without fixations or for a constant or NaN
/// prediction.
///
/// The reference never seeds NumPy's global generator; seeding `rng` as
/// `np.random.seed(s)` reproduces a reference call made right after that seed.
pub fn auc_borji(
    inp: &AucInputs,
    flavour: BorjiFlavour,
    splits: usize,
    rng: &mut NumpyLegacyRng,
) -> f64 {
    match auc_borji_run(inp, flavour, splits, rng) {
        Some(run) => {
            let aucs: Vec<f64> = run.splits.iter().map(|(_, auc)| *auc).collect();
            pairwise_sum(&aucs) / splits as f64
        }
        None => f64::NAN,
    }
}

/// [`auc_borji`] with its ROC points; `None` where the metric is NaN. Consumes `rng`
/// only when the metric is defined.
pub fn auc_borji_run(
    inp: &AucInputs,
    flavour: BorjiFlavour,
    splits: usize,
    rng: &mut NumpyLegacyRng,
) -> Option<BorjiRun> {
    let nfix = inp.nfix;
    let too_few = match flavour {
        BorjiFlavour::Benchmark => nfix == 0,
        BorjiFlavour::Mit => nfix <= 1,
    };
    if too_few || splits == 0 || !inp.valid {
        return None;
    }
    let n = inp.s.len();
    debug_assert_eq!(n, inp.width * inp.height);
    let cuts = Cuts::new(flavour);
    let levels = cuts.levels;
    let rounding = |x: f64| match flavour {
        BorjiFlavour::Benchmark => round4(x),
        BorjiFlavour::Mit => x,
    };
    let tp: Vec<f64> = cuts.tp[..levels]
        .iter()
        .map(|&c| rounding(inp.fixations_at_or_above(c) as f64 / nfix as f64))
        .collect();

    // With many draws, a table of every pixel's bin (as its field offset) pays off;
    // with few, each draw is classified where it lands.
    let mut counter = BinCounter::new(inp, levels);
    let scale = counter.width as u8;
    let table = (nfix * splits >= n / 4).then(|| fp_bins_scaled(&cuts, &inp.s, scale));
    let mut out = Vec::with_capacity(splits);
    for _ in 0..splits {
        let mut counts = [0usize; MAX_LEVELS + 1];
        match &table {
            Some(table) => {
                let t = table.as_slice();
                rng.draw_blocks(n as u64, nfix, |block| {
                    counter.count(block, |i| t[i], &mut counts)
                })
            }
            None => rng.draw_blocks(n as u64, nfix, |block| {
                counter.count(block, |i| cuts.fp_bin(inp.s[i]) * scale, &mut counts)
            }),
        }
        // Draws passing threshold j are those in bins above j.
        let fp: Vec<f64> = (0..levels)
            .map(|j| rounding(counts[j + 1..=levels].iter().sum::<usize>() as f64 / nfix as f64))
            .collect();
        let auc = match flavour {
            BorjiFlavour::Benchmark => tp_sorted_trapz(tp.iter().copied().zip(fp.iter().copied())),
            BorjiFlavour::Mit => {
                // Thresholds descending: TP and FP both rise; MIT never sorts.
                let tps: Vec<f64> = std::iter::once(0.0)
                    .chain(tp.iter().rev().copied())
                    .chain([1.0])
                    .collect();
                let fps: Vec<f64> = std::iter::once(0.0)
                    .chain(fp.iter().rev().copied())
                    .chain([1.0])
                    .collect();
                trapz(&tps, &fps)
            }
        };
        out.push((fp, auc));
    }
    Some(BorjiRun { tp, splits: out })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bin_table_matches_single_bins() {
        let s: Vec<f32> = (0..203)
            .map(|i| i as f32 / 202.0)
            .chain([0.1, 0.7])
            .collect();
        for flavour in [BorjiFlavour::Benchmark, BorjiFlavour::Mit] {
            let cuts = Cuts::new(flavour);
            let table = fp_bins_scaled(&cuts, &s, 5);
            for (&v, &b) in s.iter().zip(&table) {
                assert_eq!(b, cuts.fp_bin(v) * 5, "{flavour:?} {v}");
            }
        }
        // LLada's strict `S > t` against float32(0.7) = 0.69999999.
        let cuts = Cuts::new(BorjiFlavour::Benchmark);
        assert_eq!(cuts.fp_bin(0.7f64 as f32), 6);
        assert_eq!(cuts.fp_bin(f32::from_bits((0.7f32).to_bits() + 1)), 7);
    }

    #[test]
    fn draws_map_to_the_same_pixels_for_any_height() {
        let ks: Vec<u32> = (0..512).collect();
        let (mut fast, mut general) = (vec![0; 512], vec![0; 512]);
        DrawToPixel::new(32, 16).pixels(&ks, &mut fast);
        let plain = DrawToPixel {
            shift: None,
            ..DrawToPixel::new(32, 16)
        };
        plain.pixels(&ks, &mut general);
        assert_eq!(fast, general);
        // k = 0 reads the last row (Python's index −1), column 0.
        assert_eq!(fast[0], 15 * 32);
    }
}
