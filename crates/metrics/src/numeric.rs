//! The few NumPy reductions whose exact rounding the AUC metrics depend on.
//!
//! AUC-Judd and AUC-Borji are trapezoid integrals over 4-decimal-rounded ROC points;
//! to reproduce the reference to the last bit we sum the way NumPy sums
//! (`pairwise_sum` in `loops_utils.h`), round the way `np.round(x, 4)` rounds, and
//! take min/max the way torch and NumPy do (a NaN anywhere makes the result NaN).

use crate::lanes::{zip_lanes, MinMax8};

/// NumPy's pairwise summation of a contiguous float64 array (`np.add.reduce`):
/// plain below 8 items, 8 interleaved accumulators up to 128, halving above.
pub fn pairwise_sum(a: &[f64]) -> f64 {
    const BLOCK: usize = 128;
    let n = a.len();
    if n < 8 {
        let mut res = -0.0;
        for &x in a {
            res += x;
        }
        // NumPy starts from the additive identity 0.0: -0.0 + 0.0 = 0.0.
        res + 0.0
    } else if n <= BLOCK {
        let mut r = [a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]];
        let full = n - n % 8;
        let mut i = 8;
        while i < full {
            for (j, acc) in r.iter_mut().enumerate() {
                *acc += a[i + j];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for &x in &a[full..] {
            res += x;
        }
        res
    } else {
        let mut half = n / 2;
        half -= half % 8;
        pairwise_sum(&a[..half]) + pairwise_sum(&a[half..])
    }
}

/// `np.round(x, 4)`: `rint(x · 10⁴) / 10⁴` in float64, ties to even.
/// Not Python's decimal `round`: 5e-5 rounds to 0.0.
#[inline]
pub fn round4(x: f64) -> f64 {
    (x * 10_000.0).round_ties_even() / 10_000.0
}

/// `np.trapz(y, x)`: `Σ (x[i+1] − x[i]) · (y[i+1] + y[i]) / 2`, summed pairwise.
pub fn trapz(y: &[f64], x: &[f64]) -> f64 {
    debug_assert_eq!(y.len(), x.len());
    let terms: Vec<f64> = (0..y.len().saturating_sub(1))
        .map(|i| (x[i + 1] - x[i]) * (y[i + 1] + y[i]) / 2.0)
        .collect();
    pairwise_sum(&terms)
}

/// Minimum and maximum of a map; NaN if any value is NaN (torch/NumPy semantics).
pub fn min_max(values: &[f32]) -> (f32, f32) {
    let mut m = MinMax8::default();
    zip_lanes(values, values, |l, v, _| m.add(l, v));
    m.finish()
}

/// Min-max normalisation in float32 exactly as the reference: subtract, then divide,
/// no epsilon. A constant map becomes NaN everywhere (0/0).
pub fn min_max_normalise(values: &[f32]) -> Vec<f32> {
    let (lo, hi) = min_max(values);
    normalise_between(values, lo, hi)
}

/// `(v − lo) / (hi − lo)` in float32, for a `(lo, hi)` already taken by [`min_max`].
#[inline(always)]
pub fn normalise_between(values: &[f32], lo: f32, hi: f32) -> Vec<f32> {
    let range = hi - lo;
    values.iter().map(|&v| (v - lo) / range).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round4_is_numpy_round_not_decimal_round() {
        // Expected values printed by NumPy 2.4's `np.round(x, 4)`; Python's decimal
        // `round` would give 0.0001 for 5e-5 and 0.0002 for 1.5e-4.
        for (x, expected) in [
            (5e-5, 0.0),
            (1.5e-4, 0.0001),
            (2.5e-4, 0.0002),
            (0.123_449_99, 0.1234),
        ] {
            assert_eq!(round4(x), expected, "round4({x})");
        }
    }

    #[test]
    fn pairwise_sum_matches_numpy_sum() {
        // Expected values printed by NumPy 2.4: `np.sum(np.array([1.0] + [1e-16] * k))`.
        // A left fold returns 1.0 for all three.
        for (k, expected) in [
            (5, 1.0),
            (15, 1.000_000_000_000_001_6),
            (300, 1.000_000_000_000_029),
        ] {
            let mut a = vec![1.0];
            a.extend(std::iter::repeat_n(1e-16, k));
            assert_eq!(pairwise_sum(&a), expected, "k = {k}");
        }
    }

    #[test]
    fn min_max_propagates_nan() {
        assert!(min_max(&[0.0, f32::NAN, 1.0]).0.is_nan());
        assert_eq!(min_max(&[0.25, -1.0, 3.0]), (-1.0, 3.0));
    }
}
