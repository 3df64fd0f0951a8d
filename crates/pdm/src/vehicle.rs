//! The ego vehicle (nuPlan's Chrysler Pacifica) and oriented-box corners.
//!
//! What it is: the vehicle constants the scorer uses and the corner construction of
//! `pdm_array_representation.state_array_to_coords_array` / nuPlan `OrientedBox` (FL, RL, RR, FR),
//! with the same floating-point expression (`lat·cos(θ+π/2) + lon·cos θ`).
//! What it is not: a vehicle dynamics model (see [`crate::bicycle`]).
//! Reference: `../shared/spec/navsim-pdm.md` §0; nuPlan `get_pacifica_parameters`.

use crate::geometry::{Aabb, Point2};
use std::f64::consts::FRAC_PI_2;

/// Vehicle width (m).
pub(crate) const WIDTH: f64 = 1.1485 * 2.0;
/// Rear axle to front bumper (m).
pub(crate) const FRONT_LENGTH: f64 = 4.049;
/// Rear axle to rear bumper (m).
pub(crate) const REAR_LENGTH: f64 = 1.127;
/// Wheel base (m).
pub const WHEEL_BASE: f64 = 3.089;
/// Half the vehicle length (m): `(front + rear) / 2`.
pub(crate) const HALF_LENGTH: f64 = (FRONT_LENGTH + REAR_LENGTH) / 2.0;
/// Half the vehicle width (m).
pub(crate) const HALF_WIDTH: f64 = WIDTH / 2.0;
/// Rear axle to box centre (m): `half_length − rear_length` (1.461).
pub(crate) const REAR_AXLE_TO_CENTER: f64 = HALF_LENGTH - REAR_LENGTH;

/// Corners of an oriented box about its centre `(cx, cy)` with `heading`, in the order
/// front-left, rear-left, rear-right, front-right (nuPlan's `OrientedBox` / PDM `BBCoordsIndex`).
pub fn box_corners(
    cx: f64,
    cy: f64,
    heading: f64,
    half_length: f64,
    half_width: f64,
) -> [Point2; 4] {
    let (s, c) = heading.sin_cos();
    let (sl, cl) = (heading + FRAC_PI_2).sin_cos();
    let at = |lon: f64, lat: f64| Point2::new(cx + (lat * cl + lon * c), cy + (lat * sl + lon * s));
    [
        at(half_length, half_width),
        at(-half_length, half_width),
        at(-half_length, -half_width),
        at(half_length, -half_width),
    ]
}

/// The ego footprint at one rear-axle pose: the four corners (FL, RL, RR, FR), the box centre and
/// the corners' bounding box (global frame, metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct EgoBox {
    /// Corners FL, RL, RR, FR.
    pub corners: [Point2; 4],
    /// Box centre (rear axle + 1.461 m along the heading).
    pub center: Point2,
    /// Bounding box of the corners.
    pub bbox: Aabb,
}

impl EgoBox {
    /// The footprint of the ego with its rear axle at `(x, y)` and `heading`.
    pub(crate) fn at(x: f64, y: f64, heading: f64) -> Self {
        let (s, c) = heading.sin_cos();
        let center = Point2::new(x + REAR_AXLE_TO_CENTER * c, y + REAR_AXLE_TO_CENTER * s);
        let corners = box_corners(center.x, center.y, heading, HALF_LENGTH, HALF_WIDTH);
        Self {
            corners,
            center,
            bbox: Aabb::of(&corners),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_match_spec() {
        assert_eq!(HALF_LENGTH, 2.588);
        assert_eq!(HALF_WIDTH, 1.1485);
        assert!((REAR_AXLE_TO_CENTER - 1.461).abs() < 1e-15);
    }

    #[test]
    fn corners_in_order() {
        let b = EgoBox::at(0.0, 0.0, 0.0);
        let fl = b.corners[0];
        assert!((fl.x - (1.461 + 2.588)).abs() < 1e-12 && (fl.y - 1.1485).abs() < 1e-12);
        let rr = b.corners[2];
        assert!((rr.x - (1.461 - 2.588)).abs() < 1e-12 && (rr.y + 1.1485).abs() < 1e-12);
    }
}
