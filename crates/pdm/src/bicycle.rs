//! NAVSIM's kinematic bicycle model (rear-axle reference) with first-order command delays.
//!
//! What it is: `pdm_planner/simulation/batch_kinematic_bicycle.py` for one state, operation for
//! operation: acceleration low-pass (τ = 0.2 s), steering low-pass (τ = 0.05 s), Euler
//! integration with the **old** speed, heading and steering angle, lateral velocity and
//! acceleration forced to 0, steering clipped to ±π/3.
//! What it is not: a dynamic (tyre) model.
//! Reference: `../shared/spec/navsim-pdm.md` §1.4.
//!
//! **Quirk (time step):** the propagation step is nuPlan's `TimeDuration(100000 µs).time_s`,
//! i.e. `100000 · 1e-6 = 0.09999999999999999`, not the literal 0.1 the tracker uses.

use crate::geometry::principal_value;
use crate::lqr::Command;
use crate::vehicle::WHEEL_BASE;
use std::f64::consts::PI;

/// Propagation step (s): `100000 µs · 1e-6` (see the module quirk).
pub(crate) const DT_PROPAGATE: f64 = 100_000.0 * 1e-6;
/// Acceleration low-pass time constant (s).
pub(crate) const ACCEL_TIME_CONSTANT: f64 = 0.2;
/// Steering low-pass time constant (s).
pub(crate) const STEERING_TIME_CONSTANT: f64 = 0.05;
/// Steering angle limit (rad).
pub(crate) const MAX_STEERING: f64 = PI / 3.0;

/// One propagation of the 11-vector state `s` (see [`crate::simulate`]) under `cmd`.
pub(crate) fn propagate(s: &[f64; 11], cmd: Command) -> [f64; 11] {
    let dt = DT_PROPAGATE;
    let accel = s[5];
    let steer = s[7];
    let ideal_steer = dt * cmd.steering_rate + steer;
    let new_accel = dt / (dt + ACCEL_TIME_CONSTANT) * (cmd.accel - accel) + accel;
    let new_steer_lp = dt / (dt + STEERING_TIME_CONSTANT) * (ideal_steer - steer) + steer;
    let new_rate = (new_steer_lp - steer) / dt;

    let v = s[3];
    let x_dot = v * s[2].cos();
    let y_dot = v * s[2].sin();
    let h_dot = v * steer.tan() / WHEEL_BASE;

    let mut out = [0.0; 11];
    out[0] = s[0] + x_dot * dt;
    out[1] = s[1] + y_dot * dt;
    out[2] = principal_value(s[2] + h_dot * dt);
    out[3] = v + new_accel * dt;
    out[4] = 0.0;
    out[5] = new_accel;
    out[6] = 0.0;
    out[7] = (steer + new_rate * dt).clamp(-MAX_STEERING, MAX_STEERING);
    out[8] = new_rate;
    out[9] = out[3] * out[7].tan() / WHEEL_BASE;
    out[10] = (out[9] - s[9]) / dt;
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accel_low_pass_is_one_third() {
        let mut s = [0.0; 11];
        s[3] = 10.0;
        let out = propagate(
            &s,
            Command {
                accel: -9.0,
                steering_rate: 0.0,
            },
        );
        assert!((out[5] - (-3.0)).abs() < 1e-12, "{}", out[5]);
        assert!((out[0] - 10.0 * DT_PROPAGATE).abs() < 1e-12);
        assert_eq!(out[6], 0.0);
    }

    #[test]
    fn steering_rate_is_two_thirds_of_command() {
        let s = [0.0; 11];
        let out = propagate(
            &s,
            Command {
                accel: 0.0,
                steering_rate: 0.3,
            },
        );
        assert!((out[8] - 0.2).abs() < 1e-12);
        assert_eq!(out[2], 0.0, "heading uses the old steering angle");
    }
}
