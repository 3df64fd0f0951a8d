//! Waypoint text: `[x, y, heading], …` with exactly two decimals.
//!
//! What it is: the `<answer>` payload of App. A.3.2 — 8 ego-frame poses
//! (x forward, y left, metres; heading radians; rear axle) at 0.5 s steps, printed as
//! `[x, y, heading]` joined by `", "`, every number with exactly 2 digits after the point.
//! What it is not: the parser (see [`crate::parse`]).

use serde::{Deserialize, Serialize};

/// Number of waypoints the protocol asks for (4 s at 0.5 s).
pub const NUM_WAYPOINTS: usize = 8;

/// Time between two waypoints, seconds.
pub const WAYPOINT_INTERVAL_S: f64 = 0.5;

/// One ego-frame pose: x forward and y left in metres, heading in radians (rear axle).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Waypoint {
    /// Forward offset, metres.
    pub x: f64,
    /// Left offset, metres.
    pub y: f64,
    /// Heading relative to the current ego heading, radians (counter-clockwise).
    pub heading: f64,
}

impl Waypoint {
    /// A waypoint from its three numbers.
    pub fn new(x: f64, y: f64, heading: f64) -> Self {
        Self { x, y, heading }
    }

    /// The waypoint rounded to what its text can hold (2 decimals), as a reader sees it.
    pub fn rounded(self) -> Self {
        let r = |v: f64| (format!("{v:.2}")).parse::<f64>().unwrap_or(v);
        Self::new(r(self.x), r(self.y), r(self.heading))
    }
}

/// Formats one number with exactly two decimals.
///
/// Quirk kept from Python's `f"{v:.2f}"` (which the reference data pipelines use):
/// values in (-0.005, 0) print as `-0.00`. Rust's `{:.2}` behaves the same way.
pub fn fmt2(v: f64) -> String {
    format!("{v:.2}")
}

/// Formats waypoints as `[x, y, heading], [x, y, heading], …`.
pub fn waypoints_text(poses: &[Waypoint]) -> String {
    poses
        .iter()
        .map(|p| format!("[{}, {}, {}]", fmt2(p.x), fmt2(p.y), fmt2(p.heading)))
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_decimals_exactly() {
        let text = waypoints_text(&[
            Waypoint::new(1.0, -0.004, 0.125),
            Waypoint::new(12.345, 2.0, -1.0),
        ]);
        assert_eq!(text, "[1.00, -0.00, 0.12], [12.35, 2.00, -1.00]");
    }
}
