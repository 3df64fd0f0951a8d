//! Risk screening: time to collision, the driving safety field, and traffic control.
//!
//! What it is: the screen of `../shared/spec/gaze-metrics-and-data.md` §5 applied to every
//! object at t0, in the ego frame:
//!
//! * **TTC** — for objects in the ego's lane corridor ahead (lateral gap below the half
//!   widths + 0.3 m), the 1-D car-following form `(x_lead − x_ego − L_lead) / (v_ego −
//!   v_lead)` with `x_lead − L_lead` the lead's rear and `x_ego` the ego's front bumper;
//!   for the others, the 2-D constant-velocity disc form (smallest `t ≥ 0` with
//!   `|p + t·u| = R`, only when `p·u < 0`), with discs of radius half-width + 0.5 m (ours:
//!   whole-length discs would flag every car passing in the next lane);
//! * **safety field** — the kinetic field of Wang et al. (2015) at the ego's front bumper,
//!   `E = G·R·M_j / |r|^k1 · exp(k2·v_j·cos θ)`, virtual mass `M = m·(1.566e-14·v^6.687 +
//!   0.3345)`, and the force on the ego `F = |E|·M_ego·R·(1 + D)`. The paper's calibrated
//!   constants are not public (spec §5.2); ours are [`G`], [`K1`], [`K2`], [`DRIVER_RISK`]
//!   and the class masses, with the threshold [`TAU_FIELD`] set so that a stopped car about
//!   10 m ahead of an ego at 10 m/s fires. The field is evaluated only for objects within
//!   [`NEAR_PATH_M`] of the ego's lane corridor (ours: the field is nearly isotropic, and
//!   without this every car in the next lane would fire);
//! * **traffic control** — the signal of the ego's next stop line within 60 m when it shows
//!   red or yellow.
//!
//! An object is flagged when TTC < [`TAU_TTC`] s, F > [`TAU_FIELD`] or its light is red /
//! yellow; the rule that fired is reported. Risk in [0, 1] ranks the candidates:
//! `max((τ − TTC)/τ, F/(F + τ_F), light term)`, the light term 0.8 for red, 0.6 for yellow.
//!
//! [`interaction`] adds the interaction cues on recorded trajectories (post-encroachment
//! time, entries into the ego's path) that the annotation screening uses.
//! What it is not: the VLM-assisted candidate proposal or the human review of App. A.3.1.

pub mod interaction;

use crate::actor::ActorClass;
use crate::geometry::{Pose, V2};
use crate::lights::LightState;
use crate::sim::{EGO_FRONT, EGO_WIDTH};
use serde::Serialize;

/// TTC threshold, s.
pub const TAU_TTC: f64 = 3.0;
/// Safety-field force threshold (units of the constants below).
pub const TAU_FIELD: f64 = 30.0;
/// Field constant G.
pub const G: f64 = 0.001;
/// Distance exponent k1.
pub(crate) const K1: f64 = 1.0;
/// Speed coefficient k2, s/m.
pub(crate) const K2: f64 = 0.05;
/// Driver-risk factor D of the ego.
pub(crate) const DRIVER_RISK: f64 = 0.2;
/// Ego mass, kg.
pub(crate) const EGO_MASS: f64 = 2000.0;

/// Mass of an object class, kg.
pub(crate) fn class_mass(class: ActorClass) -> f64 {
    match class {
        ActorClass::Car => 1500.0,
        ActorClass::Truck => 8000.0,
        ActorClass::Bus => 12000.0,
        ActorClass::Pedestrian => 70.0,
        ActorClass::Cyclist => 90.0,
        ActorClass::TrafficCone => 5.0,
        ActorClass::Barrier => 50.0,
    }
}

/// Virtual mass at speed `v` (m/s) of mass `m` (Wang et al. 2016, Eq. 17).
pub(crate) fn virtual_mass(m: f64, v: f64) -> f64 {
    m * (1.566e-14 * v.abs().powf(6.687) + 0.3345)
}

/// 2-D constant-velocity disc TTC: relative position `p`, relative velocity `u`, radius sum `r`.
pub(crate) fn ttc_disc(p: V2, u: V2, r: f64) -> Option<f64> {
    let c = p.dot(p) - r * r;
    if c <= 0.0 {
        return Some(0.0);
    }
    if p.dot(u) >= 0.0 {
        return None;
    }
    let (a, b) = (u.dot(u), 2.0 * p.dot(u));
    let disc = b * b - 4.0 * a * c;
    (disc >= 0.0 && a > 0.0)
        .then(|| (-b - disc.sqrt()) / (2.0 * a))
        .filter(|t| *t >= 0.0)
}

/// 1-D car-following TTC: gap (m) between the ego's front and the lead's rear, speeds (m/s).
pub(crate) fn ttc_follow(gap: f64, v_ego: f64, v_lead: f64) -> Option<f64> {
    (v_ego > v_lead).then(|| gap.max(0.0) / (v_ego - v_lead))
}

/// Kinetic-field force on the ego from an object of mass `m` at ego-frame offset `r_obj`
/// (from the ego's front bumper), moving with ego-frame velocity `v_obj`, the ego at speed `v_ego`.
pub fn safety_field(m: f64, r_obj: V2, v_obj: V2, v_ego: f64) -> f64 {
    let r = r_obj.scale(-1.0); // from the object to the ego
    let dist = r.norm().max(0.5);
    let speed = v_obj.norm();
    let cos_theta = if speed > 1e-6 {
        v_obj.dot(r) / (speed * dist)
    } else {
        0.0
    };
    let e = G * virtual_mass(m, speed) / dist.powf(K1) * (K2 * speed * cos_theta).exp();
    e * virtual_mass(EGO_MASS, v_ego) * (1.0 + DRIVER_RISK)
}

/// The screen of one object.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Screen {
    /// TTC, s (None: no collision course).
    pub ttc: Option<f64>,
    /// Safety-field force.
    pub field: f64,
    /// The rule that fired, if any.
    pub rule: Option<&'static str>,
    /// Risk in [0, 1].
    pub risk: f64,
}

/// Where an object is relative to the ego's route.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathRelation {
    /// In the ego's lane corridor ahead (car-following TTC applies).
    Corridor,
    /// Within [`NEAR_PATH_M`] of the corridor (the safety field applies).
    Near,
    /// Further away (only the 2-D TTC applies).
    Off,
}

/// Lateral margin beyond the corridor within which the safety field is evaluated, m.
pub const NEAR_PATH_M: f64 = 1.0;

/// Screens an object: `pose` its box centre and `velocity` (both ego frame at t0), its
/// size, where it is relative to the ego's route, the ego speed.
pub fn screen_object(
    class: ActorClass,
    pose: Pose,
    velocity: V2,
    (length, width): (f64, f64),
    path: PathRelation,
    v_ego: f64,
) -> Screen {
    let in_corridor = path == PathRelation::Corridor;
    let front = V2::new(EGO_FRONT, 0.0);
    let ttc = if in_corridor && pose.x > 0.0 {
        ttc_follow(pose.x - length / 2.0 - EGO_FRONT, v_ego, velocity.x)
    } else {
        let p = pose.pos().minus(V2::new(EGO_FRONT - 2.588, 0.0));
        ttc_disc(
            p,
            velocity.minus(V2::new(v_ego, 0.0)),
            EGO_WIDTH / 2.0 + width / 2.0 + 1.0,
        )
    };
    // Ours: off-path objects (parked or passing traffic in other lanes) are screened by TTC only.
    let field = if path == PathRelation::Off {
        0.0
    } else {
        safety_field(class_mass(class), pose.pos().minus(front), velocity, v_ego)
    };
    let ttc_term = ttc.map_or(0.0, |t| ((TAU_TTC - t) / TAU_TTC).clamp(0.0, 1.0));
    let field_term = field / (field + TAU_FIELD);
    let rule = if ttc.is_some_and(|t| t < TAU_TTC) {
        Some("ttc")
    } else if field > TAU_FIELD {
        Some("safety_field")
    } else {
        None
    };
    Screen {
        ttc,
        field,
        rule,
        risk: ttc_term.max(field_term),
    }
}

/// Screens the ego's signal: `distance` (m) from the front bumper to its stop line.
pub(crate) fn screen_light(state: LightState, distance: f64) -> Screen {
    let (rule, risk) = match state {
        LightState::Red if distance < 60.0 => (Some("traffic_light"), 0.8),
        LightState::Yellow if distance < 60.0 => (Some("traffic_light"), 0.6),
        _ => (None, 0.0),
    };
    Screen {
        ttc: None,
        field: 0.0,
        rule,
        risk,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ttc_by_hand() {
        // Closing head-on at 10 m/s from 25 m with R = 5: hits at 2 s.
        assert_eq!(
            ttc_disc(V2::new(25.0, 0.0), V2::new(-10.0, 0.0), 5.0),
            Some(2.0)
        );
        // Moving apart: none; passing at 6 m lateral with R = 5: none.
        assert_eq!(ttc_disc(V2::new(25.0, 0.0), V2::new(10.0, 0.0), 5.0), None);
        assert_eq!(ttc_disc(V2::new(25.0, 6.0), V2::new(-10.0, 0.0), 5.0), None);
        assert_eq!(ttc_follow(20.0, 15.0, 5.0), Some(2.0));
        assert_eq!(ttc_follow(20.0, 5.0, 15.0), None);
    }

    #[test]
    fn virtual_mass_formula() {
        assert!((virtual_mass(1000.0, 0.0) - 334.5).abs() < 1e-9);
        let v10 = 1000.0 * (1.566e-14 * 10f64.powf(6.687) + 0.3345);
        assert!((virtual_mass(1000.0, 10.0) - v10).abs() < 1e-9);
    }

    #[test]
    fn stopped_car_ahead_fires_and_far_car_does_not() {
        let near = screen_object(
            ActorClass::Car,
            Pose::new(EGO_FRONT + 12.3, 0.0, 0.0),
            V2::default(),
            (4.6, 1.9),
            PathRelation::Corridor,
            10.0,
        );
        assert_eq!(near.rule, Some("ttc"));
        let far = screen_object(
            ActorClass::Car,
            Pose::new(80.0, 0.0, 0.0),
            V2::new(10.0, 0.0),
            (4.6, 1.9),
            PathRelation::Corridor,
            10.0,
        );
        let oncoming = screen_object(
            ActorClass::Truck,
            Pose::new(60.0, 3.5, std::f64::consts::PI),
            V2::new(-12.0, 0.0),
            (8.0, 2.5),
            PathRelation::Off,
            10.0,
        );
        assert_eq!(oncoming.rule, None);
        // A stopped car 10 m ahead of an ego at 10 m/s, beside the corridor: F ≈ 31.6 > 30 fires the field.
        let parked = screen_object(
            ActorClass::Car,
            Pose::new(EGO_FRONT + 10.0 + 2.3, -3.3, 0.0),
            V2::default(),
            (4.6, 1.9),
            PathRelation::Near,
            10.0,
        );
        assert_eq!(parked.rule, Some("safety_field"), "{parked:?}");
        assert_eq!(far.rule, None);
        assert!(near.risk > far.risk);
    }
}
