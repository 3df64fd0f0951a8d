//! Trajectories → the 41 reference poses the tracker follows, with nuPlan's microsecond time arithmetic.
//!
//! What it is: a port of nuPlan's `InterpolatedTrajectory` sampling as NAVSIM's
//! `get_trajectory_as_array` uses it — linear interpolation in integer microseconds with scipy
//! `interp1d`'s bracket rule, headings through `np.unwrap` → linear → `principal_value` — plus the
//! key-time and query-time construction of `transform_trajectory` and the 10 Hz history sampling
//! of the v2 history comfort.
//! What it is not: an extrapolator (times are clipped to the key range, so the last pose is held).
//! Reference: `../shared/spec/navsim-pdm.md` §1.1, §2.9; `../shared/golden/pdm/README.md` quirk 1.
//!
//! **Quirk (µs truncation, golden README quirk 1):** key and query times are `int(seconds · 1e6)`
//! on float seconds built from `timestamp_us · 1e-6`; with real-size timestamps the truncation moves
//! queries by up to ~1 µs. We reproduce it bit for bit.

use crate::geometry::{principal_value, Se2};
use crate::scene::{HistoryState, Scene};
use std::f64::consts::PI;

/// Number of simulated / reference states: t0 + 0.0 … 4.0 s at 0.1 s.
pub(crate) const N_STATES: usize = 41;

/// Index of the first key `>= t` in sorted `keys` (numpy `searchsorted(side='left')`), clipped to
/// `[1, len − 1]` as scipy `interp1d` does.
fn bracket(keys: &[i64], t: i64) -> usize {
    let idx = keys.partition_point(|&k| k < t);
    idx.clamp(1, keys.len() - 1)
}

/// scipy `interp1d(kind='linear')` at `t` for one series: `slope·(t − x_lo) + y_lo`.
fn interp(keys: &[i64], values: &[f64], hi: usize, t: i64) -> f64 {
    let lo = hi - 1;
    let slope = (values[hi] - values[lo]) / (keys[hi] - keys[lo]) as f64;
    slope * (t - keys[lo]) as f64 + values[lo]
}

/// `np.unwrap` with the default period 2π and discontinuity π.
pub fn np_unwrap(p: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(p.len());
    if p.is_empty() {
        return out;
    }
    out.push(p[0]);
    let period = 2.0 * PI;
    let high = period / 2.0;
    let low = -high;
    let mut cum = 0.0;
    for w in p.windows(2) {
        let dd = w[1] - w[0];
        let mut ddmod = np_mod(dd - low, period) + low;
        if ddmod == low && dd > 0.0 {
            ddmod = high;
        }
        let mut correct = ddmod - dd;
        if dd.abs() < high {
            correct = 0.0;
        }
        cum += correct;
        out.push(w[1] + cum);
    }
    out
}

/// numpy's floored float modulo (`np.mod`) for a positive divisor.
pub(crate) fn np_mod(a: f64, b: f64) -> f64 {
    let m = a % b;
    if m != 0.0 && m < 0.0 {
        m + b
    } else {
        m
    }
}

/// A pose trajectory keyed by integer microseconds, sampled like nuPlan's `InterpolatedTrajectory`.
#[derive(Debug, Clone)]
pub(crate) struct PoseInterpolator {
    keys: Vec<i64>,
    x: Vec<f64>,
    y: Vec<f64>,
    heading: Vec<f64>,
}

impl PoseInterpolator {
    /// Keys (µs, strictly increasing, at least 2) and their poses.
    pub(crate) fn new(keys: Vec<i64>, poses: &[Se2]) -> Self {
        let headings: Vec<f64> = poses.iter().map(|p| p.heading).collect();
        Self {
            keys,
            x: poses.iter().map(|p| p.x).collect(),
            y: poses.iter().map(|p| p.y).collect(),
            heading: np_unwrap(&headings),
        }
    }

    /// First key (µs).
    pub(crate) fn start_us(&self) -> i64 {
        self.keys[0]
    }

    /// Last key (µs).
    pub(crate) fn end_us(&self) -> i64 {
        self.keys[self.keys.len() - 1]
    }

    /// The interpolated pose at `t_us` (which must lie within the key range).
    pub(crate) fn at(&self, t_us: i64) -> Se2 {
        let hi = bracket(&self.keys, t_us);
        Se2::new(
            interp(&self.keys, &self.x, hi, t_us),
            interp(&self.keys, &self.y, hi, t_us),
            principal_value(interp(&self.keys, &self.heading, hi, t_us)),
        )
    }

    /// Samples at NAVSIM's 41 query times for a trajectory starting at `t0_us`, clipped to the keys.
    pub(crate) fn sample_41(&self, t0_us: i64) -> [Se2; N_STATES] {
        let times = query_times_us(t0_us);
        let mut out = [Se2::default(); N_STATES];
        for (o, &t) in out.iter_mut().zip(times.iter()) {
            *o = self.at(t.clamp(self.start_us(), self.end_us()));
        }
        out
    }
}

/// `t0_s = timestamp_us · 1e-6`, as nuPlan's `TimePoint.time_s`.
fn t0_seconds(t0_us: i64) -> f64 {
    t0_us as f64 * 1e-6
}

/// The 41 query times of `get_trajectory_as_array`: `int((arange(0, 4.1, 0.1)[j] + t0_s) · 1e6)`
/// (truncated toward zero, quirk 1), before clipping.
pub(crate) fn query_times_us(t0_us: i64) -> [i64; N_STATES] {
    let t0_s = t0_seconds(t0_us);
    let mut out = [0i64; N_STATES];
    for (j, o) in out.iter_mut().enumerate() {
        *o = ((j as f64 * 0.1 + t0_s) * 1e6) as i64;
    }
    out
}

/// Key times of a submitted trajectory of `n` poses at `interval_s` (`transform_trajectory` with
/// `_get_fixed_timesteps`): the initial ego state at `t0_us`, then
/// `int((arange(0, n·Δ, Δ)[k] + Δ + t0_s) · 1e6)` (quirk 1).
pub(crate) fn agent_key_times_us(t0_us: i64, n: usize, interval_s: f64) -> Vec<i64> {
    let t0_s = t0_seconds(t0_us);
    let mut keys = Vec::with_capacity(n + 1);
    keys.push(t0_us);
    for k in 0..n {
        keys.push(((k as f64 * interval_s + interval_s + t0_s) * 1e6) as i64);
    }
    keys
}

/// The 41 global reference poses of a submitted trajectory (ego-frame poses every `interval_s`
/// seconds, the first at t0 + `interval_s`), composed onto the ego rear-axle pose (nuPlan
/// `relative_to_absolute_poses`) and sampled at 0.1 s (navsim `transform_trajectory` +
/// `get_trajectory_as_array`; see [`crate::sampling`]).
pub fn agent_reference(scene: &Scene, poses: &[Se2], interval_s: f64) -> [Se2; N_STATES] {
    let origin = scene.ego.pose();
    let mut abs = Vec::with_capacity(poses.len() + 1);
    abs.push(origin);
    abs.extend(poses.iter().map(|p| origin.compose(*p)));
    let keys = agent_key_times_us(scene.timestamp_us, poses.len(), interval_s);
    PoseInterpolator::new(keys, &abs).sample_41(scene.timestamp_us)
}

/// The 41 global reference poses of the PDM-Closed trajectory (keys at exact `t0 + 100000·k` µs,
/// queried at the truncated times).
pub(crate) fn pdm_closed_reference(scene: &Scene) -> [Se2; N_STATES] {
    let keys: Vec<i64> = (0..scene.pdm_closed.len() as i64)
        .map(|k| scene.timestamp_us + 100_000 * k)
        .collect();
    PoseInterpolator::new(keys, &scene.pdm_closed).sample_41(scene.timestamp_us)
}

/// The history states HC prepends (v2): the logged past ego states plus the current ego state,
/// interpolated at `arange(first_us, t0_us, 100000)[:-1]` — 14 or 15 states, the −0.1 s state is
/// always missing (spec §2.9, golden quirk 10). Each state is the 11-vector of [`crate::simulate`]
/// with steering rate, yaw rate and yaw acceleration 0 (nuPlan's interpolated `EgoState`).
/// Empty when the scene has no history.
pub(crate) fn history_states(scene: &Scene) -> Vec<[f64; 11]> {
    if scene.history.is_empty() {
        return Vec::new();
    }
    let t0 = scene.timestamp_us;
    let e = &scene.ego;
    let mut keys: Vec<i64> = scene
        .history
        .iter()
        .map(|h| t0 + (h.t * 1e6).round_ties_even() as i64)
        .collect();
    keys.push(t0);
    let mut rows: Vec<HistoryState> = scene.history.clone();
    rows.push(HistoryState {
        t: 0.0,
        x: e.x,
        y: e.y,
        heading: e.heading,
        vx: e.vx,
        vy: e.vy,
        ax: e.ax,
        ay: e.ay,
    });
    let col = |f: fn(&HistoryState) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let (xs, ys, vxs, vys, axs, ays) = (
        col(|h| h.x),
        col(|h| h.y),
        col(|h| h.vx),
        col(|h| h.vy),
        col(|h| h.ax),
        col(|h| h.ay),
    );
    let mut steer = vec![0.0; rows.len()];
    if let Some(last) = steer.last_mut() {
        *last = e.steering_angle;
    }
    let headings = np_unwrap(&col(|h| h.heading));
    let first = keys[0];
    let mut times = Vec::new();
    let mut t = first;
    while t < t0 {
        times.push(t);
        t += 100_000;
    }
    times.pop();
    times
        .into_iter()
        .map(|t| {
            let hi = bracket(&keys, t);
            let f = |v: &[f64]| interp(&keys, v, hi, t);
            [
                f(&xs),
                f(&ys),
                principal_value(f(&headings)),
                f(&vxs),
                f(&vys),
                f(&axs),
                f(&ays),
                f(&steer),
                0.0,
                0.0,
                0.0,
            ]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unwrap_matches_numpy_cases() {
        let u = np_unwrap(&[3.0, -3.0, 3.1, -3.1]);
        let two_pi = 2.0 * PI;
        assert!((u[1] - (-3.0 + two_pi)).abs() < 1e-12);
        assert!((u[2] - 3.1).abs() < 1e-12);
        assert!((u[3] - (-3.1 + two_pi)).abs() < 1e-12);
    }

    #[test]
    fn bracket_takes_left_interval_at_keys() {
        let keys = [0, 10, 20];
        assert_eq!(bracket(&keys, 0), 1);
        assert_eq!(bracket(&keys, 10), 1);
        assert_eq!(bracket(&keys, 11), 2);
        assert_eq!(bracket(&keys, 20), 2);
    }

    #[test]
    fn query_times_truncate() {
        // 1642106193089891 µs: t0_s·1e6 is not exact, so some queries land 1 µs early.
        let t0 = 1_642_106_193_089_891;
        let q = query_times_us(t0);
        assert!(q[0] == t0 || q[0] == t0 - 1);
        for (j, &t) in q.iter().enumerate() {
            let exact = t0 + 100_000 * j as i64;
            assert!((t - exact).abs() <= 1, "j={j}: {t} vs {exact}");
        }
    }
}
