//! The `{ego_state_text}` of the planning prompt.
//!
//! What it is: the one place that words the ego velocity and acceleration for the
//! planning prompt of App. A.3.2. The paper leaves the wording open; ours is
//!
//! `Velocity: {vx} m/s forward, {vy} m/s left. Acceleration: {ax} m/s^2 forward, {ay} m/s^2 left.`
//!
//! with every number printed with two decimals (signed: a negative `left` is to the right).
//! The values are NAVSIM's `ego_dynamic_state` = `[vx, vy, ax, ay]` in the ego body frame
//! (x forward, y left), `../shared/spec/gaze-metrics-and-data.md` §4.2.
//! What it is not: the history (the paper's prompt carries no history).

use crate::waypoint::fmt2;
use serde::{Deserialize, Serialize};

/// Ego velocity and acceleration in the ego body frame (x forward, y left).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EgoDynamics {
    /// Forward velocity, m/s.
    pub vx: f64,
    /// Leftward velocity, m/s.
    pub vy: f64,
    /// Forward acceleration, m/s².
    pub ax: f64,
    /// Leftward acceleration, m/s².
    pub ay: f64,
}

impl EgoDynamics {
    /// The `{ego_state_text}` of the planning prompt.
    pub fn text(&self) -> String {
        format!(
            "Velocity: {} m/s forward, {} m/s left. Acceleration: {} m/s^2 forward, {} m/s^2 left.",
            fmt2(self.vx),
            fmt2(self.vy),
            fmt2(self.ax),
            fmt2(self.ay)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wording() {
        let e = EgoDynamics {
            vx: 8.126,
            vy: -0.2,
            ax: 0.5,
            ay: 0.0,
        };
        assert_eq!(
            e.text(),
            "Velocity: 8.13 m/s forward, -0.20 m/s left. Acceleration: 0.50 m/s^2 forward, 0.00 m/s^2 left."
        );
    }
}
