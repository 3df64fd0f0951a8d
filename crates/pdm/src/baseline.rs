//! The standard reference agents, as trajectories to score: constant velocity, PDM-Closed and
//! the logged human.
//!
//! What it is: NAVSIM's `ConstantVelocityAgent` (speed `|(vx, vy)|` held straight ahead for 8
//! poses at 0.5 s, poses stored as float32 as the agent does), the scene's PDM-Closed reference
//! resampled to 0.5 s in the ego frame (`convert_absolute_to_relative_se2_array`), and the logged
//! human poses.
//! What it is not: the PDM-Closed *planner* (its 15 IDM proposals need a real map); we replay the
//! reference the metric cache stores.
//! Reference: navsim `agents/constant_velocity_agent.py`; `../shared/spec/navsim-pdm.md` §4.1, §7.

use crate::geometry::{normalize_angle, Se2};
use crate::scene::{Scene, TrajectoryLine};

/// Number of poses the agents output (4 s at 0.5 s).
pub(crate) const NUM_POSES: usize = 8;
/// Pose interval (s).
pub(crate) const INTERVAL_S: f64 = 0.5;

/// A reference agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Agent {
    /// Constant speed, straight ahead.
    ConstantVelocity,
    /// The scene's PDM-Closed reference.
    PdmClosed,
    /// The logged human trajectory.
    Human,
}

/// Errors building a baseline trajectory.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BaselineError {
    /// The scene has no logged human (synthetic scenes).
    #[error("scene `{token}`: field `human` is null, so the human agent has no trajectory")]
    NoHuman {
        /// Scene token.
        token: String,
    },
}

/// `pose` expressed in the frame of `origin` (`convert_absolute_to_relative_se2_array`).
pub fn to_ego_frame(origin: Se2, pose: Se2) -> Se2 {
    let theta = -origin.heading;
    let (s, c) = theta.sin_cos();
    let (dx, dy) = (pose.x - origin.x, pose.y - origin.y);
    Se2::new(
        dx * c + dy * -s,
        dx * s + dy * c,
        normalize_angle(pose.heading - origin.heading),
    )
}

/// The agent's trajectory on `scene`.
pub fn trajectory(agent: Agent, scene: &Scene) -> Result<TrajectoryLine, BaselineError> {
    let poses = match agent {
        Agent::ConstantVelocity => {
            let (vx, vy) = (scene.ego.vx, scene.ego.vy);
            let speed = (vx * vx + vy * vy).sqrt();
            (0..NUM_POSES)
                .map(|k| {
                    // The agent builds a float32 array.
                    let x = ((k + 1) as f64 * INTERVAL_S * speed) as f32;
                    Se2::new(x as f64, 0.0, 0.0)
                })
                .collect()
        }
        Agent::PdmClosed => {
            let origin = scene.ego.pose();
            (1..=NUM_POSES)
                .filter_map(|k| scene.pdm_closed.get(k * 5))
                .map(|p| to_ego_frame(origin, *p))
                .collect()
        }
        Agent::Human => scene.human.clone().ok_or_else(|| BaselineError::NoHuman {
            token: scene.token.clone(),
        })?,
    };
    Ok(TrajectoryLine {
        token: scene.token.clone(),
        poses,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ego_frame_inverts_compose() {
        let o = Se2::new(10.0, -3.0, 0.7);
        let rel = Se2::new(4.0, 1.5, -0.2);
        let back = to_ego_frame(o, o.compose(rel));
        assert!((back.x - 4.0).abs() < 1e-12 && (back.y - 1.5).abs() < 1e-12);
        assert!((back.heading + 0.2).abs() < 1e-12);
    }
}
