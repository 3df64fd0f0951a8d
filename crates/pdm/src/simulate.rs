//! Closed-loop simulation of one proposal: LQR tracker + kinematic bicycle, 40 steps at 0.1 s.
//!
//! What it is: `PDMSimulator.simulate_proposals` for one proposal. The state is the PDM
//! `StateIndex` 11-vector `[x, y, heading, vx, vy, ax, ay, steering_angle, steering_rate,
//! yaw_rate, yaw_accel]` — rear-axle pose in the global frame (m, rad), velocity and
//! acceleration in the ego body frame (m/s, m/s²), steering (rad, rad/s), yaw rate (rad/s) and
//! yaw acceleration (rad/s²).
//! What it is not: a traffic simulation (background agents are log replay, see [`crate::prepare`]).
//! Reference: `../shared/spec/navsim-pdm.md` §1.2.

use crate::bicycle::propagate;
use crate::geometry::Se2;
use crate::interpolate::N_STATES;
use crate::lqr::{track, Profiles};
use crate::scene::EgoState;

/// One simulated state (see the module doc for the layout and units).
pub(crate) type State = [f64; 11];

/// Index of x in [`State`].
pub const X: usize = 0;
/// Index of y.
pub(crate) const Y: usize = 1;
/// Index of heading.
pub(crate) const HEADING: usize = 2;
/// Index of the longitudinal velocity.
pub(crate) const VX: usize = 3;
/// Index of the lateral velocity.
pub(crate) const VY: usize = 4;
/// Index of the longitudinal acceleration.
pub(crate) const AX: usize = 5;
/// Index of the lateral acceleration.
pub(crate) const AY: usize = 6;
/// Index of the yaw rate.
pub(crate) const YAW_RATE: usize = 9;
/// Index of the yaw acceleration.
pub(crate) const YAW_ACCEL: usize = 10;

/// The initial state: the ego state at t0 (`ego_state_to_state_array`).
pub(crate) fn initial_state(e: &EgoState) -> State {
    [
        e.x,
        e.y,
        e.heading,
        e.vx,
        e.vy,
        e.ax,
        e.ay,
        e.steering_angle,
        e.steering_rate,
        e.yaw_rate,
        e.yaw_accel,
    ]
}

/// Simulates tracking `reference` (41 global reference poses) from the ego state.
pub fn simulate(ego: &EgoState, reference: &[Se2; N_STATES]) -> [State; N_STATES] {
    let profiles = Profiles::fit(reference);
    let mut states = [[0.0; 11]; N_STATES];
    states[0] = initial_state(ego);
    for k in 0..(N_STATES - 1) {
        let cmd = track(k, &states[k], reference, &profiles);
        states[k + 1] = propagate(&states[k], cmd);
    }
    states
}
