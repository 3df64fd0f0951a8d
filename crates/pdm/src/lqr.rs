//! NAVSIM's batch LQR tracker for one proposal: the velocity / curvature profile fit and the
//! per-step longitudinal and lateral one-step LQR (with the stopping P controller).
//!
//! What it is: a port of `pdm_planner/simulation/batch_lqr.py` and `batch_lqr_utils.py` for a
//! single proposal, exploiting the lower-triangular structure of the least-squares matrices
//! (`AᵀA[j,k] = c_j·c_k·Σ_{i ≥ max(j,k)} w_i`) so a fit costs O(M²) + one 40×40 Cholesky solve
//! instead of dense products and a pseudo-inverse (the systems are positive definite, so the
//! solution is the same).
//! What it is not: nuPlan's own `LQRTracker` (whose jerk matrix is a real difference matrix).
//! Reference: `../shared/spec/navsim-pdm.md` §1.3.
//!
//! **Quirk (overwritten jerk difference matrix):** NAVSIM's `_make_banded_difference_matrix` sets
//! the +1 band first and then overwrites columns `0..n−1` with `−I`, so the "jerk" regulariser is
//! `B = −I` with a single `+1` at `B[n−1, n]` — not a difference matrix. We reproduce that matrix.

use crate::geometry::{normalize_angle, Se2};
use crate::interpolate::N_STATES;
use crate::vehicle::WHEEL_BASE;

/// Tracker discretisation (s): `proposal_sampling.interval_length`.
pub(crate) const DT: f64 = 0.1;
/// LQR look-ahead in steps.
pub(crate) const HORIZON: usize = 10;
/// Jerk penalty of the velocity fit.
pub(crate) const JERK_PENALTY: f64 = 1e-4;
/// Curvature-rate penalty of the curvature fit.
pub(crate) const CURVATURE_RATE_PENALTY: f64 = 1e-2;
/// Regularisation of the initial curvature.
pub(crate) const INITIAL_CURVATURE_PENALTY: f64 = 1e-10;
/// Longitudinal state weight.
pub(crate) const Q_LONGITUDINAL: f64 = 10.0;
/// Longitudinal input weight.
pub(crate) const R_LONGITUDINAL: f64 = 1.0;
/// Lateral state weights (lateral error, heading error, steering angle).
pub(crate) const Q_LATERAL: [f64; 3] = [1.0, 10.0, 0.0];
/// Lateral input weight.
pub(crate) const R_LATERAL: f64 = 1.0;
/// Gain of the stopping P controller.
pub(crate) const STOPPING_GAIN: f64 = 0.5;
/// Speed (m/s) at or below which (reference and current) the stopping controller is used.
pub(crate) const STOPPING_VELOCITY: f64 = 0.2;

/// Number of displacements M (= profile length).
const M: usize = N_STATES - 1;

/// Solves the symmetric positive-definite system `g·x = b` (row-major `M×M`) by Cholesky;
/// `g` is overwritten by its factor. (Compiled for AVX-512 through `focusdrive_simd` it ran
/// the whole proposal 15–20 % slower on a Zen 5 EPYC, so it stays at the baseline width.)
fn cholesky_solve(g: &mut [[f64; M]; M], b: &mut [f64; M]) {
    // Cholesky–Banachiewicz: row i of L from rows < i (lower triangle stored in place).
    for i in 0..M {
        let (done, rest) = g.split_at_mut(i);
        let row_i = &mut rest[0];
        for (j, row_j) in done.iter().enumerate() {
            let s = row_i[j] - dot(&row_i[..j], &row_j[..j]);
            row_i[j] = s / row_j[j];
        }
        let d = row_i[i] - dot(&row_i[..i], &row_i[..i]);
        row_i[i] = d.max(f64::MIN_POSITIVE).sqrt();
    }
    for (i, row) in g.iter().enumerate() {
        b[i] = (b[i] - dot(&row[..i], &b[..i])) / row[i];
    }
    for i in (0..M).rev() {
        let mut s = b[i];
        for k in (i + 1)..M {
            s -= g[k][i] * b[k];
        }
        b[i] = s / g[i][i];
    }
}

/// Dot product with four partial sums (the factorisation does not need a fixed order).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0; 4];
    let mut ca = a.chunks_exact(4);
    let mut cb = b.chunks_exact(4);
    for (x, y) in (&mut ca).zip(&mut cb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        s += x * y;
    }
    s
}

/// `initial + pad(cumsum(derivatives · dt))` (`_generate_profile_from_initial_condition_and_derivatives`).
fn integrate_profile(initial: f64, derivatives: &[f64], out: &mut [f64]) {
    out[0] = initial;
    let mut acc = 0.0;
    for (o, d) in out[1..].iter_mut().zip(derivatives) {
        acc += d * DT;
        *o = initial + acc;
    }
}

/// Solves the structured regularised least squares `min ‖y − A z‖² + zᵀ P z` where column `j` of
/// `A` is `coef_j · r_i` on rows `i ≥ j` (zero above); `w[i] = Σ_rows r_i²` per time step and
/// `rhs[i] = Σ_rows r_i·y_i`. `penalty(g)` adds `P` to the normal matrix.
fn structured_solve(
    w: &[f64; M],
    rhs: &[f64; M],
    coef: &[f64; M],
    penalty: impl Fn(&mut [[f64; M]; M]),
) -> [f64; M] {
    // Suffix sums S_m = Σ_{i ≥ m} w_i and T_m = Σ_{i ≥ m} rhs_i.
    let mut s = [0.0; M + 1];
    let mut t = [0.0; M + 1];
    for i in (0..M).rev() {
        s[i] = s[i + 1] + w[i];
        t[i] = t[i + 1] + rhs[i];
    }
    let mut g: [[f64; M]; M] =
        std::array::from_fn(|j| std::array::from_fn(|k| coef[j] * coef[k] * s[j.max(k)]));
    penalty(&mut g);
    let mut b: [f64; M] = std::array::from_fn(|j| coef[j] * t[j]);
    cholesky_solve(&mut g, &mut b);
    b
}

/// NAVSIM's `_make_banded_difference_matrix(n)`, slice assignments reproduced literally:
/// `B[:, 1:] = I` then `B[:, :-1] = −I` (the second overwrites the first — see the module quirk).
/// Row-major `n × (n+1)`.
pub(crate) fn banded_difference_matrix(n: usize) -> Vec<f64> {
    let cols = n + 1;
    let mut b = vec![0.0; n * cols];
    for i in 0..n {
        for j in 1..cols {
            b[i * cols + j] = if i == j - 1 { 1.0 } else { 0.0 };
        }
    }
    for i in 0..n {
        for j in 0..n {
            b[i * cols + j] = if i == j { -1.0 } else { 0.0 };
        }
    }
    b
}

/// `RᵀR` (row-major `M × M`) of the velocity fit's regulariser `R = [0 | B]`, `B` the banded
/// matrix of size `M − 2`; built once.
fn jerk_gram() -> &'static [[f64; M]; M] {
    static GRAM: std::sync::OnceLock<[[f64; M]; M]> = std::sync::OnceLock::new();
    GRAM.get_or_init(|| {
        let n = M - 2;
        let b = banded_difference_matrix(n);
        // R (n × M): column 0 zero, columns 1.. are B.
        let r = |i: usize, j: usize| {
            if j == 0 {
                0.0
            } else {
                b[i * (n + 1) + (j - 1)]
            }
        };
        let mut g = [[0.0; M]; M];
        for (a, row) in g.iter_mut().enumerate() {
            for (c, gac) in row.iter_mut().enumerate() {
                *gac = (0..n).map(|i| r(i, a) * r(i, c)).sum();
            }
        }
        g
    })
}

/// Velocity and curvature profiles (length 40) fitted to 41 reference poses.
#[derive(Debug, Clone)]
pub(crate) struct Profiles {
    /// Longitudinal velocity profile (m/s) at steps 0..39.
    pub velocity: [f64; M],
    /// Curvature profile (1/m) at steps 0..39.
    pub curvature: [f64; M],
}

impl Profiles {
    /// `get_velocity_curvature_profiles_with_derivatives_from_poses` for one proposal.
    pub(crate) fn fit(poses: &[Se2; N_STATES]) -> Self {
        let mut coef = [DT * DT; M];
        coef[0] = DT;
        // Velocity fit: rows (cosθ_i, sinθ_i) per displacement.
        let mut w = [0.0; M];
        let mut rhs = [0.0; M];
        let mut dtheta = [0.0; M];
        for i in 0..M {
            let (s, c) = poses[i].heading.sin_cos();
            let dx = poses[i + 1].x - poses[i].x;
            let dy = poses[i + 1].y - poses[i].y;
            w[i] = c * c + s * s;
            rhs[i] = c * dx + s * dy;
            dtheta[i] = normalize_angle(poses[i + 1].heading - poses[i].heading);
        }
        let rtr = jerk_gram();
        let z = structured_solve(&w, &rhs, &coef, |g| {
            for (gi, ri) in g.iter_mut().flatten().zip(rtr.iter().flatten()) {
                *gi += JERK_PENALTY * ri;
            }
        });
        let mut velocity = [0.0; M];
        integrate_profile(z[0], &z[1..], &mut velocity);

        // Curvature fit: rows v_i per heading displacement.
        for i in 0..M {
            w[i] = velocity[i] * velocity[i];
            rhs[i] = velocity[i] * dtheta[i];
        }
        let k = structured_solve(&w, &rhs, &coef, |g| {
            g[0][0] += INITIAL_CURVATURE_PENALTY;
            for (j, row) in g.iter_mut().enumerate().skip(1) {
                row[j] += CURVATURE_RATE_PENALTY;
            }
        });
        let mut curvature = [0.0; M];
        integrate_profile(k[0], &k[1..], &mut curvature);
        Self {
            velocity,
            curvature,
        }
    }
}

/// A tracking command: acceleration (m/s²) and steering rate (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Command {
    /// Longitudinal acceleration command (m/s²).
    pub accel: f64,
    /// Steering-rate command (rad/s).
    pub steering_rate: f64,
}

/// The command at step `k` for the simulated state `s` (11-vector, see [`crate::simulate`]),
/// tracking `reference` (the interpolated reference poses) with its fitted `profiles`.
pub(crate) fn track(
    k: usize,
    s: &[f64; 11],
    reference: &[Se2; N_STATES],
    profiles: &Profiles,
) -> Command {
    let r = (k + HORIZON).min(M - 1);
    let v_ref = profiles.velocity[r];
    let mut kappa = [profiles.curvature[r]; HORIZON];
    kappa[..(r - k)].copy_from_slice(&profiles.curvature[k..r]);

    let rp = reference[k];
    let (x_err, y_err) = (s[0] - rp.x, s[1] - rp.y);
    let (sh, ch) = rp.heading.sin_cos();
    let lateral = [
        -x_err * sh + y_err * ch,
        normalize_angle(s[2] - rp.heading),
        s[7],
    ];
    let v = s[3];
    if v_ref <= STOPPING_VELOCITY && v <= STOPPING_VELOCITY {
        return Command {
            accel: -STOPPING_GAIN * (v - v_ref),
            steering_rate: 0.0,
        };
    }
    // Longitudinal one-step LQR with A = 1, B = H·dt, g = 0.
    let bl = HORIZON as f64 * DT;
    let err = v + 0.0 - v_ref;
    let inverse = -1.0 / (bl * Q_LONGITUDINAL * bl + R_LONGITUDINAL);
    let accel = inverse * bl * Q_LONGITUDINAL * err;

    // Lateral: accumulate the time-varying affine dynamics over the horizon.
    let mut a = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut b = [0.0; 3];
    let mut g = [0.0; 3];
    // Speed profile u_j = v + cumsum(a·dt)[j−1], accumulated as numpy's cumsum does.
    let mut acc = 0.0;
    for (j, kap) in kappa.iter().enumerate() {
        if j > 0 {
            acc += accel * DT;
        }
        let u = v + acc;
        let m01 = u * DT;
        let m12 = u * DT / WHEEL_BASE;
        let aff = -u * kap * DT;
        // M = [[1, m01, 0], [0, 1, m12], [0, 0, 1]]
        let mut na = a;
        for c in 0..3 {
            na[0][c] = a[0][c] + m01 * a[1][c];
            na[1][c] = a[1][c] + m12 * a[2][c];
        }
        a = na;
        b = [b[0] + m01 * b[1], b[1] + m12 * b[2], b[2] + DT];
        g = [g[0] + m01 * g[1], g[1] + m12 * g[2] + aff, g[2]];
    }
    let mut e = [0.0; 3];
    for (i, ei) in e.iter_mut().enumerate() {
        *ei = a[i][0] * lateral[0] + a[i][1] * lateral[1] + a[i][2] * lateral[2] + g[i];
    }
    e[1] = e[1].sin().atan2(e[1].cos());
    e[2] = e[2].sin().atan2(e[2].cos());
    let btq = [
        b[0] * Q_LATERAL[0],
        b[1] * Q_LATERAL[1],
        b[2] * Q_LATERAL[2],
    ];
    let inv = -1.0 / (btq[0] * b[0] + btq[1] * b[1] + btq[2] * b[2] + R_LATERAL);
    let tail = btq[0] * e[0] + btq[1] * e[1] + btq[2] * e[2];
    Command {
        accel,
        steering_rate: inv * tail,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight(speed: f64) -> [Se2; N_STATES] {
        let mut p = [Se2::default(); N_STATES];
        for (k, q) in p.iter_mut().enumerate() {
            *q = Se2::new(speed * 0.1 * k as f64, 0.0, 0.0);
        }
        p
    }

    #[test]
    fn constant_speed_fit_recovers_speed() {
        let prof = Profiles::fit(&straight(10.0));
        for v in prof.velocity {
            assert!((v - 10.0).abs() < 1e-6, "{v}");
        }
        for k in prof.curvature {
            assert!(k.abs() < 1e-9);
        }
    }

    #[test]
    fn longitudinal_gain_is_ten_elevenths() {
        let reference = straight(10.0);
        let prof = Profiles::fit(&reference);
        let mut s = [0.0; 11];
        s[3] = 9.0;
        let cmd = track(0, &s, &reference, &prof);
        assert!((cmd.accel - (10.0 / 11.0) * (prof.velocity[10] - 9.0)).abs() < 1e-12);
    }

    #[test]
    fn banded_matrix_is_overwritten_identity() {
        // Quirk: −I with a single +1 in the last row, not a difference matrix.
        let n = 5;
        let b = banded_difference_matrix(n);
        for i in 0..n {
            for j in 0..=n {
                let want = if i == j {
                    -1.0
                } else if i == n - 1 && j == n {
                    1.0
                } else {
                    0.0
                };
                assert_eq!(b[i * (n + 1) + j], want, "B[{i},{j}]");
            }
        }
    }

    #[test]
    fn stopping_controller_below_threshold() {
        let reference = straight(0.0);
        let prof = Profiles::fit(&reference);
        let mut s = [0.0; 11];
        s[3] = 0.1;
        let cmd = track(0, &s, &reference, &prof);
        assert_eq!(cmd.steering_rate, 0.0);
        assert!((cmd.accel - (-0.5 * (0.1 - prof.velocity[10]))).abs() < 1e-15);
    }
}
