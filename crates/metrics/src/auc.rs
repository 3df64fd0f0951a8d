//! AUC-Judd and AUC-Borji exactly as LLada's `utils/sal_metrics.py` (spec
//! `gaze-metrics-and-data.md` §1.3, golden README "Exact conventions"), plus the MIT
//! benchmark's properly sorted AUC-Borji (`cvzoya/saliency`, `AUC_Borji.m`).
//!
//! Both reference AUCs work on `S = mm(P)` in float32, with float32 threshold
//! compares, ROC points rounded to 4 decimals, and a **stable sort by TP only**
//! before `np.trapz`. Fixations are `mm(G) ≥ float32(0.7 − 1e-6)`.
//!
//! Values of S are in [0, 1], so their float32 bit patterns order like the values;
//! AUC-Judd sorts and searches those `u32` keys.

use crate::distribution::FIXATION_THRESHOLD;
use crate::mt19937::NumpyLegacyRng;
use crate::numeric::{min_max, normalise_between, pairwise_sum, round4, trapz};
use crate::GazeMap;

/// A prediction prepared for both AUCs: `S = mm(P)` and the fixation mask of the GT.
#[derive(Debug, Clone)]
pub struct AucInputs {
    /// `mm(P)`, float32, row-major; NaN everywhere for a constant prediction.
    pub s: Vec<f32>,
    /// `mm(G) ≥ 0.7 − 1e-6`, row-major.
    pub fixated: Vec<bool>,
    /// Number of fixated pixels.
    pub nfix: usize,
    /// Whether `S` is the min-max map of a non-constant, NaN-free prediction. The
    /// reference asserts `max(S) == 1` in AUC-Judd and aborts the evaluation
    /// otherwise; both AUCs return NaN instead (the sample is skipped).
    pub valid: bool,
    /// Map width (pixels).
    pub width: usize,
    /// Map height (pixels).
    pub height: usize,
}

impl AucInputs {
    /// Normalises `pred` and thresholds `gt` once for both AUCs. The maps must have
    /// the same size (checked by the caller, [`crate::evaluate_pair`]).
    pub fn new(pred: &GazeMap, gt: &GazeMap) -> Self {
        let (lo, hi) = min_max(pred.values());
        let range = hi - lo;
        let s = normalise_between(pred.values(), lo, hi);
        let fixated = fixations(gt.values());
        let nfix = fixated.iter().map(|&f| f as usize).sum();
        Self {
            s,
            fixated,
            nfix,
            // max(S) = range / range is exactly 1 for a finite nonzero range, and NaN
            // otherwise (constant map, NaN or infinite values).
            valid: range.is_finite() && range > 0.0,
            width: pred.width(),
            height: pred.height(),
        }
    }
}

/// Fixation mask for the AUCs from the raw ground truth:
/// `mm(G) ≥ float32(0.7 − 1e-6)`, with `mm` in float32 exactly as the reference (an
/// all-zero GT gives 0/0 = NaN and therefore no fixation).
pub fn fixations(gt: &[f32]) -> Vec<bool> {
    let (lo, hi) = min_max(gt);
    normalise_between(gt, lo, hi)
        .into_iter()
        .map(|g| g >= FIXATION_THRESHOLD)
        .collect()
}

/// The points `(0,0), pts…, (1,1)` stable-sorted by TP only, integrated with
/// `np.trapz(tp, x=fp)`.
///
/// Quirk reproduced (LLada): sorting by TP alone keeps the input order inside a
/// group of equal TP, so FP may run backwards there and the trapezoid gains or loses
/// area. MIT's code never sorts: its thresholds already run in order.
fn tp_sorted_trapz(points: impl Iterator<Item = (f64, f64)>) -> f64 {
    let mut pts: Vec<(f64, f64)> = std::iter::once((0.0, 0.0))
        .chain(points)
        .chain(std::iter::once((1.0, 1.0)))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let tp: Vec<f64> = pts.iter().map(|p| p.0).collect();
    let fp: Vec<f64> = pts.iter().map(|p| p.1).collect();
    trapz(&tp, &fp)
}

/// AUC-Judd: thresholds are the distinct S values at fixations; negatives are all
/// non-fixated pixels; a block of tied values is one threshold (no MIT jitter).
/// 0.5 without fixations; NaN for a constant or NaN prediction.
pub fn auc_judd(inp: &AucInputs) -> f64 {
    if !inp.valid {
        return f64::NAN;
    }
    let n = inp.s.len();
    let mut fix_keys: Vec<u32> = inp
        .s
        .iter()
        .zip(&inp.fixated)
        .filter(|(_, &f)| f)
        .map(|(v, _)| v.to_bits())
        .collect();
    let nfix = fix_keys.len();
    fix_keys.sort_unstable();
    // Distinct thresholds (ascending) and, for each, the fixations with S ≥ t.
    let mut thresholds: Vec<u32> = Vec::new();
    let mut fix_ge: Vec<usize> = Vec::new();
    for (i, &k) in fix_keys.iter().enumerate() {
        if thresholds.last() != Some(&k) {
            thresholds.push(k);
            fix_ge.push(nfix - i);
        }
    }
    let all_ge = count_at_or_above(&inp.s, &thresholds);
    let (nfix_f, neg_f) = (nfix as f64, (n - nfix) as f64);
    let points = (0..thresholds.len()).map(|j| {
        let tp = fix_ge[j] as f64 / nfix_f;
        let fp = (all_ge[j] - fix_ge[j]) as f64 / neg_f;
        (round4(tp), round4(fp))
    });
    tp_sorted_trapz(points)
}

/// For ascending distinct keys `t`, the number of values with key ≥ each `t[j]`.
/// Each value is placed by a binary search inside a coarse table indexed by the
/// top 16 bits of its key, so the cost stays near one lookup per pixel.
fn count_at_or_above(s: &[f32], t: &[u32]) -> Vec<usize> {
    if t.is_empty() {
        return Vec::new();
    }
    // Keys of values in [0, 1] are ≤ 0x3F80_0000, so `key >> 16` ≤ 0x3F80.
    const BUCKETS: usize = (0x3F80_0000u32 >> 16) as usize + 2;
    let mut first = vec![0u32; BUCKETS + 1];
    for &k in t {
        first[(k >> 16) as usize + 1] += 1;
    }
    for b in 1..first.len() {
        first[b] += first[b - 1];
    }
    // hist[i] = number of values with exactly i thresholds ≤ value.
    let mut hist = vec![0usize; t.len() + 1];
    for &v in s {
        let k = v.to_bits();
        let b = ((k >> 16) as usize).min(BUCKETS - 1);
        let (lo, hi) = (first[b] as usize, first[b + 1] as usize);
        // Mostly zero or one threshold share a bucket: skip the search then.
        let pos = match hi - lo {
            0 => lo,
            1 => lo + (t[lo] <= k) as usize,
            _ => lo + t[lo..hi].partition_point(|&x| x <= k),
        };
        hist[pos] += 1;
    }
    // Values ≥ t[j] are those with more than j thresholds ≤ them.
    let mut out = vec![0usize; t.len()];
    let mut acc = 0;
    for j in (0..t.len()).rev() {
        acc += hist[j + 1];
        out[j] = acc;
    }
    out
}

/// The nine AUC-Borji thresholds 0.1 … 0.9 as the float32 values they are compared
/// as (0.7 becomes 0.69999999).
fn borji_thresholds() -> [f32; 9] {
    std::array::from_fn(|j| ((j + 1) as f64 / 10.0) as f32)
}

/// The pixel the reference reads for a drawn integer `k`: row `(k mod H) − 1`
/// (Python wraps −1 to the last row) and column `⌊k / H⌋`, i.e. a bijection onto
/// the pixels. Shifts and masks when H is a power of two (256 for W3DA maps).
#[derive(Debug, Clone, Copy)]
struct DrawToPixel {
    width: usize,
    height: usize,
    /// `log2(height)` when the height is a power of two.
    shift: Option<u32>,
}

impl DrawToPixel {
    /// `table` (row-major, one entry per pixel) rearranged into draw order: entry
    /// `k` is the entry of `self.pixel(k)`. A tiled transpose, so that both sides
    /// stay in cache.
    fn reorder(&self, table: &[u8]) -> Vec<u8> {
        const TILE: usize = 16;
        let (w, h) = (self.width, self.height);
        let mut out = vec![0u8; w * h];
        for c0 in (0..w).step_by(TILE) {
            for r0 in (0..h).step_by(TILE) {
                for c in c0..(c0 + TILE).min(w) {
                    for r in r0..(r0 + TILE).min(h) {
                        let row = if r == 0 { h - 1 } else { r - 1 };
                        out[c * h + r] = table[row * w + c];
                    }
                }
            }
        }
        out
    }

    fn new(width: usize, height: usize) -> Self {
        let shift = height.is_power_of_two().then(|| height.trailing_zeros());
        Self {
            width,
            height,
            shift,
        }
    }

    #[inline(always)]
    fn pixel(&self, k: usize) -> usize {
        let (r, col) = match self.shift {
            Some(sh) => (k & (self.height - 1), k >> sh),
            None => (k % self.height, k / self.height),
        };
        let row = if r == 0 { self.height - 1 } else { r - 1 };
        row * self.width + col
    }
}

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
    let (w, h, n) = (inp.width, inp.height, inp.s.len());
    debug_assert_eq!(n, w * h);
    // How many thresholds each pixel passes with the FP compare (LLada: strict >,
    // MIT: ≥), and with the TP compare (≥ for both).
    let thresholds: Vec<f64> = match flavour {
        BorjiFlavour::Benchmark => borji_thresholds().iter().map(|&t| t as f64).collect(),
        BorjiFlavour::Mit => (0..=10).map(|j| j as f64 * 0.1).collect(),
    };
    let levels = thresholds.len();
    let benchmark_t = borji_thresholds();
    let mit_t: [f64; 11] = std::array::from_fn(|j| j as f64 * 0.1);
    // How many thresholds a value passes with the FP compare. LLada: float32 `>`
    // against float32(t), exactly as the reference; MIT: float64 `≥`. Fixed-size
    // arrays, so the count unrolls.
    let fp_bin = |v: f32| -> u8 {
        match flavour {
            BorjiFlavour::Benchmark => benchmark_t.iter().map(|&t| (v > t) as u8).sum(),
            BorjiFlavour::Mit => mit_t.iter().map(|&t| (v as f64 >= t) as u8).sum(),
        }
    };
    let to_pixel = DrawToPixel::new(w, h);
    // With many draws a bin table in draw order pays off; with few, classify each
    // draw where it lands.
    let table: Option<Vec<u8>> = (nfix * splits >= n / 4).then(|| {
        let by_pixel: Vec<u8> = inp.s.iter().map(|&v| fp_bin(v)).collect();
        to_pixel.reorder(&by_pixel)
    });
    let mut fix_hist = vec![0usize; levels + 1];
    for (&v, _) in inp.s.iter().zip(&inp.fixated).filter(|(_, &f)| f) {
        fix_hist[thresholds.iter().filter(|&&t| v as f64 >= t).count()] += 1;
    }
    // Counts "passing threshold j" are the histogram mass above bin j.
    let rate =
        |hist: &[usize], j: usize| hist[j + 1..=levels].iter().sum::<usize>() as f64 / nfix as f64;
    let rounding = |x: f64| match flavour {
        BorjiFlavour::Benchmark => round4(x),
        BorjiFlavour::Mit => x,
    };
    let tp: Vec<f64> = (0..levels).map(|j| rounding(rate(&fix_hist, j))).collect();

    let mut out = Vec::with_capacity(splits);
    for _ in 0..splits {
        // Four interleaved histograms keep consecutive increments of the same bin
        // from waiting on each other.
        let mut partial = [[0u32; 16]; 4];
        rng.draw_blocks(n as u64, nfix, |block| match &table {
            Some(bin) => {
                let quads = block.chunks_exact(4);
                let rest = quads.remainder();
                for q in quads {
                    for l in 0..4 {
                        partial[l][(bin[q[l] as usize] & 15) as usize] += 1;
                    }
                }
                for &k in rest {
                    partial[0][(bin[k as usize] & 15) as usize] += 1;
                }
            }
            None => {
                for &k in block {
                    partial[0][(fp_bin(inp.s[to_pixel.pixel(k as usize)]) & 15) as usize] += 1;
                }
            }
        });
        let hist: Vec<usize> = (0..16)
            .map(|b| partial.iter().map(|p| p[b] as usize).sum())
            .collect();
        let fp: Vec<f64> = (0..levels).map(|j| rounding(rate(&hist, j))).collect();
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
