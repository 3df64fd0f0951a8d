//! Intervals over seeds and paired differences over scenes.
//!
//! What it is:
//! - [`mean_interval`]: the mean of per-seed values with its two-sided 95 % Student-t interval
//!   (`scipy.stats.t.interval(0.95, n − 1, loc=mean, scale=sem)`, `sem` from the unbiased
//!   standard deviation); one value has no interval.
//! - [`paired_bootstrap`]: the mean of paired per-scene differences `a − b` (the same scenes
//!   scored for both methods) with a percentile bootstrap interval, stratified by seed: each
//!   replicate redraws every seed's scenes with replacement (`np.random.randint(0, n_s, n_s)`
//!   from NumPy's legacy MT19937 seeded once, seeds in order) and takes the mean over all drawn
//!   pairs; the interval is `np.percentile(replicates, [2.5, 97.5])` (linear interpolation).
//!   So the interval reflects the spread over scenes within the seeds run, pooled across
//!   seeds; the seeds' own spread shows in [`mean_interval`].
//!
//! Reference: SciPy's `t.ppf` and NumPy's `percentile` / legacy `randint`, golden-tested
//! against `tools/golden/intervals.py`.
//! What it is not: a general statistics library (no other levels, no BCa).

use focusdrive_metrics::NumpyLegacyRng;
use serde::{Deserialize, Serialize};

/// A mean with its 95 % interval (`lo`, `hi` are NaN when there is none).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// The mean.
    pub mean: f64,
    /// Lower end of the 95 % interval.
    pub lo: f64,
    /// Upper end of the 95 % interval.
    pub hi: f64,
    /// Values (seeds, or scene pairs) it was computed from.
    pub n: usize,
}

impl Interval {
    /// Whether the interval exists (at least two values).
    pub fn has_interval(&self) -> bool {
        self.lo.is_finite() && self.hi.is_finite()
    }

    /// `mean [lo, hi]` scaled by `scale` (100 for scores in per cent), with `digits` decimals.
    pub fn display(&self, scale: f64, digits: usize) -> String {
        self.format(scale, digits, false)
    }

    /// [`Self::display`] with explicit signs (`+2.6 [+1.3, +4.0]`), for differences.
    pub fn display_signed(&self, scale: f64, digits: usize) -> String {
        self.format(scale, digits, true)
    }

    fn format(&self, scale: f64, digits: usize, signed: bool) -> String {
        if !self.mean.is_finite() {
            return "–".into();
        }
        let num = |v: f64| {
            if signed {
                format!("{:+.digits$}", v * scale)
            } else {
                format!("{:.digits$}", v * scale)
            }
        };
        if self.has_interval() {
            format!("{} [{}, {}]", num(self.mean), num(self.lo), num(self.hi))
        } else {
            num(self.mean)
        }
    }
}

/// Mean and 95 % Student-t interval of `values` (NaNs left out).
pub fn mean_interval(values: &[f64]) -> Interval {
    let v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
    let n = v.len();
    if n == 0 {
        return Interval {
            mean: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
            n,
        };
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return Interval {
            mean,
            lo: f64::NAN,
            hi: f64::NAN,
            n,
        };
    }
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let half = t_quantile(0.975, (n - 1) as f64) * (var / n as f64).sqrt();
    Interval {
        mean,
        lo: mean - half,
        hi: mean + half,
        n,
    }
}

/// The paired bootstrap of `a − b` (module doc): `pairs[s]` holds seed `s`'s per-scene
/// `(a, b)`; pairs with a NaN are left out before drawing.
pub fn paired_bootstrap(pairs: &[Vec<(f64, f64)>], replicates: usize, seed: u32) -> Interval {
    let diffs: Vec<Vec<f64>> = pairs
        .iter()
        .map(|p| {
            p.iter()
                .filter(|(a, b)| !a.is_nan() && !b.is_nan())
                .map(|(a, b)| a - b)
                .collect()
        })
        .collect();
    let n: usize = diffs.iter().map(Vec::len).sum();
    if n == 0 {
        return Interval {
            mean: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
            n,
        };
    }
    let mean = diffs.iter().flatten().sum::<f64>() / n as f64;
    if n < 2 || replicates < 2 {
        return Interval {
            mean,
            lo: f64::NAN,
            hi: f64::NAN,
            n,
        };
    }
    let mut rng = NumpyLegacyRng::new(seed);
    let mut means = Vec::with_capacity(replicates);
    for _ in 0..replicates {
        let mut sum = 0.0;
        for d in diffs.iter().filter(|d| !d.is_empty()) {
            for _ in 0..d.len() {
                sum += d[rng.below(d.len() as u64) as usize];
            }
        }
        means.push(sum / n as f64);
    }
    means.sort_by(f64::total_cmp);
    Interval {
        mean,
        lo: percentile(&means, 2.5),
        hi: percentile(&means, 97.5),
        n,
    }
}

/// `np.percentile(sorted, q)` with the default linear interpolation, on sorted values.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    let last = sorted.len() - 1;
    let pos = q / 100.0 * last as f64;
    let i = (pos.floor() as usize).min(last);
    let j = (i + 1).min(last);
    let frac = pos - i as f64;
    // NumPy's `_lerp`: a + (b − a)·t, from the other end when t ≥ 0.5.
    let (a, b) = (sorted[i], sorted[j]);
    let diff = b - a;
    if frac >= 0.5 {
        b - diff * (1.0 - frac)
    } else {
        a + diff * frac
    }
}

/// The `p`-quantile of Student's t with `df` degrees of freedom (bisection on the CDF, to
/// f64 precision).
pub fn t_quantile(p: f64, df: f64) -> f64 {
    let (mut lo, mut hi) = (-1e3, 1e3);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, df) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Student's t CDF through the regularised incomplete beta function.
fn t_cdf(t: f64, df: f64) -> f64 {
    let x = df / (df + t * t);
    let tail = 0.5 * incomplete_beta(0.5 * df, 0.5, x);
    if t >= 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// The regularised incomplete beta `I_x(a, b)` (continued fraction, Numerical Recipes §6.4).
fn incomplete_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    if x < (a + 1.0) / (a + b + 2.0) {
        ln_front.exp() * beta_fraction(a, b, x) / a
    } else {
        1.0 - ln_front.exp() * beta_fraction(b, a, 1.0 - x) / b
    }
}

fn beta_fraction(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..500 {
        let m = f64::from(m);
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        d = if d.abs() < TINY { TINY } else { d };
        c = 1.0 + aa / c;
        c = if c.abs() < TINY { TINY } else { c };
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        d = if d.abs() < TINY { TINY } else { d };
        c = 1.0 + aa / c;
        c = if c.abs() < TINY { TINY } else { c };
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-16 {
            break;
        }
    }
    h
}

/// `ln Γ(x)` for `x > 0` (Lanczos, g = 7, n = 9).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}
