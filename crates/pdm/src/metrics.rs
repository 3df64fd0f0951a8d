//! The PDM sub-metrics of one simulated proposal: ego areas, NC, DAC, DDC, TLC, raw progress,
//! TTC, LK and the comfort terms.
//!
//! What it is: `PDMScorer._calculate_*` of NAVSIM main (v2) and v1.1 (v1) for a single proposal,
//! on a [`PreparedScene`]. Scoring is per proposal: NAVSIM scores PDM-Closed and the agent as a
//! batch, but every metric except the EP normaliser is per proposal (see [`crate::score`]).
//! What it is not: the aggregation, the EP normalisation or the human filter ([`crate::score`]).
//! Reference: `../shared/spec/navsim-pdm.md` §2.1–§2.9.
//!
//! Quirks reproduced: MULTIPLE_LANES counts lane *polygons* (two segments of one lane count
//! twice); point-in-polygon tests are strict interior; NC classifies with the first-seen track
//! attributes and ignores non-at-fault tokens afterwards; TTC uses the polygon centroid, ignores
//! not-ahead tokens afterwards and checks t = 0..31 (v2) or 0..40 (v1, 51 frames); DDC excludes
//! intersections only in v2; `acos` is unclamped, so NaN means neither ahead nor behind.

use crate::comfort::{is_comfortable, ComfortRules};
use crate::geometry::{rings_intersect, segments_intersect, Aabb, Point2};
use crate::interpolate::N_STATES;
use crate::prepare::PreparedScene;
use crate::savgol::{np_sum, SavgolError};
use crate::scene::MapLayer;
use crate::simulate::{State, HEADING, VX, VY, X, Y};
use crate::vehicle::EgoBox;

/// Scorer version.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Version {
    /// PDMS, NAVSIM v1.1.
    V1,
    /// EPDMS, NAVSIM v2 (main).
    V2,
}

/// Ego areas at one step (`EgoAreaIndex`), plus the intersection tests other metrics need.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct EgoAreas {
    /// More than one lane polygon holds a corner and none holds all four.
    pub multiple_lanes: bool,
    /// Some corner lies in no drivable polygon.
    pub non_drivable: bool,
    /// The centre lies in no on-route lane polygon.
    pub oncoming: bool,
    /// The centre lies strictly inside an intersection polygon.
    pub center_in_intersection: bool,
    /// The rear axle lies strictly inside an intersection polygon.
    pub rear_in_intersection: bool,
}

/// Computes the ego areas of one footprint with rear axle at `rear`.
pub(crate) fn ego_areas(scene: &PreparedScene, b: &EgoBox, rear: Point2) -> EgoAreas {
    let map = &scene.map;
    let entries = map.entries();
    // Lane polygons touched by corners: (index, corner mask).
    let mut lanes: [(u32, u8); 16] = [(u32::MAX, 0); 16];
    let mut n_lanes = 0usize;
    let mut overflow: Vec<(u32, u8)> = Vec::new();
    let mut drivable = [false; 4];
    for (c, p) in b.corners.iter().enumerate() {
        for &ce in map.candidates(*p) {
            let i = ce.polygon;
            let e = &entries[i as usize];
            let lane = e.layer.is_lane();
            let drive = e.layer.is_drivable();
            if !(lane || (drive && !drivable[c])) || !map.contains(ce, *p) {
                continue;
            }
            if drive {
                drivable[c] = true;
            }
            if lane {
                let bit = 1u8 << c;
                if let Some(slot) = lanes[..n_lanes].iter_mut().find(|(j, _)| *j == i) {
                    slot.1 |= bit;
                } else if n_lanes < lanes.len() {
                    lanes[n_lanes] = (i, bit);
                    n_lanes += 1;
                } else if let Some(slot) = overflow.iter_mut().find(|(j, _)| *j == i) {
                    slot.1 |= bit;
                } else {
                    overflow.push((i, bit));
                }
            }
        }
    }
    let touched = n_lanes + overflow.len();
    let any_full = lanes[..n_lanes]
        .iter()
        .chain(overflow.iter())
        .any(|(_, m)| *m == 0b1111);
    let mut on_route = false;
    let mut center_in_intersection = false;
    for &ce in map.candidates(b.center) {
        let e = &entries[ce.polygon as usize];
        let wanted = (e.on_route_lane && !on_route)
            || (e.layer == MapLayer::Intersection && !center_in_intersection);
        if wanted && map.contains(ce, b.center) {
            if e.on_route_lane {
                on_route = true;
            }
            if e.layer == MapLayer::Intersection {
                center_in_intersection = true;
            }
        }
    }
    EgoAreas {
        multiple_lanes: touched > 1 && !any_full,
        non_drivable: drivable.iter().filter(|d| **d).count() < 4,
        oncoming: !on_route,
        center_in_intersection,
        rear_in_intersection: scene.has_intersections && map.in_layer(rear, MapLayer::Intersection),
    }
}

/// `get_agent_relative_angle` (rad): angle between the ego heading and the vector to `target`;
/// NaN when the dot product leaves [−1, 1] or the target sits on the ego point (not clamped).
fn relative_angle(ego: &State, target: Point2) -> f64 {
    let (ax, ay) = (target.x - ego[X], target.y - ego[Y]);
    let norm = (ax * ax + ay * ay).sqrt();
    let dot = ego[HEADING].cos() * (ax / norm) + ego[HEADING].sin() * (ay / norm);
    dot.acos()
}

fn is_ahead(ego: &State, target: Point2) -> bool {
    relative_angle(ego, target) < 30f64.to_radians()
}

fn is_behind(ego: &State, target: Point2) -> bool {
    relative_angle(ego, target) > 150f64.to_radians()
}

/// Closed intersection of the segment `a–b` with a ring.
fn segment_hits_ring(a: Point2, b: Point2, ring: &[Point2], bbox: &Aabb) -> bool {
    if !Aabb::of(&[a, b]).intersects(bbox) {
        return false;
    }
    let mut prev = ring[ring.len() - 1];
    ring.iter().any(|&q| {
        let hit = segments_intersect(a, b, prev, q);
        prev = q;
        hit
    }) || crate::geometry::locate_in_ring(a, ring) != crate::geometry::Location::Exterior
}

/// The raw (unnormalised) metrics of one simulated proposal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawMetrics {
    /// No at-fault collision {0, 0.5, 1}.
    pub nc: f64,
    /// Drivable-area compliance {0, 1}.
    pub dac: f64,
    /// Driving-direction compliance {0, 0.5, 1}.
    pub ddc: f64,
    /// Traffic-light compliance {0, 1} (v2; 1 in v1).
    pub tlc: f64,
    /// Progress along the centreline (m, ≥ 0).
    pub raw_progress: f64,
    /// Time-to-collision within bound {0, 1}.
    pub ttc: f64,
    /// Lane keeping {0, 1} (v2; 1 in v1).
    pub lk: f64,
    /// Comfort: C on the 41 states (v1) or history comfort HC (v2) {0, 1}.
    pub comfort: f64,
}

/// Options of [`evaluate`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EvalOptions {
    /// Scorer version.
    pub version: Version,
    /// Prepend the scene history for HC (v2 agent and PDM-Closed; the human is scored without).
    pub with_history: bool,
}

/// Scores the 41 simulated states of one proposal.
pub fn evaluate(
    scene: &PreparedScene,
    states: &[State; N_STATES],
    opts: EvalOptions,
) -> Result<RawMetrics, SavgolError> {
    let v2 = opts.version == Version::V2;
    let boxes: [EgoBox; N_STATES] =
        std::array::from_fn(|t| EgoBox::at(states[t][X], states[t][Y], states[t][HEADING]));
    let areas: [EgoAreas; N_STATES] = std::array::from_fn(|t| {
        ego_areas(scene, &boxes[t], Point2::new(states[t][X], states[t][Y]))
    });
    let n_tracks = scene.tracks.len();
    let visible = |track: u32| !(v2 && scene.tracks[track as usize].removed_v2);

    // NC.
    let mut nc: f64 = 1.0;
    let mut ignored = vec![false; n_tracks];
    'nc: for t in 0..N_STATES {
        let b = &boxes[t];
        for o in &scene.frames[t].objects {
            let tr = &scene.tracks[o.track as usize];
            if !visible(o.track) || tr.contains_red_light || ignored[o.track as usize] {
                continue;
            }
            if !rings_intersect(&b.corners, &b.bbox, &o.corners, &o.bbox) {
                continue;
            }
            let s = &states[t];
            let ego_stopped = s[VX].hypot(s[VY]) <= 5e-2;
            let at_fault = if ego_stopped {
                false
            } else if !tr.kind.is_agent() || tr.first_speed <= 5e-2 {
                true
            } else if is_behind(s, o.centroid) {
                false
            } else if segment_hits_ring(b.corners[0], b.corners[3], &o.corners, &o.bbox) {
                true
            } else {
                areas[t].multiple_lanes || areas[t].non_drivable
            };
            if at_fault {
                nc = nc.min(if tr.kind.is_agent() { 0.0 } else { 0.5 });
                if nc == 0.0 {
                    break 'nc;
                }
            } else {
                ignored[o.track as usize] = true;
            }
        }
    }

    // DAC.
    let dac = if areas.iter().any(|a| a.non_drivable) {
        0.0
    } else {
        1.0
    };

    // DDC.
    let mut prog = [0.0; N_STATES];
    for t in 1..N_STATES {
        let (c1, c0) = (boxes[t].center, boxes[t - 1].center);
        let (dx, dy) = (c1.x - c0.x, c1.y - c0.y);
        let a = &areas[t];
        if a.oncoming && !(v2 && a.center_in_intersection) {
            prog[t] = (dx * dx + dy * dy).sqrt();
        }
    }
    let horizon = (1.0f64 / 0.1) as usize;
    let window = (0..N_STATES)
        .map(|t| np_sum(&prog[t.saturating_sub(horizon)..=t]))
        .fold(f64::NEG_INFINITY, f64::max);
    let ddc = if window < 2.0 {
        1.0
    } else if window < 6.0 {
        0.5
    } else {
        0.0
    };

    // TLC (v2).
    let mut tlc = 1.0;
    if v2 {
        'tlc: for (b, f) in boxes.iter().zip(&scene.frames) {
            for r in &f.red_lights {
                if r.polygon.intersects_ring(&b.corners, &b.bbox) {
                    tlc = 0.0;
                    break 'tlc;
                }
            }
            for o in &f.objects {
                if visible(o.track)
                    && scene.tracks[o.track as usize].starts_red_light
                    && rings_intersect(&b.corners, &b.bbox, &o.corners, &o.bbox)
                {
                    tlc = 0.0;
                    break 'tlc;
                }
            }
        }
    }

    // Raw progress.
    let p0 = scene.centerline.project(boxes[0].center);
    let p1 = scene.centerline.project(boxes[N_STATES - 1].center);
    let raw_progress = (p1 - p0).max(0.0);

    // TTC.
    let last_t = if v2 { N_STATES - 1 - 9 } else { N_STATES - 1 };
    let mut ttc = 1.0;
    let mut ttc_ignored = vec![false; n_tracks];
    'ttc: for t in 0..=last_t {
        let s = &states[t];
        let speed = s[VX].hypot(s[VY]);
        let (dxs, dys) = (s[HEADING].cos() * speed, s[HEADING].sin() * speed);
        for f in [0usize, 3, 6, 9] {
            let Some(frame) = scene.frames.get(t + f) else {
                continue;
            };
            let dt = f as f64 * 0.1;
            let mut corners = boxes[t].corners;
            for c in corners.iter_mut() {
                c.x += dxs * dt;
                c.y += dys * dt;
            }
            let bbox = Aabb::of(&corners);
            for o in &frame.objects {
                let tr = &scene.tracks[o.track as usize];
                if !visible(o.track)
                    || tr.contains_red_light
                    || ttc_ignored[o.track as usize]
                    || speed < 5e-3
                {
                    continue;
                }
                if !rings_intersect(&corners, &bbox, &o.corners, &o.bbox) {
                    continue;
                }
                let a = &areas[t];
                if is_ahead(s, o.centroid)
                    || ((a.multiple_lanes || a.non_drivable || a.rear_in_intersection)
                        && !is_behind(s, o.centroid))
                {
                    ttc = 0.0;
                    break 'ttc;
                }
                ttc_ignored[o.track as usize] = true;
            }
        }
    }

    // LK (v2).
    let mut lk = 1.0;
    if v2 {
        let required = (2.0f64 / 0.1).ceil() as usize;
        let mut run = 0usize;
        let mut hint = 0;
        for (b, a) in boxes.iter().zip(&areas) {
            if a.center_in_intersection {
                continue;
            }
            if scene.centerline.farther_than(b.center, 0.5, &mut hint) {
                run += 1;
            } else {
                run = 0;
            }
            if run >= required {
                lk = 0.0;
                break;
            }
        }
    }

    // Comfort.
    let comfortable = match opts.version {
        Version::V1 => is_comfortable(states, ComfortRules::V1)?,
        Version::V2 => {
            if opts.with_history && !scene.history.is_empty() {
                let mut padded = scene.history.clone();
                padded.extend_from_slice(states);
                is_comfortable(&padded, ComfortRules::V2)?
            } else {
                true
            }
        }
    };

    Ok(RawMetrics {
        nc,
        dac,
        ddc,
        tlc,
        raw_progress,
        ttc,
        lk,
        comfort: if comfortable { 1.0 } else { 0.0 },
    })
}
