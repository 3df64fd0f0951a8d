//! Words for objects: categories, descriptions and relative positions.
//!
//! What it is: the text the labels carry — a category from the paper's focus table
//! (vehicle, traffic light, stop sign, pedestrian, bicycle, other), a description such as
//! `white car` or `red traffic light`, and a relative position in the ego frame (x forward,
//! y left) such as `ahead in the ego lane, 18 m away`.
//! What it is not: free-form captioning.

use crate::actor::{Actor, ActorClass};
use crate::geometry::{Pose, V2};
use crate::lights::LightState;
use focusdrive_data::sample::FocusCategory;

/// The focus category of an actor class.
pub fn category(class: ActorClass) -> FocusCategory {
    match class {
        ActorClass::Car | ActorClass::Truck | ActorClass::Bus => FocusCategory::Vehicle,
        ActorClass::Pedestrian => FocusCategory::Pedestrian,
        ActorClass::Cyclist => FocusCategory::Bicycle,
        ActorClass::TrafficCone | ActorClass::Barrier => FocusCategory::Other,
    }
}

/// `white car`, `pedestrian`, `traffic cone`, …
pub(crate) fn describe_actor(actor: &Actor) -> String {
    match actor.class {
        ActorClass::Car | ActorClass::Truck | ActorClass::Bus => {
            format!("{} {}", actor.colour.name, actor.class.noun())
        }
        c => c.noun().to_string(),
    }
}

/// `red traffic light`, …
pub(crate) fn describe_light(state: LightState) -> String {
    let colour = match state {
        LightState::Red => "red",
        LightState::Yellow => "yellow",
        LightState::Green => "green",
    };
    format!("{colour} traffic light")
}

/// Where an object is relative to the ego: `pose` and `velocity` in the ego frame at t0.
/// `in_corridor` says it is in the ego's lane ahead.
pub fn relation(pose: Pose, velocity: V2, in_corridor: bool) -> &'static str {
    let speed = velocity.norm();
    let rel_heading = velocity.y.atan2(velocity.x).abs();
    let side_left = pose.y > 0.0;
    if speed > 0.5 && (0.8..2.35).contains(&rel_heading) {
        return if side_left {
            "crossing from the left"
        } else {
            "crossing from the right"
        };
    }
    if in_corridor {
        return "ahead in the ego lane";
    }
    if speed > 0.5 && rel_heading >= 2.35 {
        return "oncoming";
    }
    if side_left {
        "ahead on the left"
    } else {
        "ahead on the right"
    }
}

/// The relative position with the distance, e.g. `ahead in the ego lane, 18 m away`.
pub fn relative_position(pose: Pose, velocity: V2, in_corridor: bool) -> String {
    format!(
        "{}, {:.0} m away",
        relation(pose, velocity, in_corridor),
        pose.x.hypot(pose.y)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relations() {
        let still = V2::default();
        assert_eq!(
            relation(Pose::new(20.0, 0.0, 0.0), still, true),
            "ahead in the ego lane"
        );
        assert_eq!(
            relation(Pose::new(20.0, -4.0, 0.0), still, false),
            "ahead on the right"
        );
        assert_eq!(
            relation(Pose::new(20.0, 3.5, 0.0), V2::new(-8.0, 0.0), false),
            "oncoming"
        );
        assert_eq!(
            relation(Pose::new(20.0, -5.0, 0.0), V2::new(0.0, 1.3), false),
            "crossing from the right"
        );
        assert_eq!(
            relative_position(Pose::new(18.2, 0.0, 0.0), still, true),
            "ahead in the ego lane, 18 m away"
        );
    }
}
