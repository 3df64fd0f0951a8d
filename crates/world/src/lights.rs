//! Traffic lights and their fixed-time phases.
//!
//! What it is: a two-group fixed-time signal plan. Group A controls the arms along the
//! scene's x axis (the ego's road), group B the crossing arms. One cycle is
//! `A green → A yellow → all red → B green → B yellow → all red`, shifted by an offset.
//! What it is not: actuated signals or pedestrian push buttons (pedestrians walk while
//! their parallel vehicle group is green).

use serde::{Deserialize, Serialize};

/// The colour a light shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LightState {
    /// Go.
    Green,
    /// Stop if you can.
    Yellow,
    /// Stop.
    Red,
}

/// Which phase group a light belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum LightGroup {
    /// Arms along the scene x axis.
    A,
    /// Crossing arms.
    B,
}

/// A fixed-time plan, seconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SignalPlan {
    /// Green time of group A, s.
    pub green_a: f64,
    /// Green time of group B, s.
    pub green_b: f64,
    /// Yellow time, s.
    pub yellow: f64,
    /// All-red clearance, s.
    pub all_red: f64,
    /// Cycle offset: the time (s, scene clock, t0 = 0) at which group A turns green.
    pub offset: f64,
}

impl SignalPlan {
    /// Cycle length, s.
    pub(crate) fn cycle(&self) -> f64 {
        self.green_a + self.green_b + 2.0 * (self.yellow + self.all_red)
    }

    /// The state of `group` at scene time `t` (s).
    pub fn state(&self, group: LightGroup, t: f64) -> LightState {
        let u = (t - self.offset).rem_euclid(self.cycle());
        let a_end = self.green_a + self.yellow;
        let b_start = a_end + self.all_red;
        let (start, green) = match group {
            LightGroup::A => (0.0, self.green_a),
            LightGroup::B => (b_start, self.green_b),
        };
        let local = u - start;
        if (0.0..green).contains(&local) {
            LightState::Green
        } else if (green..green + self.yellow).contains(&local) {
            LightState::Yellow
        } else {
            LightState::Red
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_never_conflict() {
        let p = SignalPlan {
            green_a: 10.0,
            green_b: 8.0,
            yellow: 3.0,
            all_red: 2.0,
            offset: -4.0,
        };
        let mut t = -50.0;
        while t < 50.0 {
            let (a, b) = (p.state(LightGroup::A, t), p.state(LightGroup::B, t));
            assert!(
                a == LightState::Red || b == LightState::Red,
                "t={t}: {a:?} {b:?}"
            );
            t += 0.1;
        }
        assert_eq!(p.state(LightGroup::A, -4.0), LightState::Green);
        assert_eq!(p.state(LightGroup::A, 7.5), LightState::Yellow);
        assert_eq!(p.state(LightGroup::A, 10.0), LightState::Red);
        assert_eq!(p.state(LightGroup::B, 12.0), LightState::Green);
    }
}
