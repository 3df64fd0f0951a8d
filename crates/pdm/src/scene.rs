//! The PDM scene model: serde types for `../shared/spec/pdm-scene-format.md`, a validating JSONL
//! reader and writer, and the submitted-trajectory lines.
//!
//! What it is: the plain data a scorer needs for one token (ego state, PDM-Closed reference, logged
//! human, history, centreline, route, map polygons, 10 Hz observation frames), exactly as the spec
//! names its fields, plus checks that reject a bad line with its line number and field path.
//! What it is not: the scorer's precomputed structures (see [`crate::prepare`]); no geometry is
//! built here.
//! Reference: `../shared/spec/pdm-scene-format.md`; the NAVSIM `MetricCache` it stands for
//! (`../shared/spec/navsim-pdm.md` §4.1).
//!
//! Frames: `ego`, `pdm_closed`, `history`, `centerline`, `map`, `frames` are in the **global** frame;
//! `human` and trajectory poses are in the **ego frame at t0** (rear axle, x forward, y left).
//! All poses are of the rear axle; metres, radians, seconds, metres per second.

use crate::geometry::{Point2, Se2};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Number of PDM-Closed reference poses (t0 + 0.0 … 4.0 s at 0.1 s).
pub(crate) const PDM_CLOSED_POSES: usize = 41;
/// Number of logged human poses (0.5 … 4.0 s at 0.5 s).
pub(crate) const HUMAN_POSES: usize = 8;
/// Observation frames needed by EPDMS (v2): t0 + 0.0 … 4.0 s.
pub(crate) const FRAMES_V2: usize = 41;
/// Observation frames needed by PDMS (v1): t0 + 0.0 … 5.0 s (v1 looks 0.9 s past the horizon).
pub const FRAMES_V1: usize = 51;

/// Largest accepted `timestamp_us` (2^53, so that µs times stay exact in float64).
pub(crate) const MAX_TIMESTAMP_US: i64 = 1 << 53;
/// Earliest accepted history time (s before t0); NAVSIM logs 1.5 s.
pub(crate) const MIN_HISTORY_T_S: f64 = -60.0;

/// Whether a scene is a logged frame or a synthetic (two-stage) one; synthetic scenes are never
/// human-filtered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SceneType {
    /// A logged frame (NAVSIM `SceneFrameType.ORIGINAL`).
    Original,
    /// A synthetic frame (NAVSIM `SceneFrameType.SYNTHETIC`).
    Synthetic,
}

/// Ego state at t0: rear-axle pose in the global frame, velocity and acceleration in the ego body
/// frame (m/s, m/s²), tyre steering angle (rad) and its rate (rad/s), yaw rate (rad/s) and yaw
/// acceleration (rad/s²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EgoState {
    /// Rear-axle x, global (m).
    pub x: f64,
    /// Rear-axle y, global (m).
    pub y: f64,
    /// Heading, global (rad).
    pub heading: f64,
    /// Longitudinal velocity, body frame (m/s).
    pub vx: f64,
    /// Lateral velocity, body frame (m/s).
    pub vy: f64,
    /// Longitudinal acceleration, body frame (m/s²).
    pub ax: f64,
    /// Lateral acceleration, body frame (m/s²).
    pub ay: f64,
    /// Tyre steering angle (rad).
    pub steering_angle: f64,
    /// Tyre steering rate (rad/s).
    pub steering_rate: f64,
    /// Yaw rate (rad/s).
    pub yaw_rate: f64,
    /// Yaw acceleration (rad/s²).
    pub yaw_accel: f64,
}

impl EgoState {
    /// The rear-axle pose (global frame).
    pub fn pose(&self) -> Se2 {
        Se2::new(self.x, self.y, self.heading)
    }
}

/// A logged past ego state (2 Hz, strictly before t0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HistoryState {
    /// Time relative to t0 (s, negative).
    pub t: f64,
    /// Rear-axle x, global (m).
    pub x: f64,
    /// Rear-axle y, global (m).
    pub y: f64,
    /// Heading, global (rad).
    pub heading: f64,
    /// Longitudinal velocity, body frame (m/s).
    pub vx: f64,
    /// Lateral velocity, body frame (m/s).
    pub vy: f64,
    /// Longitudinal acceleration, body frame (m/s²).
    pub ax: f64,
    /// Lateral acceleration, body frame (m/s²).
    pub ay: f64,
}

/// Semantic map layer of a polygon (nuPlan `SemanticMapLayer`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MapLayer {
    /// A lane (lane set).
    Lane,
    /// A lane connector (lane set; not drivable area).
    LaneConnector,
    /// A roadblock (drivable).
    Roadblock,
    /// A roadblock connector (inert: neither lane nor drivable).
    RoadblockConnector,
    /// An intersection (drivable).
    Intersection,
    /// A carpark area (drivable).
    CarparkArea,
    /// Generic drivable area (drivable).
    DrivableArea,
}

impl MapLayer {
    /// Whether the layer counts as a lane for the ego areas (LANE, LANE_CONNECTOR).
    pub fn is_lane(self) -> bool {
        matches!(self, MapLayer::Lane | MapLayer::LaneConnector)
    }

    /// Whether the layer counts as drivable area (ROADBLOCK, INTERSECTION, CARPARK_AREA, DRIVABLE_AREA).
    pub fn is_drivable(self) -> bool {
        matches!(
            self,
            MapLayer::Roadblock
                | MapLayer::Intersection
                | MapLayer::CarparkArea
                | MapLayer::DrivableArea
        )
    }
}

/// A map polygon (global frame, exterior ring, closed or not).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapPolygon {
    /// Map object id (lane ids match `route_lane_ids`).
    pub token: String,
    /// Semantic layer.
    pub layer: MapLayer,
    /// Exterior ring (m, global).
    pub polygon: Vec<Point2>,
}

/// Type of a tracked object (nuPlan `TrackedObjectType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectType {
    /// Vehicle (agent).
    Vehicle,
    /// Pedestrian (agent).
    Pedestrian,
    /// Bicycle (agent).
    Bicycle,
    /// Traffic cone (static).
    TrafficCone,
    /// Barrier (static).
    Barrier,
    /// Construction-zone sign (static).
    CzoneSign,
    /// Generic object (static).
    GenericObject,
}

impl ObjectType {
    /// Whether nuPlan builds an `Agent` (with velocity) for this type; the others are `StaticObject`s.
    /// These are also the `AGENT_TYPES` whose at-fault collision gives NC = 0 (else 0.5).
    pub fn is_agent(self) -> bool {
        matches!(
            self,
            ObjectType::Vehicle | ObjectType::Pedestrian | ObjectType::Bicycle
        )
    }
}

/// A tracked object box in one frame: centre pose (global), size (m), global velocity (m/s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackedObject {
    /// Track token (stable across frames).
    pub token: String,
    /// Object type.
    #[serde(rename = "type")]
    pub kind: ObjectType,
    /// Box centre x, global (m).
    pub x: f64,
    /// Box centre y, global (m).
    pub y: f64,
    /// Box heading, global (rad).
    pub heading: f64,
    /// Box length along the heading (m).
    pub length: f64,
    /// Box width (m).
    pub width: f64,
    /// Velocity x, global (m/s).
    pub vx: f64,
    /// Velocity y, global (m/s).
    pub vy: f64,
}

/// A red traffic light: the polygon of the red lane connector (global frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RedLight {
    /// Lane-connector id.
    pub id: String,
    /// Lane-connector polygon (m, global).
    pub polygon: Vec<Point2>,
}

/// One observation frame (t0 + 0.1·k s).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Frame {
    /// Tracked objects present in this frame.
    pub objects: Vec<TrackedObject>,
    /// Red lane connectors in this frame.
    pub red_lights: Vec<RedLight>,
}

/// One PDM scene (one token), as in `pdm-scene-format.md`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Unique scene id (NAVSIM token).
    pub token: String,
    /// Log the frame belongs to.
    pub log_name: String,
    /// Time of the current frame t0 (µs).
    pub timestamp_us: i64,
    /// Original or synthetic.
    pub scene_type: SceneType,
    /// Ego state at t0.
    pub ego: EgoState,
    /// PDM-Closed reference: 41 global rear-axle poses at t0 + 0.1·k s (pose 0 = ego).
    pub pdm_closed: Vec<Se2>,
    /// Logged human: 8 ego-frame poses at 0.5 … 4.0 s, or `None`.
    pub human: Option<Vec<Se2>>,
    /// Logged past ego states (2 Hz, before t0), oldest first.
    pub history: Vec<HistoryState>,
    /// PDM centreline polyline (m, global).
    pub centerline: Vec<Point2>,
    /// Lanes and lane connectors on the route.
    pub route_lane_ids: Vec<String>,
    /// Map polygons within reach (file order is kept).
    pub map: Vec<MapPolygon>,
    /// Observation frames at 10 Hz from t0 (41 for v2, 51 for v1).
    pub frames: Vec<Frame>,
}

/// A submitted trajectory: ego-frame rear-axle poses at 0.5 s steps (t0 + 0.5·(k+1) s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryLine {
    /// Token of the scene it is for.
    pub token: String,
    /// Poses `[x, y, heading]` in the ego frame at t0 (m, rad).
    pub poses: Vec<Se2>,
}

/// A field-level problem in one JSON line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("field `{field}`: {problem}")]
pub struct FieldError {
    /// Path of the field, e.g. `frames[3].objects[0].type` (empty for the whole line).
    pub field: String,
    /// What is wrong, with the value seen and what would work.
    pub problem: String,
    /// The field is absent from the line (`problem` says so).
    pub missing: bool,
}

/// Errors reading scene or trajectory files.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("reading {file}: {source}")]
    Io {
        /// File name.
        file: String,
        /// Underlying error.
        source: std::io::Error,
    },
    /// A line is malformed or fails validation.
    #[error("{file} line {line}: {error}")]
    Line {
        /// File name.
        file: String,
        /// 1-based line number.
        line: usize,
        /// The field and problem.
        error: FieldError,
    },
    /// Two lines carry the same token.
    #[error("{file} line {line}: duplicate token `{token}` (first seen on line {first})")]
    DuplicateToken {
        /// File name.
        file: String,
        /// 1-based line number of the repeat.
        line: usize,
        /// First line of the token.
        first: usize,
        /// The token.
        token: String,
    },
}

/// A JSON error split into the field it is about, as a dotted path (`""` for the document
/// itself), and the problem without the field's name said twice: serde reports a missing field
/// at its parent's path and names it only in its message (``missing field `token` ``), so the
/// field becomes the parent's path plus the name and the problem reads `missing (required)`.
/// The problem keeps serde's words otherwise, without the `at line L column C` of a one-line
/// document (the caller says the column where it helps).
pub fn json_error_parts(e: &serde_path_to_error::Error<serde_json::Error>) -> JsonErrorParts {
    let parent = e.path().to_string().trim_start_matches('.').to_string();
    let inner = e.inner();
    let text = inner.to_string();
    let suffix = format!(" at line {} column {}", inner.line(), inner.column());
    let message = text.strip_suffix(&suffix).unwrap_or(&text);
    let missing = message
        .strip_prefix("missing field `")
        .and_then(|rest| rest.strip_suffix('`'));
    match missing {
        Some(name) => JsonErrorParts {
            field: if parent.is_empty() {
                name.to_string()
            } else {
                format!("{parent}.{name}")
            },
            problem: MISSING.to_string(),
            missing: true,
        },
        None => JsonErrorParts {
            field: parent,
            problem: message.to_string(),
            missing: false,
        },
    }
}

/// The problem of an absent required field.
const MISSING: &str = "missing (required)";

/// What [`json_error_parts`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct JsonErrorParts {
    /// Path of the field.
    pub field: String,
    /// What is wrong, not naming the field again.
    pub problem: String,
    /// The field is absent (`problem` says so).
    pub missing: bool,
}

fn parse_json<T: serde::de::DeserializeOwned>(line: &str) -> Result<T, FieldError> {
    let mut de = serde_json::Deserializer::from_str(line);
    let value: T = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let parts = json_error_parts(&e);
        let message = parts.problem.as_str();
        // A bare NaN / Infinity is not JSON: say so instead of serde's terse "expected value";
        // a byte-order mark inside the line gets its own words.
        let hint = if line.contains(BOM) {
            "; the line holds a UTF-8 byte-order mark (U+FEFF), which JSON allows only at the start of a line"
        } else if message.starts_with("expected value") {
            "; numbers must be finite JSON numbers (NaN and Infinity are not allowed)"
        } else {
            ""
        };
        FieldError {
            problem: format!("{message} (column {}){hint}", e.inner().column()),
            field: parts.field,
            missing: parts.missing,
        }
    })?;
    de.end().map_err(|e| FieldError {
        field: String::new(),
        problem: format!("trailing characters after the JSON object: {e}"),
        missing: false,
    })?;
    Ok(value)
}

fn bad(field: impl Into<String>, problem: impl Into<String>) -> FieldError {
    FieldError {
        field: field.into(),
        problem: problem.into(),
        missing: false,
    }
}

/// Checks `v` is finite; `field` builds the field path only when it is not.
fn finite(v: f64, field: impl FnOnce() -> String) -> Result<(), FieldError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(bad(field(), format!("expected a finite number, got {v}")))
    }
}

fn finite_pose(p: &Se2, field: impl Fn() -> String) -> Result<(), FieldError> {
    for (v, n) in [(p.x, 0), (p.y, 1), (p.heading, 2)] {
        finite(v, || format!("{}[{n}]", field()))?;
    }
    Ok(())
}

fn check_ring(ring: &[Point2], field: impl Fn() -> String) -> Result<(), FieldError> {
    let open = if ring.len() > 1 && ring.first() == ring.last() {
        ring.len() - 1
    } else {
        ring.len()
    };
    if open < 3 {
        return Err(bad(
            field(),
            format!("a polygon needs at least 3 distinct vertices, got {open}"),
        ));
    }
    for (i, p) in ring.iter().enumerate() {
        finite(p.x, || format!("{}[{i}][0]", field()))?;
        finite(p.y, || format!("{}[{i}][1]", field()))?;
    }
    Ok(())
}

impl Scene {
    /// Parses and validates one scene JSON line.
    pub fn from_json_line(line: &str) -> Result<Scene, FieldError> {
        let scene: Scene = parse_json(line)?;
        scene.validate()?;
        Ok(scene)
    }

    /// Serialises the scene as one JSON line (shortest round-trip decimals, no newline).
    pub fn to_json_line(&self) -> String {
        // Serialising plain structs of strings, numbers and vectors cannot fail.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Checks counts and values the scorer relies on: 41 PDM-Closed poses, 8 human poses (or none),
    /// at least 41 frames, history strictly before t0, increasing and within 60 s, a timestamp in
    /// 0 ..= 2^53 µs, a centreline of ≥ 2 points, polygons of ≥ 3 vertices, finite numbers,
    /// non-negative box sizes.
    pub fn validate(&self) -> Result<(), FieldError> {
        if self.token.is_empty() {
            return Err(bad("token", "must not be empty"));
        }
        if !(0..=MAX_TIMESTAMP_US).contains(&self.timestamp_us) {
            return Err(bad(
                "timestamp_us",
                format!(
                    "expected 0 ..= 2^53 µs (exact in float64 seconds arithmetic), got {}",
                    self.timestamp_us
                ),
            ));
        }
        let e = &self.ego;
        for (n, v) in [
            ("x", e.x),
            ("y", e.y),
            ("heading", e.heading),
            ("vx", e.vx),
            ("vy", e.vy),
            ("ax", e.ax),
            ("ay", e.ay),
            ("steering_angle", e.steering_angle),
            ("steering_rate", e.steering_rate),
            ("yaw_rate", e.yaw_rate),
            ("yaw_accel", e.yaw_accel),
        ] {
            finite(v, || format!("ego.{n}"))?;
        }
        if self.pdm_closed.len() != PDM_CLOSED_POSES {
            return Err(bad(
                "pdm_closed",
                format!(
                    "expected {PDM_CLOSED_POSES} poses (t0 + 0.0 … 4.0 s at 0.1 s), got {}",
                    self.pdm_closed.len()
                ),
            ));
        }
        for (i, p) in self.pdm_closed.iter().enumerate() {
            finite_pose(p, || format!("pdm_closed[{i}]"))?;
        }
        if let Some(h) = &self.human {
            if h.len() != HUMAN_POSES {
                return Err(bad(
                    "human",
                    format!(
                        "expected {HUMAN_POSES} poses (0.5 … 4.0 s) or null, got {}",
                        h.len()
                    ),
                ));
            }
            for (i, p) in h.iter().enumerate() {
                finite_pose(p, || format!("human[{i}]"))?;
            }
        }
        let mut prev_t = f64::NEG_INFINITY;
        for (i, h) in self.history.iter().enumerate() {
            for (n, v) in [
                ("t", h.t),
                ("x", h.x),
                ("y", h.y),
                ("heading", h.heading),
                ("vx", h.vx),
                ("vy", h.vy),
                ("ax", h.ax),
                ("ay", h.ay),
            ] {
                finite(v, || format!("history[{i}].{n}"))?;
            }
            if h.t < MIN_HISTORY_T_S {
                return Err(bad(
                    format!("history[{i}].t"),
                    format!(
                        "history reaches back at most {} s, got {}",
                        -MIN_HISTORY_T_S, h.t
                    ),
                ));
            }
            if h.t >= 0.0 || h.t <= prev_t {
                return Err(bad(
                    format!("history[{i}].t"),
                    format!(
                        "history times must be negative and increasing (oldest first), got {} after {}",
                        h.t, prev_t
                    ),
                ));
            }
            prev_t = h.t;
        }
        if self.centerline.len() < 2 {
            return Err(bad(
                "centerline",
                format!(
                    "expected a polyline of at least 2 points, got {}",
                    self.centerline.len()
                ),
            ));
        }
        for (i, p) in self.centerline.iter().enumerate() {
            finite(p.x, || format!("centerline[{i}][0]"))?;
            finite(p.y, || format!("centerline[{i}][1]"))?;
        }
        for (i, m) in self.map.iter().enumerate() {
            check_ring(&m.polygon, || format!("map[{i}].polygon"))?;
        }
        if self.frames.len() < FRAMES_V2 {
            return Err(bad(
                "frames",
                format!(
                    "expected at least {FRAMES_V2} frames (t0 + 0.0 … 4.0 s at 0.1 s), got {}",
                    self.frames.len()
                ),
            ));
        }
        for (k, f) in self.frames.iter().enumerate() {
            for (j, o) in f.objects.iter().enumerate() {
                let field = |n: &str| format!("frames[{k}].objects[{j}].{n}");
                for (n, v) in [
                    ("x", o.x),
                    ("y", o.y),
                    ("heading", o.heading),
                    ("length", o.length),
                    ("width", o.width),
                    ("vx", o.vx),
                    ("vy", o.vy),
                ] {
                    finite(v, || field(n))?;
                }
                if o.length < 0.0 || o.width < 0.0 {
                    return Err(bad(
                        field(if o.length < 0.0 { "length" } else { "width" }),
                        "box sizes must be non-negative",
                    ));
                }
            }
            for (j, r) in f.red_lights.iter().enumerate() {
                check_ring(&r.polygon, || {
                    format!("frames[{k}].red_lights[{j}].polygon")
                })?;
            }
        }
        Ok(())
    }
}

impl TrajectoryLine {
    /// Parses and validates one trajectory JSON line (at least one pose, finite values).
    pub fn from_json_line(line: &str) -> Result<TrajectoryLine, FieldError> {
        let t: TrajectoryLine = parse_json(line)?;
        t.validate()?;
        Ok(t)
    }

    /// Checks what the scorer relies on: at least one pose, finite values.
    pub fn validate(&self) -> Result<(), FieldError> {
        if self.poses.is_empty() {
            return Err(bad("poses", "expected at least one pose at 0.5 s"));
        }
        for (i, p) in self.poses.iter().enumerate() {
            finite_pose(p, || format!("poses[{i}]"))?;
        }
        Ok(())
    }

    /// Serialises the trajectory as one JSON line.
    pub fn to_json_line(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// The UTF-8 byte-order mark.
const BOM: char = '\u{feff}';

/// The non-blank lines of a JSON Lines text with their 1-based numbers. A UTF-8 byte-order
/// mark at the start of a line (Windows editors write one at the start of a file; `cat`
/// keeps those of joined files) is skipped; one anywhere else is left for the parser, whose
/// error then says it is a byte-order mark. Every JSONL reader of the workspace uses this.
pub fn jsonl_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(i, line)| (i + 1, line.strip_prefix(BOM).unwrap_or(line)))
        .filter(|(_, line)| !line.trim().is_empty())
}

/// Parses JSON lines of `T` from `text` ([`jsonl_lines`]), naming `file` and the line in
/// errors. `parse` validates one line; `token` gives the token used to reject duplicates.
fn parse_lines<T>(
    text: &str,
    file: &str,
    parse: impl Fn(&str) -> Result<T, FieldError>,
    token: impl Fn(&T) -> &str,
) -> Result<Vec<(usize, T)>, SceneError> {
    let mut out = Vec::new();
    let mut seen = std::collections::HashMap::new();
    for (n, line) in jsonl_lines(text) {
        let item = parse(line).map_err(|error| SceneError::Line {
            file: file.to_string(),
            line: n,
            error,
        })?;
        if let Some(first) = seen.insert(token(&item).to_string(), n) {
            return Err(SceneError::DuplicateToken {
                file: file.to_string(),
                line: n,
                first,
                token: token(&item).to_string(),
            });
        }
        out.push((n, item));
    }
    Ok(out)
}

fn drop_lines<T>(v: Vec<(usize, T)>) -> Vec<T> {
    v.into_iter().map(|(_, t)| t).collect()
}

/// Parses a scene JSONL text; `file` names the source in errors.
pub(crate) fn parse_scenes(text: &str, file: &str) -> Result<Vec<Scene>, SceneError> {
    parse_lines(text, file, Scene::from_json_line, |s| &s.token).map(drop_lines)
}

/// Parses a scene JSONL text keeping each scene's 1-based line number.
pub(crate) fn parse_scenes_numbered(
    text: &str,
    file: &str,
) -> Result<Vec<(usize, Scene)>, SceneError> {
    parse_lines(text, file, Scene::from_json_line, |s| &s.token)
}

/// Parses a trajectory JSONL text; `file` names the source in errors.
pub fn parse_trajectories(text: &str, file: &str) -> Result<Vec<TrajectoryLine>, SceneError> {
    parse_lines(text, file, TrajectoryLine::from_json_line, |t| &t.token).map(drop_lines)
}

fn read(path: &Path) -> Result<String, SceneError> {
    std::fs::read_to_string(path).map_err(|source| SceneError::Io {
        file: path.display().to_string(),
        source,
    })
}

/// Reads and validates a scene JSONL file.
pub fn read_scenes(path: &Path) -> Result<Vec<Scene>, SceneError> {
    parse_scenes(&read(path)?, &path.display().to_string())
}

/// Reads and validates a scene JSONL file, keeping each scene's 1-based line number.
pub fn read_scenes_numbered(path: &Path) -> Result<Vec<(usize, Scene)>, SceneError> {
    parse_scenes_numbered(&read(path)?, &path.display().to_string())
}

/// Reads and validates a trajectory JSONL file.
pub fn read_trajectories(path: &Path) -> Result<Vec<TrajectoryLine>, SceneError> {
    parse_trajectories(&read(path)?, &path.display().to_string())
}

/// Writes scenes as JSONL text (one line each, trailing newline).
pub fn scenes_to_jsonl(scenes: &[Scene]) -> String {
    let mut s = String::new();
    for sc in scenes {
        s.push_str(&sc.to_json_line());
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn minimal() -> Scene {
        Scene {
            token: "t0".into(),
            log_name: "log".into(),
            timestamp_us: 1_000_000,
            scene_type: SceneType::Original,
            ego: EgoState {
                x: 0.0,
                y: 0.0,
                heading: 0.0,
                vx: 10.0,
                vy: 0.0,
                ax: 0.0,
                ay: 0.0,
                steering_angle: 0.0,
                steering_rate: 0.0,
                yaw_rate: 0.0,
                yaw_accel: 0.0,
            },
            pdm_closed: (0..41).map(|k| Se2::new(k as f64, 0.0, 0.0)).collect(),
            human: None,
            history: vec![],
            centerline: vec![Point2::new(-100.0, 0.0), Point2::new(300.0, 0.0)],
            route_lane_ids: vec!["lane_0".into()],
            map: vec![MapPolygon {
                token: "lane_0".into(),
                layer: MapLayer::Lane,
                polygon: vec![
                    Point2::new(-100.0, -1.75),
                    Point2::new(300.0, -1.75),
                    Point2::new(300.0, 1.75),
                ],
            }],
            frames: vec![Frame::default(); 41],
        }
    }

    #[test]
    fn round_trip() {
        let s = minimal();
        let back = Scene::from_json_line(&s.to_json_line()).expect("valid");
        assert_eq!(back, s);
    }

    #[test]
    fn unknown_object_type_names_field() {
        let mut s = minimal();
        s.frames[3].objects.push(TrackedObject {
            token: "a".into(),
            kind: ObjectType::Vehicle,
            x: 0.0,
            y: 0.0,
            heading: 0.0,
            length: 1.0,
            width: 1.0,
            vx: 0.0,
            vy: 0.0,
        });
        let line = s.to_json_line().replace("\"vehicle\"", "\"truck\"");
        let e = Scene::from_json_line(&line).expect_err("truck");
        assert_eq!(e.field, "frames[3].objects[0].type");
        assert!(e.problem.contains("truck"), "{}", e.problem);
    }

    #[test]
    fn wrong_pose_count_is_rejected() {
        let mut s = minimal();
        s.pdm_closed.pop();
        let e = Scene::from_json_line(&s.to_json_line()).expect_err("40 poses");
        assert_eq!(e.field, "pdm_closed");
    }

    #[test]
    fn nan_literal_is_rejected_with_line() {
        let line = minimal()
            .to_json_line()
            .replace("\"vx\":10.0", "\"vx\":NaN");
        let text = format!(
            "{}\n{}\n",
            minimal().to_json_line().replace("t0", "t1"),
            line
        );
        let e = parse_scenes(&text, "s.jsonl").expect_err("NaN");
        let msg = e.to_string();
        assert!(msg.starts_with("s.jsonl line 2: field `ego.vx`"), "{msg}");
    }

    #[test]
    fn duplicate_tokens_are_rejected() {
        let l = minimal().to_json_line();
        let e = parse_scenes(&format!("{l}\n\n{l}\n"), "s.jsonl").expect_err("dup");
        assert!(e
            .to_string()
            .contains("line 3: duplicate token `t0` (first seen on line 1)"));
    }

    #[test]
    fn empty_trajectory_is_rejected() {
        let e = TrajectoryLine::from_json_line(r#"{"token":"a","poses":[]}"#).expect_err("empty");
        assert_eq!(e.field, "poses");
    }

    /// Regression (issue #12): a byte-order mark got the misleading "NaN and Infinity" hint.
    #[test]
    fn byte_order_marks_are_skipped_at_line_starts_and_named_elsewhere() {
        let mut other = minimal();
        other.token = "t1".into();
        let (a, b) = (minimal().to_json_line(), other.to_json_line());
        let joined = format!("\u{feff}{a}\n\u{feff}{b}\n");
        let scenes = parse_scenes(&joined, "s.jsonl").expect("line-start BOMs are skipped");
        assert_eq!(scenes.len(), 2);
        let inside = format!("{a}\n{{\u{feff}{}\n", &b[1..]);
        let msg = parse_scenes(&inside, "s.jsonl")
            .expect_err("a BOM inside a line")
            .to_string();
        assert!(
            msg.starts_with("s.jsonl line 2") && msg.contains("byte-order mark"),
            "{msg}"
        );
        assert!(!msg.contains("NaN"), "{msg}");
    }
}
