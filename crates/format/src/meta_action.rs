//! Meta-actions (speed and direction) from a future ego trajectory.
//!
//! What it is: the rule-based plan label of a trajectory. Curious-VLA, whose meta-actions
//! the paper uses, has not released its derivation rules, so we follow the open-source
//! Senna rules (`hustvl/Senna: data_tools/senna_qa_utils.py`) mapped to the NAVSIM frame
//! (x forward, y left), as `../shared/spec/gaze-metrics-and-data.md` §4.4 describes:
//!
//! * speed: `v_i = |p_{i+1} − p_i| / 0.5` over the origin followed by the future poses;
//!   `max v < 2.0 m/s` → stop; else `Δv = v_last − v_first`: `Δv ≥ 3` → accelerate,
//!   `Δv ≤ −3` → slow down, otherwise keep speed;
//! * direction: with the last pose `(x_T, y_T)` and `θ = deg(atan2(y_T, x_T))`:
//!   `y_T ≥ 4` and `θ ≥ 5` → turn left; `y_T ≥ 4` and `|θ| < 5` → change lane left;
//!   `y_T < −4` and `θ ≤ −5` → turn right; `y_T < −4` and `|θ| < 5` → change lane right;
//!   otherwise go straight.
//!
//! Quirks kept from Senna: the lateral test is `≤ −4` on Senna's left (x right) and `> 4`
//! on its right, which mirrors to `≥ 4` left and `< −4` right here; a point with
//! `|y_T| ≥ 4` whose angle falls on the other side of the axis is "go straight".
//! Deviation: Senna labels a 3 s future; NAVSIM futures are 4 s and we use all 8 poses.
//! What it is not: a learned labeller (Impromptu-VLA's LLM engine).

use crate::error::FormatError;
use crate::waypoint::{Waypoint, WAYPOINT_INTERVAL_S};
use serde::{Deserialize, Serialize};

/// Below this peak speed (m/s) the ego is said to stop (Senna).
pub const STOP_SPEED_MPS: f64 = 2.0;
/// Speed change (m/s) from the first to the last step that counts as accelerating or slowing (Senna `vel_diff_thresh`).
pub const SPEED_CHANGE_MPS: f64 = 3.0;
/// Lateral offset (m) of the last pose that counts as a turn or lane change (Senna `lat_thresh`).
pub const LATERAL_M: f64 = 4.0;
/// Angle (degrees) of the last pose that separates a turn from a lane change (Senna `angle_thresh`).
pub const ANGLE_DEG: f64 = 5.0;

/// Longitudinal meta-action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpeedAction {
    /// Speed grows by at least 3 m/s.
    Accelerate,
    /// Speed changes by less than 3 m/s.
    KeepSpeed,
    /// Speed drops by at least 3 m/s.
    SlowDown,
    /// Peak speed below 2 m/s.
    Stop,
}

/// Lateral meta-action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DirectionAction {
    /// Neither a turn nor a lane change.
    GoStraight,
    /// Ends ≥ 4 m left at ≥ 5°.
    TurnLeft,
    /// Ends > 4 m right at ≤ −5°.
    TurnRight,
    /// Ends ≥ 4 m left within ±5°.
    ChangeLaneLeft,
    /// Ends > 4 m right within ±5°.
    ChangeLaneRight,
}

impl SpeedAction {
    /// All speed actions.
    pub const ALL: [SpeedAction; 4] = [
        Self::Accelerate,
        Self::KeepSpeed,
        Self::SlowDown,
        Self::Stop,
    ];

    /// The plan wording.
    pub fn text(self) -> &'static str {
        match self {
            Self::Accelerate => "accelerate",
            Self::KeepSpeed => "keep speed",
            Self::SlowDown => "slow down",
            Self::Stop => "stop",
        }
    }
}

impl DirectionAction {
    /// All direction actions.
    pub const ALL: [DirectionAction; 5] = [
        Self::GoStraight,
        Self::TurnLeft,
        Self::TurnRight,
        Self::ChangeLaneLeft,
        Self::ChangeLaneRight,
    ];

    /// The plan wording.
    pub fn text(self) -> &'static str {
        match self {
            Self::GoStraight => "go straight",
            Self::TurnLeft => "turn left",
            Self::TurnRight => "turn right",
            Self::ChangeLaneLeft => "change lane left",
            Self::ChangeLaneRight => "change lane right",
        }
    }
}

/// A speed and a direction meta-action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct MetaAction {
    /// Longitudinal part.
    pub speed: SpeedAction,
    /// Lateral part.
    pub direction: DirectionAction,
}

impl MetaAction {
    /// Labels an ego-frame future (poses at 0.5 s steps, the current pose excluded).
    pub fn from_future(future: &[Waypoint]) -> Result<Self, FormatError> {
        if future.len() < 2 {
            return Err(FormatError::ShortTrajectory {
                count: future.len(),
            });
        }
        let mut points = Vec::with_capacity(future.len() + 1);
        points.push((0.0, 0.0));
        points.extend(future.iter().map(|p| (p.x, p.y)));
        let speeds: Vec<f64> = points
            .windows(2)
            .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1) / WAYPOINT_INTERVAL_S)
            .collect();
        let v_max = speeds.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let dv = speeds[speeds.len() - 1] - speeds[0];
        let speed = if v_max < STOP_SPEED_MPS {
            SpeedAction::Stop
        } else if dv >= SPEED_CHANGE_MPS {
            SpeedAction::Accelerate
        } else if dv <= -SPEED_CHANGE_MPS {
            SpeedAction::SlowDown
        } else {
            SpeedAction::KeepSpeed
        };
        let last = future[future.len() - 1];
        let theta = last.y.atan2(last.x).to_degrees();
        let direction = if last.y >= LATERAL_M && theta >= ANGLE_DEG {
            DirectionAction::TurnLeft
        } else if last.y >= LATERAL_M && theta.abs() < ANGLE_DEG {
            DirectionAction::ChangeLaneLeft
        } else if last.y < -LATERAL_M && theta <= -ANGLE_DEG {
            DirectionAction::TurnRight
        } else if last.y < -LATERAL_M && theta.abs() < ANGLE_DEG {
            DirectionAction::ChangeLaneRight
        } else {
            DirectionAction::GoStraight
        };
        Ok(Self { speed, direction })
    }

    /// The plan sentence, e.g. `Ego should slow down and go straight.`
    ///
    /// A stop names no direction (`Ego should stop.`): the direction of a stopped car is noise.
    pub fn plan_text(self) -> String {
        match self.speed {
            SpeedAction::Stop => "Ego should stop.".to_string(),
            s => format!("Ego should {} and {}.", s.text(), self.direction.text()),
        }
    }

    /// Reads a plan sentence written by [`MetaAction::plan_text`]; `None` for free text.
    pub fn from_plan_text(text: &str) -> Option<Self> {
        let body = text.trim().strip_prefix("Ego should ")?.strip_suffix('.')?;
        if body == SpeedAction::Stop.text() {
            return Some(Self {
                speed: SpeedAction::Stop,
                direction: DirectionAction::GoStraight,
            });
        }
        let (s, d) = body.split_once(" and ")?;
        let speed = SpeedAction::ALL
            .into_iter()
            .find(|a| a.text() == s && *a != SpeedAction::Stop)?;
        let direction = DirectionAction::ALL.into_iter().find(|a| a.text() == d)?;
        Some(Self { speed, direction })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn constant(v: f64, yaw_rate: f64) -> Vec<Waypoint> {
        // Integrate a constant speed / yaw-rate arc in 0.5 s steps.
        let (mut x, mut y, mut h) = (0.0, 0.0, 0.0);
        (0..8)
            .map(|_| {
                for _ in 0..50 {
                    x += v * 0.01 * f64::cos(h);
                    y += v * 0.01 * f64::sin(h);
                    h += yaw_rate * 0.01;
                }
                Waypoint::new(x, y, h)
            })
            .collect()
    }

    #[test]
    fn table() {
        let cases = [
            (
                constant(10.0, 0.0),
                SpeedAction::KeepSpeed,
                DirectionAction::GoStraight,
            ),
            (
                constant(1.0, 0.0),
                SpeedAction::Stop,
                DirectionAction::GoStraight,
            ),
            (
                constant(8.0, 0.35),
                SpeedAction::KeepSpeed,
                DirectionAction::TurnLeft,
            ),
            (
                constant(8.0, -0.35),
                SpeedAction::KeepSpeed,
                DirectionAction::TurnRight,
            ),
        ];
        for (traj, s, d) in cases {
            let m = MetaAction::from_future(&traj).expect("8 poses");
            assert_eq!((m.speed, m.direction), (s, d), "{traj:?}");
        }
        // Step speeds 10, 9, 8, 7, 6, 5, 4, 5 m/s: Δv = −5.
        let slowing: Vec<Waypoint> = [5.0, 9.5, 13.5, 17.0, 20.0, 22.5, 24.5, 27.0]
            .iter()
            .map(|&x| Waypoint::new(x, 0.0, 0.0))
            .collect();
        assert_eq!(
            MetaAction::from_future(&slowing).map(|m| m.speed),
            Ok(SpeedAction::SlowDown)
        );
        // A 4 m left offset 60 m ahead is a lane change (angle 3.8°).
        let lane: Vec<Waypoint> = (1..=8)
            .map(|k| Waypoint::new(7.5 * k as f64, 0.5 * k as f64, 0.0))
            .collect();
        assert_eq!(
            MetaAction::from_future(&lane).map(|m| m.direction),
            Ok(DirectionAction::ChangeLaneLeft)
        );
    }

    #[test]
    fn plan_text_round_trip() {
        for speed in SpeedAction::ALL {
            for direction in DirectionAction::ALL {
                let m = MetaAction { speed, direction };
                let back = MetaAction::from_plan_text(&m.plan_text()).expect("own wording");
                if speed == SpeedAction::Stop {
                    assert_eq!(back.speed, SpeedAction::Stop);
                } else {
                    assert_eq!(back, m);
                }
            }
        }
        assert_eq!(
            MetaAction {
                speed: SpeedAction::SlowDown,
                direction: DirectionAction::GoStraight
            }
            .plan_text(),
            "Ego should slow down and go straight."
        );
    }
}
