//! One planning sample: what a FocusDrive planner sees and is trained on for one token.
//!
//! What it is: the record of `samples.jsonl` in the planning layout ([`crate::layout`]):
//! the front-camera image (a path relative to the split folder), the NAVSIM command, the
//! ego status, the ego history and future, and the optional labels (meta-action plan,
//! driving focus — with, for the multi-focus variant beyond the paper, further ordered foci —
//! warm-up objects). Frames and units follow NAVSIM
//! (`../shared/spec/gaze-metrics-and-data.md` §4): poses are of the rear axle in the ego
//! frame at t0 (x forward, y left, metres; heading radians), velocity and acceleration in
//! the ego body frame (m/s, m/s²); image boxes are pixels of the stored image (u right, v
//! down) and locations normalised to [0, 1].
//! What it is not: the PDM scene (that is `pdm_scenes.jsonl`, `focusdrive-pdm`'s format).

use focusdrive_format::{DrivingCommand, MetaAction, Waypoint};
use serde::{Deserialize, Serialize};

/// Ego velocity and acceleration at t0 (NAVSIM `ego_dynamic_state`), body frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EgoStatus {
    /// Forward velocity, m/s.
    pub vx: f64,
    /// Leftward velocity, m/s.
    pub vy: f64,
    /// Forward acceleration, m/s².
    pub ax: f64,
    /// Leftward acceleration, m/s².
    pub ay: f64,
}

/// A past ego pose in the ego frame at t0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HistoryPose {
    /// Time relative to t0, s (≤ 0).
    pub t: f64,
    /// Forward, m.
    pub x: f64,
    /// Left, m.
    pub y: f64,
    /// Heading, rad.
    pub heading: f64,
}

/// Pinhole intrinsics of the stored image, px (absent for NAVSIM exports that lack them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Focal length, px.
    pub focal: f64,
    /// Principal point u, px.
    pub cx: f64,
    /// Principal point v, px.
    pub cy: f64,
}

/// Category of a focus object (the paper's Table of focus categories).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FocusCategory {
    /// Car, truck or bus.
    Vehicle,
    /// Traffic light.
    TrafficLight,
    /// Stop sign.
    StopSign,
    /// Pedestrian.
    Pedestrian,
    /// Bicycle / cyclist.
    Bicycle,
    /// Anything else (cones, barriers).
    Other,
}

/// An object located in the image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectLabel {
    /// Track token (or light id).
    pub token: String,
    /// Category.
    pub category: FocusCategory,
    /// Description, e.g. `white car` (no relative position).
    pub description: String,
    /// Relative position, e.g. `ahead in the ego lane, 18 m away`.
    pub relative_position: String,
    /// Image box `[u0, v0, u1, v1]`, px.
    pub image_box: [f64; 4],
    /// Normalised box centre `[u, v]`.
    pub location: [f64; 2],
}

/// The decision-relevant object of a scene, as the risk screen found it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FocusLabel {
    /// The object.
    pub object: ObjectLabel,
    /// The screening rule that fired: `ttc`, `safety_field` or `traffic_light` (the world's
    /// extra foci also `risk`: no rule fired, relevant by the risk score).
    pub rule: String,
    /// Risk score in [0, 1] used to rank candidates.
    pub risk: f64,
    /// Time to collision, s, when finite.
    pub ttc_s: Option<f64>,
    /// Driving-safety-field force on the ego (arbitrary units, see the world's risk module).
    pub safety_field: f64,
}

/// One planning sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanningSample {
    /// NAVSIM token.
    pub token: String,
    /// Log name.
    pub log_name: String,
    /// Time of t0, µs.
    pub timestamp_us: i64,
    /// Front-camera image, relative to the split folder.
    pub image: String,
    /// Image width, px.
    pub image_width: u32,
    /// Image height, px.
    pub image_height: u32,
    /// Intrinsics, when known.
    pub intrinsics: Option<Intrinsics>,
    /// NAVSIM one-hot `driving_command` `[left, straight, right, unknown]`.
    pub driving_command: [u8; 4],
    /// Ego velocity and acceleration.
    pub ego: EgoStatus,
    /// Past poses at 2 Hz, oldest first, ending with the current pose (t = 0, the origin).
    pub history: Vec<HistoryPose>,
    /// Logged future: 8 poses at 0.5 … 4.0 s.
    pub future: Vec<Waypoint>,
    /// Meta-action plan of the future, when labelled.
    pub meta_action: Option<MetaAction>,
    /// Driving focus, when the scene is focus-annotated (the most relevant one).
    pub focus: Option<FocusLabel>,
    /// Further foci after [`Self::focus`], in decreasing relevance (the multi-focus variant's
    /// labels; only with a focus). Absent from a file when empty, so single-focus files read
    /// and write unchanged.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra_foci: Vec<FocusLabel>,
    /// Objects for the reference warm-up (may be empty).
    pub objects: Vec<ObjectLabel>,
}

impl PlanningSample {
    /// Every focus in order: [`Self::focus`], then [`Self::extra_foci`].
    pub fn foci(&self) -> impl Iterator<Item = &FocusLabel> {
        self.focus.iter().chain(&self.extra_foci)
    }

    /// The command, checked.
    pub fn command(&self) -> Result<DrivingCommand, focusdrive_format::FormatError> {
        let v: Vec<f64> = self.driving_command.iter().map(|&x| x as f64).collect();
        DrivingCommand::from_one_hot(&v)
    }

    /// Checks counts and values: 8 finite future poses, history times ≤ 0 and increasing,
    /// a one-hot command, normalised locations in [0, 1], extra foci only after a focus.
    /// Returns the field and problem.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let bad = |f: &str, p: String| Err((f.to_string(), p));
        if self.token.is_empty() {
            return bad("token", "must not be empty".into());
        }
        if self.future.len() != focusdrive_format::NUM_WAYPOINTS {
            return bad(
                "future",
                format!("expected 8 poses at 0.5 … 4.0 s, got {}", self.future.len()),
            );
        }
        for (i, w) in self.future.iter().enumerate() {
            if !(w.x.is_finite() && w.y.is_finite() && w.heading.is_finite()) {
                return bad(&format!("future[{i}]"), "expected finite numbers".into());
            }
        }
        let mut prev = f64::NEG_INFINITY;
        for (i, h) in self.history.iter().enumerate() {
            if !(h.t <= 0.0 && h.t > prev) {
                return bad(
                    &format!("history[{i}].t"),
                    format!("times must be ≤ 0 and increasing, got {} after {prev}", h.t),
                );
            }
            prev = h.t;
        }
        if let Err(e) = self.command() {
            return bad("driving_command", e.to_string());
        }
        if self.focus.is_none() && !self.extra_foci.is_empty() {
            return bad(
                "extra_foci",
                format!(
                    "{} extra foci but no `focus`: the most relevant focus comes first",
                    self.extra_foci.len()
                ),
            );
        }
        for (name, o) in self
            .focus
            .iter()
            .map(|f| ("focus.object", &f.object))
            .chain(
                self.extra_foci
                    .iter()
                    .map(|f| ("extra_foci[].object", &f.object)),
            )
            .chain(self.objects.iter().map(|o| ("objects[]", o)))
        {
            if !o.location.iter().all(|v| (0.0..=1.0).contains(v)) {
                return bad(
                    &format!("{name}.location"),
                    format!(
                        "expected normalised coordinates in [0, 1], got {:?}",
                        o.location
                    ),
                );
            }
        }
        Ok(())
    }
}
