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
use crate::numeric::{pairwise_sum, round4, trapz};

/// A prediction prepared for both AUCs: `S = mm(P)` and the fixation mask of the GT.
#[derive(Debug)]
pub struct AucInputs<'a> {
    /// `mm(P)`, float32, row-major; NaN everywhere for a constant prediction.
    pub s: &'a [f32],
    /// `mm(G) ≥ 0.7 − 1e-6`, row-major.
    pub fixated: &'a [bool],
    /// Map width (pixels).
    pub width: usize,
    /// Map height (pixels).
    pub height: usize,
}

impl AucInputs<'_> {
    /// Whether `S` is the min-max map of a non-constant, NaN-free prediction. The
    /// reference asserts `max(S) == 1` in AUC-Judd and aborts the evaluation otherwise;
    /// we return NaN for both AUCs instead (the sample is skipped).
    fn prediction_is_valid(&self) -> bool {
        self.s.iter().fold(f32::NEG_INFINITY, |m, &v| {
            if v.is_nan() || m.is_nan() {
                f32::NAN
            } else {
                m.max(v)
            }
        }) == 1.0
    }

    fn fixation_count(&self) -> usize {
        self.fixated.iter().filter(|&&f| f).count()
    }
}

/// Fixation mask for the AUCs: `mm(G) ≥ float32(0.7 − 1e-6)` (an all-zero GT gives
/// NaN and therefore no fixation).
pub fn fixations(gt_minmax: &[f32]) -> Vec<bool> {
    gt_minmax.iter().map(|&g| g >= FIXATION_THRESHOLD).collect()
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
    if !inp.prediction_is_valid() {
        return f64::NAN;
    }
    let n = inp.s.len();
    let mut fix_keys: Vec<u32> = inp
        .s
        .iter()
        .zip(inp.fixated)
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
    let all_ge = count_at_or_above(inp.s, &thresholds);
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
        let within = t[lo..hi].partition_point(|&x| x <= k);
        hist[lo + within] += 1;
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
/// (Python wraps −1 to the last row) and column `⌊k / H⌋`.
#[inline]
fn reference_pixel(k: usize, width: usize, height: usize) -> usize {
    let row = (k % height + height - 1) % height;
    let col = k / height;
    row * width + col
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
    let nfix = inp.fixation_count();
    if nfix == 0 || splits == 0 || !inp.prediction_is_valid() {
        return f64::NAN;
    }
    if flavour == BorjiFlavour::Mit && nfix <= 1 {
        return f64::NAN;
    }
    let (w, h, n) = (inp.width, inp.height, inp.s.len());
    let levels = match flavour {
        BorjiFlavour::Benchmark => 9,
        BorjiFlavour::Mit => 11,
    };
    // bin[k] = how many thresholds the value read for draw k passes (FP compare).
    let thresholds = borji_thresholds();
    let mit_thresholds: [f64; 11] = std::array::from_fn(|j| j as f64 * 0.1);
    let pass_count = |v: f32| -> u8 {
        match flavour {
            BorjiFlavour::Benchmark => thresholds.iter().filter(|&&t| v > t).count() as u8,
            BorjiFlavour::Mit => mit_thresholds.iter().filter(|&&t| v as f64 >= t).count() as u8,
        }
    };
    let bin: Vec<u8> = (0..n)
        .map(|k| pass_count(inp.s[reference_pixel(k, w, h)]))
        .collect();
    // TP per threshold, identical for every split.
    let mut fix_pass = vec![0usize; levels + 1];
    for (&v, &f) in inp.s.iter().zip(inp.fixated) {
        if f {
            let c = match flavour {
                BorjiFlavour::Benchmark => thresholds.iter().filter(|&&t| v >= t).count(),
                BorjiFlavour::Mit => pass_count(v) as usize,
            };
            fix_pass[c] += 1;
        }
    }
    let at_or_above = |hist: &[usize], j: usize| hist[j + 1..].iter().sum::<usize>();
    let nfix_f = nfix as f64;
    let tp: Vec<f64> = (0..levels)
        .map(|j| at_or_above(&fix_pass, j) as f64 / nfix_f)
        .collect();

    // Each split draws its nfix integers in turn.
    let mut hist = vec![[0usize; 12]; splits];
    for split_hist in hist.iter_mut() {
        for _ in 0..nfix {
            split_hist[bin[rng.below(n as u64) as usize] as usize] += 1;
        }
    }
    let aucs: Vec<f64> = hist
        .iter()
        .map(|split_hist| {
            let fp = (0..levels).map(|j| at_or_above(&split_hist[..=levels], j) as f64 / nfix_f);
            match flavour {
                BorjiFlavour::Benchmark => {
                    tp_sorted_trapz(tp.iter().zip(fp).map(|(&t, f)| (round4(t), round4(f))))
                }
                BorjiFlavour::Mit => {
                    // Thresholds descending: TP and FP both rise, no sort needed.
                    let mut tps = vec![0.0];
                    let mut fps = vec![0.0];
                    for (t, f) in tp.iter().zip(fp).rev() {
                        tps.push(*t);
                        fps.push(f);
                    }
                    tps.push(1.0);
                    fps.push(1.0);
                    trapz(&tps, &fps)
                }
            }
        })
        .collect();
    pairwise_sum(&aucs) / splits as f64
}
