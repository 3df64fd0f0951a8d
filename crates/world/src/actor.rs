//! Traffic participants: classes, sizes, colours and behaviours.
//!
//! What it is: the description of every object of a scene before it is simulated —
//! vehicles that follow lanes (IDM car following, red lights, yielding), pedestrians that
//! walk (waiting for their signal at crosswalks), cyclists that ride lanes, and static
//! objects. Sizes are metres (length along the heading × width × height).
//! What it is not: the simulation (see [`crate::sim`]).

use crate::geometry::{Path, Pose};
use crate::lights::LightGroup;
use focusdrive_pdm::scene::ObjectType;
use serde::{Deserialize, Serialize};

/// What an object is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActorClass {
    /// Passenger car.
    Car,
    /// Box truck.
    Truck,
    /// Bus.
    Bus,
    /// Pedestrian.
    Pedestrian,
    /// Cyclist on a bicycle.
    Cyclist,
    /// Traffic cone.
    TrafficCone,
    /// Road barrier.
    Barrier,
}

impl ActorClass {
    /// Default (length, width, height), metres.
    pub fn size(self) -> (f64, f64, f64) {
        match self {
            ActorClass::Car => (4.6, 1.9, 1.5),
            ActorClass::Truck => (8.0, 2.5, 3.2),
            ActorClass::Bus => (11.0, 2.6, 3.1),
            ActorClass::Pedestrian => (0.5, 0.6, 1.75),
            ActorClass::Cyclist => (1.8, 0.6, 1.7),
            ActorClass::TrafficCone => (0.4, 0.4, 0.7),
            ActorClass::Barrier => (2.0, 0.4, 1.0),
        }
    }

    /// The nuPlan tracked-object type it exports as.
    pub(crate) fn object_type(self) -> ObjectType {
        match self {
            ActorClass::Car | ActorClass::Truck | ActorClass::Bus => ObjectType::Vehicle,
            ActorClass::Pedestrian => ObjectType::Pedestrian,
            ActorClass::Cyclist => ObjectType::Bicycle,
            ActorClass::TrafficCone => ObjectType::TrafficCone,
            ActorClass::Barrier => ObjectType::Barrier,
        }
    }

    /// The word used in descriptions.
    pub fn noun(self) -> &'static str {
        match self {
            ActorClass::Car => "car",
            ActorClass::Truck => "truck",
            ActorClass::Bus => "bus",
            ActorClass::Pedestrian => "pedestrian",
            ActorClass::Cyclist => "cyclist",
            ActorClass::TrafficCone => "traffic cone",
            ActorClass::Barrier => "barrier",
        }
    }
}

/// A named body colour.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Colour {
    /// Name used in descriptions (`white`, …).
    pub name: &'static str,
    /// sRGB.
    pub rgb: [u8; 3],
}

/// Clothing of pedestrians (described as "dark").
pub(crate) const PEDESTRIAN_COLOUR: Colour = Colour {
    name: "dark",
    rgb: [60, 50, 70],
};

/// Body colours of vehicles.
pub(crate) const VEHICLE_COLOURS: [Colour; 6] = [
    Colour {
        name: "white",
        rgb: [225, 225, 220],
    },
    Colour {
        name: "black",
        rgb: [30, 30, 34],
    },
    Colour {
        name: "silver",
        rgb: [160, 164, 170],
    },
    Colour {
        name: "red",
        rgb: [170, 30, 30],
    },
    Colour {
        name: "blue",
        rgb: [35, 70, 160],
    },
    Colour {
        name: "dark green",
        rgb: [30, 85, 55],
    },
];

/// Intelligent-driver-model parameters (Treiber et al. 2000).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Idm {
    /// Desired speed, m/s.
    pub v0: f64,
    /// Maximum acceleration, m/s².
    pub a_max: f64,
    /// Comfortable deceleration, m/s².
    pub b: f64,
    /// Minimum gap, m.
    pub s0: f64,
    /// Time headway, s.
    pub headway: f64,
}

/// How an object moves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Behaviour {
    /// It stays at a box-centre pose.
    Static {
        /// Box centre and heading.
        pose: Pose,
    },
    /// It drives along a path (box centre on the path) with IDM, stopping at red lights.
    Drive {
        /// The path (lane sequence).
        path: Path,
        /// Arc length at the simulation start, m.
        s: f64,
        /// Speed at the simulation start, m/s.
        v: f64,
        /// Car-following parameters.
        idm: Idm,
        /// Stop lines on the path: `(arc length, controlling group)`.
        stops: Vec<(f64, LightGroup)>,
        /// A scripted stop: from time `.0` (s) it brakes for a virtual obstacle at arc length `.1`.
        stop_event: Option<(f64, f64)>,
    },
    /// It walks along a path at constant speed from a start time.
    Walk {
        /// The path.
        path: Path,
        /// Arc length at the simulation start, m.
        s: f64,
        /// Walking speed, m/s.
        speed: f64,
        /// It starts walking at this time (s); before, it stands.
        start: f64,
        /// At a crosswalk: it also waits until this group shows green.
        wait_for: Option<LightGroup>,
    },
}

/// One object of a scene.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Actor {
    /// Track token.
    pub id: String,
    /// Class.
    pub class: ActorClass,
    /// Colour (vehicles; others use a class colour).
    pub colour: Colour,
    /// Length along the heading, m.
    pub length: f64,
    /// Width, m.
    pub width: f64,
    /// Height, m.
    pub height: f64,
    /// Motion.
    pub behaviour: Behaviour,
}
