//! Comfort metrics: C (v1), history comfort HC (v2) and two-frame extended comfort EC (v2).
//!
//! What it is: `pdm_comfort_metrics.py` of NAVSIM v1.1 (`ego_is_comfortable` on the 41 simulated
//! states, windows of the whole series) and of main (history-padded series, centre-shifted
//! longitudinal acceleration, fixed windows; `ego_is_two_frame_extended_comfort`).
//! What it is not: nuPlan's closed-loop comfort metric over a whole scenario.
//! Reference: `../shared/spec/navsim-pdm.md` §2.9, §2.10.
//!
//! Quirks reproduced: the yaw-rate / yaw-acceleration filters always use window 5 (their window
//! argument is never passed on); the EC yaw acceleration uses polynomial order 2 (the default),
//! HC's uses 3; every intermediate series is rounded to 8 decimals (half to even); the time step
//! is the numpy mean of `diff(arange(n)·0.1)`, not the literal 0.1.

use crate::savgol::{np_mean, round8, savgol, SavgolError};
use crate::simulate::{State, AX, AY, HEADING, YAW_ACCEL, YAW_RATE};
use crate::vehicle::REAR_AXLE_TO_CENTER;
use std::f64::consts::PI;

const MAX_ABS_MAG_JERK: f64 = 8.37;
const MAX_ABS_LAT_ACCEL: f64 = 4.89;
const MAX_LON_ACCEL: f64 = 2.40;
const MIN_LON_ACCEL: f64 = -4.05;
const MAX_ABS_YAW_ACCEL: f64 = 1.93;
const MAX_ABS_LON_JERK: f64 = 4.13;
const MAX_ABS_YAW_RATE: f64 = 0.95;

/// EC thresholds (non-strict): acceleration, jerk, yaw rate, yaw acceleration RMS differences.
const EC_THRESHOLDS: [f64; 4] = [0.7, 0.5, 0.1, 0.1];

/// `np.diff(np.arange(n) · 0.1).mean()`: the derivative spacing the comfort code uses (s).
pub(crate) fn time_delta(n: usize) -> f64 {
    let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.1).collect();
    let d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    np_mean(&d)
}

/// `_phase_unwrap`: `h − 2π·cumsum(round(diff(h) / 2π))`.
pub(crate) fn phase_unwrap(h: &[f64]) -> Vec<f64> {
    let two_pi = 2.0 * PI;
    let mut adj = 0.0;
    let mut out = Vec::with_capacity(h.len());
    for (i, v) in h.iter().enumerate() {
        if i > 0 {
            adj += ((h[i] - h[i - 1]) / two_pi).round_ties_even();
        }
        out.push(v - two_pi * adj);
    }
    out
}

fn r8v(v: Vec<f64>) -> Vec<f64> {
    v.into_iter().map(round8).collect()
}

/// SG then round to 8 decimals.
fn sg8(
    x: &[f64],
    window: usize,
    order: usize,
    deriv: usize,
    delta: f64,
) -> Result<Vec<f64>, SavgolError> {
    Ok(r8v(savgol(x, window, order, deriv, delta)?))
}

fn within(v: &[f64], lo: f64, hi: f64) -> bool {
    v.iter().all(|&x| x > lo && x < hi)
}

/// Which of the comfort rules to apply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ComfortRules {
    /// NAVSIM v1.1: rear-axle acceleration, windows of the whole series (`n`).
    V1,
    /// NAVSIM main (HC): centre-shifted longitudinal acceleration, windows 8 / 15.
    V2,
}

/// `ego_is_comfortable(...).all()`: true when all six comfort checks pass on `states`
/// (time step 0.1 s; at least 6 states).
pub(crate) fn is_comfortable(states: &[State], rules: ComfortRules) -> Result<bool, SavgolError> {
    let n = states.len();
    let dx = time_delta(n);
    let col = |f: &dyn Fn(&State) -> f64| states.iter().map(f).collect::<Vec<f64>>();
    let ax_rear = col(&|s| s[AX]);
    let ay = col(&|s| s[AY]);
    let (lon, w_acc, w_jerk) = match rules {
        ComfortRules::V1 => (ax_rear.clone(), n, n),
        ComfortRules::V2 => {
            let d = REAR_AXLE_TO_CENTER;
            // `get_acceleration_shifted`: a + d·ω² + d·α along x (y unchanged).
            (
                col(&|s| s[AX] + d * (s[YAW_RATE] * s[YAW_RATE]) + d * s[YAW_ACCEL]),
                8.min(n),
                15.min(n),
            )
        }
    };
    let mag = col(&|s| s[AX].hypot(s[AY]));
    let psi = phase_unwrap(&col(&|s| s[HEADING]));
    let w8 = 8.min(n);
    let w5 = 5.min(n);

    let lon_acc = sg8(&lon, w_acc, 2, 0, 1.0)?;
    if !within(&lon_acc, MIN_LON_ACCEL, MAX_LON_ACCEL) {
        return Ok(false);
    }
    let lat_acc = sg8(&ay, w_acc, 2, 0, 1.0)?;
    if !within(&lat_acc, -MAX_ABS_LAT_ACCEL, MAX_ABS_LAT_ACCEL) {
        return Ok(false);
    }
    let mag_acc = sg8(&mag, w8, 2, 0, 1.0)?;
    let jerk = sg8(&mag_acc, w_jerk, 2, 1, dx)?;
    if !within(&jerk, -MAX_ABS_MAG_JERK, MAX_ABS_MAG_JERK) {
        return Ok(false);
    }
    let lon8 = sg8(&lon, w8, 2, 0, 1.0)?;
    let lon_jerk = sg8(&lon8, w_jerk, 2, 1, dx)?;
    if !within(&lon_jerk, -MAX_ABS_LON_JERK, MAX_ABS_LON_JERK) {
        return Ok(false);
    }
    let yaw_acc = sg8(&psi, w5, 3, 2, dx)?;
    if !within(&yaw_acc, -MAX_ABS_YAW_ACCEL, MAX_ABS_YAW_ACCEL) {
        return Ok(false);
    }
    let yaw_rate = sg8(&psi, w5, 2, 1, dx)?;
    Ok(within(&yaw_rate, -MAX_ABS_YAW_RATE, MAX_ABS_YAW_RATE))
}

/// The four EC features of one series: acceleration magnitude, its jerk, yaw rate, yaw acceleration.
fn ec_features(states: &[State]) -> Result<[Vec<f64>; 4], SavgolError> {
    let n = states.len();
    let dx = time_delta(n);
    let mag: Vec<f64> = states.iter().map(|s| s[AX].hypot(s[AY])).collect();
    let acc = sg8(&mag, 8.min(n), 2, 0, 1.0)?;
    let jerk = sg8(&acc, 15.min(n), 2, 1, dx)?;
    let psi = phase_unwrap(&states.iter().map(|s| s[HEADING]).collect::<Vec<f64>>());
    let yaw_rate = sg8(&psi, 5.min(n), 2, 1, dx)?;
    let yaw_acc = sg8(&psi, 5.min(n), 2, 2, dx)?;
    Ok([acc, jerk, yaw_rate, yaw_acc])
}

/// Two-frame extended comfort: 1 if the RMS differences of the four features between the
/// current series `cur[..len−o]` and the previous one `prev[o..]` are within 0.7, 0.5, 0.1, 0.1
/// (non-strict), else 0; `o = round(Δ/0.1)` for the start-time gap `delta_s` (0 < Δ < 0.55 s).
/// Returns `None` when the gap is out of range or the overlap too short.
pub(crate) fn extended_comfort(prev: &[State], cur: &[State], delta_s: f64) -> Option<f64> {
    if !(delta_s > 0.0 && delta_s < 0.55) || prev.len() != cur.len() {
        return None;
    }
    let o = (delta_s / 0.1).round_ties_even() as usize;
    let n = cur.len().checked_sub(o)?;
    if n < 6 {
        return None;
    }
    let fc = ec_features(&cur[..n]).ok()?;
    let fp = ec_features(&prev[o..]).ok()?;
    let ok = (0..4).all(|k| {
        let sq: Vec<f64> = fc[k]
            .iter()
            .zip(&fp[k])
            .map(|(a, b)| (a - b) * (a - b))
            .collect();
        np_mean(&sq).sqrt() <= EC_THRESHOLDS[k]
    });
    Some(if ok { 1.0 } else { 0.0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cruise(n: usize, v: f64) -> Vec<State> {
        (0..n)
            .map(|k| {
                let mut s = [0.0; 11];
                s[0] = v * 0.1 * k as f64;
                s[3] = v;
                s
            })
            .collect()
    }

    #[test]
    fn time_delta_is_numpy_mean() {
        assert!((time_delta(41) - 0.1).abs() < 1e-15);
    }

    #[test]
    fn cruising_is_comfortable_and_hard_brake_is_not() {
        let s = cruise(41, 10.0);
        assert!(is_comfortable(&s, ComfortRules::V1).expect("ok"));
        assert!(is_comfortable(&s, ComfortRules::V2).expect("ok"));
        let mut b = s.clone();
        for st in b.iter_mut().skip(20) {
            st[AX] = -6.0;
        }
        assert!(!is_comfortable(&b, ComfortRules::V1).expect("ok"));
    }

    #[test]
    fn identical_frames_have_extended_comfort() {
        let s = cruise(41, 10.0);
        assert_eq!(extended_comfort(&s, &s, 0.5), Some(1.0));
        assert_eq!(extended_comfort(&s, &s, 0.6), None);
        let mut j = s.clone();
        for (k, st) in j.iter_mut().enumerate() {
            st[HEADING] = if k % 2 == 0 { 0.3 } else { -0.3 };
        }
        assert_eq!(extended_comfort(&s, &j, 0.5), Some(0.0));
    }
}
