//! scipy's `savgol_filter(mode='interp')` and the numpy reductions the comfort metrics rely on.
//!
//! What it is: the Savitzky–Golay smoother/differentiator exactly as scipy defines it — interior
//! samples by the convolution window (for an **even** window the fit is evaluated half a sample
//! to the right: window `x[i−h+1 ..= i+h]`, local position `h − 0.5`, scipy's `pos = h − 0.5` plus
//! the `ndimage` origin shift), the first and last `h` samples by a polynomial fitted to the
//! first / last `w` samples (`_fit_edges_polyfit`); plus numpy's pairwise summation (`np.sum`,
//! `np.mean`) and `np.round(·, 8)` (round half to even).
//! What it is not: scipy's other edge modes.
//! Reference: `../shared/spec/navsim-pdm.md` §2.9 (SG rules); scipy `signal/_savitzky_golay.py`.
//!
//! Fits are computed as weights on the window samples, solving the normal equations in centred,
//! scaled abscissae (well conditioned); weights are cached per thread and (window, order, derivative).

use std::cell::RefCell;
use std::rc::Rc;

/// numpy's pairwise summation (`np.add.reduce` on a contiguous float64 array).
pub(crate) fn np_sum(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        let mut s = 0.0;
        for v in a {
            s += v;
        }
        s
    } else if n <= 128 {
        let mut r = [0.0; 8];
        r.copy_from_slice(&a[..8]);
        let mut i = 8;
        while i < n - n % 8 {
            for (k, rk) in r.iter_mut().enumerate() {
                *rk += a[i + k];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        while i < n {
            res += a[i];
            i += 1;
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        np_sum(&a[..n2]) + np_sum(&a[n2..])
    }
}

/// `np.mean` of a float64 slice (pairwise sum divided by the count).
pub(crate) fn np_mean(a: &[f64]) -> f64 {
    np_sum(a) / a.len() as f64
}

/// `np.round(v, 8)`: `rint(v · 1e8) / 1e8` with round half to even.
pub(crate) fn round8(v: f64) -> f64 {
    (v * 1e8).round_ties_even() / 1e8
}

/// Weights of one window length / order / derivative (unit sample spacing).
#[derive(Debug)]
struct Weights {
    /// Interior weights (window samples in order).
    interior: Vec<f64>,
    /// Edge weights for local positions `0..h` (left) and `w−h..w` (right).
    left: Vec<Vec<f64>>,
    right: Vec<Vec<f64>>,
}

/// Weights evaluating the `deriv`-th derivative at local position `s` of the least-squares
/// polynomial of degree `order` through samples at local abscissae `0..w`.
fn fit_weights(w: usize, order: usize, deriv: usize, s: f64) -> Vec<f64> {
    let m = order + 1;
    let c = (w as f64 - 1.0) / 2.0;
    let scale = (w as f64).max(1.0);
    let u = |j: f64| (j - c) / scale;
    // Normal matrix G = VᵀV (m×m) in the scaled basis u^k.
    let mut g = vec![0.0; m * m];
    for j in 0..w {
        let uj = u(j as f64);
        for a in 0..m {
            for b in 0..m {
                g[a * m + b] += uj.powi((a + b) as i32);
            }
        }
    }
    // e = basis derivative at s: d^deriv/dj^deriv of u(j)^k = k!/(k−d)! u^(k−d) / scale^d.
    let us = u(s);
    let mut e = vec![0.0; m];
    for (k, ek) in e.iter_mut().enumerate() {
        if k >= deriv {
            let fall: f64 = ((k - deriv + 1)..=k).map(|f| f as f64).product();
            *ek = fall * us.powi((k - deriv) as i32) / scale.powi(deriv as i32);
        }
    }
    // Solve G y = e (G symmetric positive definite, small): Gaussian elimination with pivoting.
    let mut aug = g;
    let mut rhs = e;
    for col in 0..m {
        let piv = (col..m)
            .max_by(|&a, &b| aug[a * m + col].abs().total_cmp(&aug[b * m + col].abs()))
            .unwrap_or(col);
        if piv != col {
            for k in 0..m {
                aug.swap(col * m + k, piv * m + k);
            }
            rhs.swap(col, piv);
        }
        let d = aug[col * m + col];
        for r in (col + 1)..m {
            let f = aug[r * m + col] / d;
            for k in col..m {
                aug[r * m + k] -= f * aug[col * m + k];
            }
            rhs[r] -= f * rhs[col];
        }
    }
    let mut y = vec![0.0; m];
    for r in (0..m).rev() {
        let mut s = rhs[r];
        for k in (r + 1)..m {
            s -= aug[r * m + k] * y[k];
        }
        y[r] = s / aug[r * m + r];
    }
    // weight_j = Σ_k y_k u_j^k.
    (0..w)
        .map(|j| {
            let uj = u(j as f64);
            y.iter()
                .enumerate()
                .map(|(k, yk)| yk * uj.powi(k as i32))
                .sum()
        })
        .collect()
}

type Key = (usize, usize, usize);

fn weights(w: usize, order: usize, deriv: usize) -> Rc<Weights> {
    thread_local! {
        static CACHE: RefCell<Vec<(Key, Rc<Weights>)>> = const { RefCell::new(Vec::new()) };
    }
    let key = (w, order, deriv);
    CACHE.with(|c| {
        if let Some((_, v)) = c.borrow().iter().find(|(k, _)| *k == key) {
            return v.clone();
        }
        let h = w / 2;
        let pos = if w % 2 == 0 { h as f64 - 0.5 } else { h as f64 };
        let built = Rc::new(Weights {
            interior: fit_weights(w, order, deriv, pos),
            left: (0..h)
                .map(|i| fit_weights(w, order, deriv, i as f64))
                .collect(),
            right: ((w - h)..w)
                .map(|i| fit_weights(w, order, deriv, i as f64))
                .collect(),
        });
        c.borrow_mut().push((key, built.clone()));
        built
    })
}

/// Errors of the filter's arguments.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SavgolError {
    /// scipy requires `polyorder < window_length ≤ len(x)` in `interp` mode.
    #[error("Savitzky-Golay: need polyorder {order} < window {window} <= samples {n}")]
    BadWindow {
        /// Window length.
        window: usize,
        /// Polynomial order.
        order: usize,
        /// Number of samples.
        n: usize,
    },
}

/// `scipy.signal.savgol_filter(x, window, order, deriv, delta, mode='interp')`.
pub fn savgol(
    x: &[f64],
    window: usize,
    order: usize,
    deriv: usize,
    delta: f64,
) -> Result<Vec<f64>, SavgolError> {
    let n = x.len();
    if order >= window || window > n {
        return Err(SavgolError::BadWindow { window, order, n });
    }
    let wts = weights(window, order, deriv);
    let h = window / 2;
    let scale = delta.powi(deriv as i32);
    let dot = |w: &[f64], start: usize| -> f64 {
        let mut s = 0.0;
        for (j, wj) in w.iter().enumerate() {
            s += wj * x[start + j];
        }
        s / scale
    };
    let mut y = vec![0.0; n];
    // Interior samples: odd windows centre on i; even windows start at i − h + 1.
    let lead = if window % 2 == 0 { h - 1 } else { h };
    for (i, yi) in y.iter_mut().enumerate().take(n - h).skip(h) {
        *yi = dot(&wts.interior, i - lead);
    }
    for (i, w) in wts.left.iter().enumerate() {
        y[i] = dot(w, 0);
    }
    for (k, w) in wts.right.iter().enumerate() {
        y[n - h + k] = dot(w, n - window);
    }
    Ok(y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairwise_sum_matches_numpy_order() {
        // numpy: np.sum([0.1]*10) == 1.0, while a sequential sum gives 0.9999999999999999.
        assert_eq!(np_sum(&[0.1; 10]), 1.0);
        // Sequential below 8 elements.
        assert_eq!(np_sum(&[0.1; 3]), 0.30000000000000004);
    }

    #[test]
    fn round8_is_half_even() {
        assert_eq!(round8(0.5e-8 * 3.0), 2e-8);
        assert_eq!(round8(1.234567891), 1.23456789);
    }

    #[test]
    fn quadratic_is_reproduced_exactly_with_derivatives() {
        let x: Vec<f64> = (0..20)
            .map(|i| 0.5 * (i as f64).powi(2) - 3.0 * i as f64 + 1.0)
            .collect();
        let y = savgol(&x, 7, 2, 0, 1.0).expect("valid");
        for (a, b) in x.iter().zip(&y) {
            assert!((a - b).abs() < 1e-9);
        }
        let d = savgol(&x, 8, 2, 1, 0.1).expect("valid");
        // Even window, interior: derivative evaluated half a sample to the right (scipy quirk).
        for (i, di) in d.iter().enumerate().take(16).skip(4) {
            let t = i as f64 + 0.5;
            assert!((di - (t - 3.0) / 0.1).abs() < 1e-8, "i={i}: {di}");
        }
        // Edges use the end fits evaluated at the sample itself.
        assert!((d[0] - (-3.0) / 0.1).abs() < 1e-8);
        assert!((d[19] - (19.0 - 3.0) / 0.1).abs() < 1e-8);
    }

    #[test]
    fn even_window_smooths_with_half_sample_shift() {
        // A linear ramp: the interior of an even window evaluates at i + 0.5.
        let x: Vec<f64> = (0..12).map(|i| i as f64).collect();
        let y = savgol(&x, 8, 2, 0, 1.0).expect("valid");
        assert!((y[5] - 5.5).abs() < 1e-12);
        assert!((y[2] - 2.0).abs() < 1e-12, "left edge unshifted");
        assert!((y[10] - 10.0).abs() < 1e-12, "right edge unshifted");
    }

    #[test]
    fn rejects_bad_window() {
        assert!(savgol(&[1.0, 2.0], 5, 2, 0, 1.0).is_err());
    }
}
