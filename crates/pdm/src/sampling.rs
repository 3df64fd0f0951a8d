//! How a submitted trajectory is sampled in time: NAVSIM's `TrajectorySampling` of a `Trajectory`.
//!
//! What it is: the interval between poses (the first pose lies one interval after t0) and, as
//! NAVSIM's `Trajectory` asserts, the horizon the poses must span — NAVSIM's default
//! `TrajectorySampling(time_horizon=4, interval_length=0.5)` is 8 poses at 0.5 s. Any sampling is
//! resampled to the scorer's 41 states at 0.1 s exactly as upstream `transform_trajectory` +
//! `get_trajectory_as_array` do ([`crate::interpolate::agent_reference`]): key times
//! `t0 + Δ·(k + 1)`, linear interpolation, the last pose held past the trajectory's end.
//! A trajectory whose length is not the sampling's is refused naming both.
//! What it is not: a resampler of its own (upstream's interpolation is the only one), nor a
//! check of the poses' values.
//! Reference: navsim `navsim/common/dataclasses.py` (`Trajectory`), `navsim/evaluate/pdm_score.py`
//! (`transform_trajectory`), nuplan-devkit `trajectory_sampling.py`; golden cases at 10 Hz and
//! 2 Hz in `tests/fixtures/pdm/sampling.jsonl` (`tools/golden/pdm_sampling.py`).

use std::fmt;

/// NAVSIM's interval between trajectory poses (s): 2 Hz.
pub const NAVSIM_INTERVAL_S: f64 = 0.5;
/// NAVSIM's trajectory horizon (s): 8 poses at 0.5 s.
pub const NAVSIM_HORIZON_S: f64 = 4.0;
/// How close `horizon / interval` must be to a whole number (relative).
const WHOLE_TOL: f64 = 1e-9;

/// The time sampling of a submitted trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sampling {
    interval_s: f64,
    horizon_s: Option<f64>,
}

/// A sampling that cannot be, or a trajectory that does not fit its sampling.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SamplingError {
    /// The interval is not a positive finite number of seconds.
    #[error("interval {interval_s} s: expected a positive number of seconds (NAVSIM's is 0.5)")]
    Interval {
        /// The interval given (s).
        interval_s: f64,
    },
    /// The horizon is not a positive whole multiple of the interval.
    #[error(
        "horizon {horizon_s} s: expected a positive whole multiple of the interval {interval_s} s"
    )]
    Horizon {
        /// The horizon given (s).
        horizon_s: f64,
        /// The interval (s).
        interval_s: f64,
    },
    /// The trajectory has no poses.
    #[error("the trajectory has no poses")]
    Empty,
    /// The trajectory's length is not the one its sampling says.
    #[error(
        "the trajectory has {poses} poses ({span} s at {interval_s} s), but its sampling ({interval_s} s interval, {horizon_s} s horizon) says {expected} poses; give the trajectory's own sampling (e.g. interval 0.1 for 10 Hz poses), or no horizon to score any length as NAVSIM's pdm_score does",
        span = *poses as f64 * interval_s
    )]
    Length {
        /// Poses in the trajectory.
        poses: usize,
        /// The sampling's interval (s).
        interval_s: f64,
        /// The sampling's horizon (s).
        horizon_s: f64,
        /// Poses the sampling says.
        expected: usize,
    },
}

impl Default for Sampling {
    /// NAVSIM's: 8 poses at 0.5 s.
    fn default() -> Self {
        Self::NAVSIM
    }
}

impl Sampling {
    /// NAVSIM's default `TrajectorySampling(time_horizon=4, interval_length=0.5)`.
    pub const NAVSIM: Sampling = Sampling {
        interval_s: NAVSIM_INTERVAL_S,
        horizon_s: Some(NAVSIM_HORIZON_S),
    };

    /// Poses every `interval_s` seconds; with `horizon_s`, exactly `horizon_s / interval_s`
    /// of them (NAVSIM's `Trajectory`), without, any number (as `pdm_score` takes a
    /// `TrajectorySampling(num_poses=len(poses), interval_length=interval_s)`).
    pub fn new(interval_s: f64, horizon_s: Option<f64>) -> Result<Self, SamplingError> {
        if !(interval_s.is_finite() && interval_s > 0.0) {
            return Err(SamplingError::Interval { interval_s });
        }
        if let Some(h) = horizon_s {
            let ratio = h / interval_s;
            let whole = ratio.round();
            if !(h.is_finite() && h > 0.0 && whole >= 1.0)
                || (ratio - whole).abs() > WHOLE_TOL * whole
            {
                return Err(SamplingError::Horizon {
                    horizon_s: h,
                    interval_s,
                });
            }
        }
        Ok(Self {
            interval_s,
            horizon_s,
        })
    }

    /// The interval between poses (s).
    pub(crate) fn interval_s(&self) -> f64 {
        self.interval_s
    }

    /// The number of poses the sampling says, if its horizon is fixed.
    pub fn num_poses(&self) -> Option<usize> {
        self.horizon_s
            .map(|h| (h / self.interval_s).round() as usize)
    }

    /// Checks that a trajectory of `poses` poses fits the sampling.
    pub fn check(&self, poses: usize) -> Result<(), SamplingError> {
        if poses == 0 {
            return Err(SamplingError::Empty);
        }
        match (self.horizon_s, self.num_poses()) {
            (Some(horizon_s), Some(expected)) if expected != poses => Err(SamplingError::Length {
                poses,
                interval_s: self.interval_s,
                horizon_s,
                expected,
            }),
            _ => Ok(()),
        }
    }
}

impl fmt::Display for Sampling {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.horizon_s {
            Some(h) => write!(f, "{} s interval, {} s horizon", self.interval_s, h),
            None => write!(f, "{} s interval, any horizon", self.interval_s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn navsim_default_is_eight_poses_at_half_a_second() {
        assert_eq!(Sampling::default().num_poses(), Some(8));
        assert!(Sampling::NAVSIM.check(8).is_ok());
        let e = Sampling::NAVSIM.check(7).unwrap_err();
        assert_eq!(
            e,
            SamplingError::Length {
                poses: 7,
                interval_s: 0.5,
                horizon_s: 4.0,
                expected: 8
            }
        );
        let msg = e.to_string();
        assert!(msg.contains("7 poses (3.5 s at 0.5 s)"), "{msg}");
        assert!(msg.contains("says 8 poses"), "{msg}");
        // 10 Hz poses read as 2 Hz: named, not scored over 20 s.
        assert!(Sampling::NAVSIM.check(40).is_err());
    }

    #[test]
    fn ten_hz_and_open_horizons() {
        let ten = Sampling::new(0.1, Some(4.0)).unwrap();
        assert_eq!(ten.num_poses(), Some(40));
        assert!(ten.check(40).is_ok());
        assert!(ten.check(8).is_err());
        let any = Sampling::new(0.5, None).unwrap();
        assert!(any.check(1).is_ok() && any.check(40).is_ok());
        assert_eq!(any.check(0), Err(SamplingError::Empty));
        assert_eq!(
            Sampling::new(0.25, Some(6.0)).unwrap().num_poses(),
            Some(24)
        );
    }

    #[test]
    fn impossible_samplings_are_refused() {
        for bad in [0.0, -0.5, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                Sampling::new(bad, Some(4.0)),
                Err(SamplingError::Interval { .. })
            ));
        }
        assert!(matches!(
            Sampling::new(0.3, Some(4.0)),
            Err(SamplingError::Horizon { .. })
        ));
        assert!(matches!(
            Sampling::new(0.5, Some(0.0)),
            Err(SamplingError::Horizon { .. })
        ));
        assert!(matches!(
            Sampling::new(0.5, Some(0.2)),
            Err(SamplingError::Horizon { .. })
        ));
    }
}
