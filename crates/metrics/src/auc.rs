//! AUC-Judd exactly as LLada's `utils/sal_metrics.py` (spec
//! `gaze-metrics-and-data.md` §1.3, golden README "Exact conventions"), and the
//! [`AucInputs`] it shares with AUC-Borji (`borji.rs`).
//!
//! Both reference AUCs work on `S = mm(P)` in float32, with float32 threshold
//! compares, ROC points rounded to 4 decimals, and a **stable sort by TP only**
//! before `np.trapz`. Fixations are `mm(G) ≥ float32(0.7 − 1e-6)`.
//!
//! Values of S are in [0, 1], so their float32 bit patterns order like the values;
//! AUC-Judd sorts and searches those `u32` keys.

use crate::distribution::{PairSummary, FIXATION_THRESHOLD};
use crate::lanes::{zip_lanes, Sum8, LANES};
use crate::numeric::{normalise_between, round4, trapz};
use crate::GazeMap;
use focusdrive_simd::wide_fn;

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
    /// The float32 bit patterns of S at the fixations, ascending (they order like
    /// the values: S ∈ [0, 1] where valid).
    fix_keys: Vec<u32>,
    /// `Σ S` in float64 (eight lanes), which the benchmark SIM divides by.
    pub(crate) s_sum: f64,
}

impl AucInputs {
    /// Normalises `pred` and thresholds `gt` once for both AUCs. The maps must have
    /// the same size (checked by the caller, [`crate::evaluate_pair`]).
    pub fn new(pred: &GazeMap, gt: &GazeMap) -> Self {
        Self::with_summary(pred, gt, &PairSummary::new(pred.values(), gt.values()))
    }

    /// [`Self::new`] with both maps' extrema already taken.
    pub(crate) fn with_summary(pred: &GazeMap, gt: &GazeMap, summary: &PairSummary) -> Self {
        let (lo, hi) = summary.pred_range;
        let range = hi - lo;
        let (s, fixated, nfix, s_sum) = normalise_pass(pred.values(), gt.values(), summary);
        // Every key is written (the slot after the last fixation takes the rest),
        // and kept where fixated: no branch.
        let mut fix_keys = vec![0u32; nfix + 1];
        let mut kept = 0;
        for (v, &f) in s.iter().zip(&fixated) {
            fix_keys[kept] = v.to_bits();
            kept += f as usize;
        }
        fix_keys.truncate(nfix);
        fix_keys.sort_unstable();
        Self {
            s_sum,
            nfix,
            fix_keys,
            s,
            fixated,
            // max(S) = range / range is exactly 1 for a finite nonzero range, and NaN
            // otherwise (constant map, NaN or infinite values).
            valid: range.is_finite() && range > 0.0,
            width: pred.width(),
            height: pred.height(),
        }
    }

    /// How many fixations have S ≥ `cut` (a float32 compare, as the reference's).
    pub(crate) fn fixations_at_or_above(&self, cut: f32) -> usize {
        self.fix_keys
            .iter()
            .filter(|&&k| f32::from_bits(k) >= cut)
            .count()
    }
}

/// Fixation mask for the AUCs from the raw ground truth:
/// `mm(G) ≥ float32(0.7 − 1e-6)`, with `mm` in float32 exactly as the reference (an
/// all-zero GT gives 0/0 = NaN and therefore no fixation).
pub fn fixations(gt: &[f32]) -> Vec<bool> {
    let (lo, hi) = crate::numeric::min_max(gt);
    fixations_between(gt, lo, hi)
}

/// Whether `g` is a fixation in a GT of extrema `(lo, hi)`.
#[inline(always)]
fn is_fixation(g: f32, (lo, hi): (f32, f32)) -> bool {
    (g - lo) / (hi - lo) >= FIXATION_THRESHOLD
}

/// [`fixations`] for a `(lo, hi)` already taken.
fn fixations_between(gt: &[f32], lo: f32, hi: f32) -> Vec<bool> {
    gt.iter().map(|&g| is_fixation(g, (lo, hi))).collect()
}

wide_fn! {
    /// `S = mm(P)`, the fixation mask, the number of fixations and `Σ S` (float64,
    /// eight lanes).
    fn normalise_pass(
        pred: &[f32],
        gt: &[f32],
        summary: &PairSummary,
    ) -> (Vec<f32>, Vec<bool>, usize, f64) {
        let (lo, hi) = summary.pred_range;
        let s = normalise_between(pred, lo, hi);
        let fixated: Vec<bool> = gt.iter().map(|&g| is_fixation(g, summary.gt_range)).collect();
        let nfix = fixated.iter().map(|&f| f as usize).sum();
        let mut total = Sum8::default();
        zip_lanes(&s, &s, |l, v, _| total.add(l, v as f64));
        (s, fixated, nfix, total.total())
    }
}

/// The points `(0,0), pts…, (1,1)` stable-sorted by TP only, integrated with
/// `np.trapz(tp, x=fp)`.
///
/// Quirk reproduced (LLada): sorting by TP alone keeps the input order inside a
/// group of equal TP, so FP may run backwards there and the trapezoid gains or loses
/// area. MIT's code never sorts: its thresholds already run in order.
pub(crate) fn tp_sorted_trapz(points: impl Iterator<Item = (f64, f64)>) -> f64 {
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
    let (n, nfix) = (inp.s.len(), inp.nfix);
    // Distinct thresholds (ascending) and, for each, the fixations with S ≥ t.
    let mut thresholds: Vec<u32> = Vec::new();
    let mut fix_ge: Vec<usize> = Vec::new();
    for (i, &k) in inp.fix_keys.iter().enumerate() {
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

/// For ascending distinct keys `t` (of values in [0, 1]), the number of values of
/// `s` with key ≥ each `t[j]`.
///
/// Each value's rank among the thresholds is looked up in a table of buckets
/// (equal value ranges from `t[0]` to the last threshold, as narrow as the
/// closest thresholds lie apart; any monotone bucketing is exact): a bucket holding
/// at most one threshold (all, up to rounding) needs one compare, a fuller one a
/// binary search. The ranks are counted in eight interleaved histograms, so that
/// runs of equal ranks (flat regions) do not wait on one counter.
///
/// Values of S are in [0, 1] (the caller checks [`AucInputs::valid`]), so their
/// float32 bit patterns order like the values.
fn count_at_or_above(s: &[f32], t: &[u32]) -> Vec<usize> {
    const MULTI: u32 = 1 << 31;
    let (Some(&base), Some(&top)) = (t.first(), t.last()) else {
        return Vec::new();
    };
    let (lo, hi) = (f32::from_bits(base), f32::from_bits(top));
    // Buckets as wide as the closest two thresholds lie apart, so that (up to
    // rounding) each holds at most one; at most 2^16 of them.
    const MAX_BUCKETS: f32 = 65_536.0;
    let gap = t
        .windows(2)
        .map(|w| f32::from_bits(w[1]) - f32::from_bits(w[0]))
        .fold(hi - lo, f32::min);
    let scale = if hi > lo {
        (1.0 / gap).min(MAX_BUCKETS / (hi - lo))
    } else {
        0.0
    };
    let last = (((hi - lo) * scale) as usize).min(MAX_BUCKETS as usize);
    // Saturating casts keep it monotone: below `lo` is bucket 0.
    let bucket = |v: f32| (((v - lo) * scale) as usize).min(last);
    // first[b]: index of the first threshold in bucket b or above, MULTI-flagged when
    // bucket b holds two or more; first[last + 1] = t.len().
    let mut first = vec![0u32; last + 2];
    for &k in t {
        first[bucket(f32::from_bits(k)) + 1] += 1;
    }
    for b in 0..=last {
        let count = first[b + 1];
        first[b + 1] = (first[b] & !MULTI) + count;
        if count >= 2 {
            first[b] |= MULTI;
        }
    }
    // t with a sentinel: an empty bucket's first threshold lies in a later bucket,
    // above every key of this one, so the single compare gives the right rank.
    let padded: Vec<u32> = t.iter().copied().chain([u32::MAX]).collect();
    let rank = |v: f32| -> usize {
        let (b, k) = (bucket(v), v.to_bits());
        let f = (first[b] & !MULTI) as usize;
        if first[b] & MULTI == 0 {
            f + (padded[f] <= k) as usize
        } else {
            let end = (first[b + 1] & !MULTI) as usize;
            f + t[f..end].partition_point(|&x| x <= k)
        }
    };
    // hist[r] = number of values with exactly r thresholds ≤ value. Values below
    // the first threshold (rank 0) or at or above the last (rank len) — mostly the
    // background and the peak, regions where this branch is well predicted — are
    // counted in a register.
    let width = t.len() + 1;
    let mut hist = vec![0u32; LANES * width];
    let mut top_rank = 0;
    for (i, &v) in s.iter().enumerate() {
        let k = v.to_bits();
        if k >= top {
            top_rank += 1;
        } else if k >= base {
            hist[(i % LANES) * width + rank(v)] += 1;
        }
    }
    hist[t.len()] += top_rank;
    // Values ≥ t[j] are those with more than j thresholds ≤ them.
    let mut out = vec![0usize; t.len()];
    let mut acc = 0;
    for j in (0..t.len()).rev() {
        acc += (0..LANES)
            .map(|l| hist[l * width + j + 1] as usize)
            .sum::<usize>();
        out[j] = acc;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values in [0, 1] from a fixed LCG, many of them on a coarse grid (ties with
    /// thresholds, crowded buckets) and some tiny ones.
    fn values(n: usize, seed: u64) -> Vec<f32> {
        let mut x = seed;
        (0..n)
            .map(|i| {
                x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                let u = (x >> 40) as f32 / (1u64 << 24) as f32;
                match i % 4 {
                    0 => (u * 255.0).floor() / 255.0,
                    1 => u * 1e-38,
                    _ => u,
                }
            })
            .collect()
    }

    #[test]
    fn ranks_match_a_plain_count() {
        for (n, seed) in [(1000, 1), (4096, 7), (257, 3)] {
            let s = values(n, seed);
            for take in [1, 2, 5, 60, 400] {
                // Distinct keys of some of the values, plus a crowded cluster.
                let mut t: Vec<u32> = s
                    .iter()
                    .step_by(7)
                    .take(take)
                    .map(|v| v.to_bits())
                    .collect();
                t.extend((0..take as u32).map(|j| (0.5f32).to_bits() + j));
                t.sort_unstable();
                t.dedup();
                let want: Vec<usize> = t
                    .iter()
                    .map(|&k| s.iter().filter(|v| v.to_bits() >= k).count())
                    .collect();
                assert_eq!(
                    count_at_or_above(&s, &t),
                    want,
                    "n {n} seed {seed} take {take}"
                );
            }
        }
        assert!(count_at_or_above(&[0.5], &[]).is_empty());
    }
}
