//! Export of a simulated scene as a PDM scene (`../shared/spec/pdm-scene-format.md`).
//!
//! What it is: the conversion of the world's scene frame to the scorer's input, using
//! `focusdrive-pdm`'s own scene types. The scene frame is mapped to a *global* frame by a
//! seed-dependent SE(2) transform (so that nothing relies on the ego starting at the
//! origin); the human trajectory is ego-frame (rear axle, x forward, y left). Objects and
//! red lights are given for 51 frames (t0 … t0 + 5 s), enough for PDMS v1 and EPDMS v2.
//! Frame `f` of a log is exported the same way with t0 moved to [`crate::sim::frame_index`]`(f)`
//! (the global frame is the world's, so consecutive frames share one map and one log).
//! Red lights are the polygons of the route's lane connectors whose light is red, with
//! NAVSIM's 2 Hz zero-order hold (the status of frame k is that of t0 + 0.5·⌊k/5⌋ s,
//! `metric_cache_processor._interpolate_traffic_light_status`). Polygons and the centreline
//! are simplified: vertices within [`SIMPLIFY_TOL`] of the simplified line are dropped.
//! What it is not: a metric-cache reader (NAVSIM caches come through `tools/navsim_export.py`).

use crate::geometry::{wrap_angle, Pose, V2};
use crate::lights::LightState;
use crate::road::LaneKind;
use crate::scenario::World;
use crate::sim::{frame_index, frame_time, relative_time, Simulation, DT, FRAME_STEPS};
use focusdrive_pdm::geometry::{Point2, Se2};
use focusdrive_pdm::scene::{
    EgoState, Frame, HistoryState, MapLayer, MapPolygon, RedLight, Scene, SceneType, TrackedObject,
};

/// Largest distance (m) a dropped vertex may lie from the simplified line.
pub(crate) const SIMPLIFY_TOL: f64 = 0.005;

/// Drops the vertices of a polyline that lie within `tol` metres of the segment joining the
/// kept vertices around them (every dropped run, at most 64 vertices, is checked against its
/// whole segment).
pub(crate) fn simplify(pts: &[V2], tol: f64) -> Vec<V2> {
    if pts.len() < 3 {
        return pts.to_vec();
    }
    let mut out = vec![pts[0]];
    let mut anchor = 0;
    let mut i = 2;
    while i < pts.len() {
        let (a, b) = (pts[anchor], pts[i]);
        let ab = b.minus(a);
        let len = ab.norm().max(1e-12);
        let fits = pts[anchor + 1..i].iter().all(|p| {
            let t = (p.minus(a).dot(ab) / (len * len)).clamp(0.0, 1.0);
            p.dist(a.plus(ab.scale(t))) <= tol
        });
        // Runs are capped at 64 vertices so that simplifying stays linear in the length.
        if !fits || i - anchor > 64 {
            anchor = i - 1;
            out.push(pts[anchor]);
        }
        i += 1;
    }
    out.push(pts[pts.len() - 1]);
    out
}

/// nuPlan Pacifica wheel base, m (steering angle from curvature).
const WHEEL_BASE: f64 = 3.089;

/// The scene-to-global transform of a seed (offset within ±2 km, any heading).
pub(crate) fn global_frame(seed: u64) -> Pose {
    // A small integer hash (splitmix64) keeps this independent of the scenario's RNG stream.
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut next = || {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut x = z;
        x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((x ^ (x >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    Pose::new(
        next() * 4000.0 - 2000.0,
        next() * 4000.0 - 2000.0,
        wrap_angle(next() * std::f64::consts::TAU),
    )
}

fn pt(g: Pose, p: V2) -> Point2 {
    let q = g.apply(p);
    Point2::new(q.x, q.y)
}

fn se2(p: Pose) -> Se2 {
    Se2::new(p.x, p.y, p.heading)
}

/// Observation frames exported per scene: t0 … t0 + 5 s, enough for PDMS v1 and EPDMS v2.
pub(crate) const EXPORTED_FRAMES: usize = focusdrive_pdm::scene::FRAMES_V1;

/// Builds the PDM scene of frame `frame` of a simulated world (0 for a single scene; `sim`
/// must reach 5 s past it); `pdm_closed` are the 41 scene-frame poses of
/// [`crate::pdm_closed::pdm_closed`] for that frame.
pub fn pdm_scene(
    world: &World,
    sim: &Simulation,
    frame: usize,
    pdm_closed: &[Pose],
    token: &str,
    log_name: &str,
    timestamp_us: i64,
) -> Scene {
    let g = global_frame(world.seed);
    let t0 = frame_index(frame);
    let e0 = sim.ego[t0];
    let ego_pose = g.compose(e0.pose);
    let kappa = |i: usize| {
        if sim.ego[i].v > 1e-3 {
            sim.ego[i].yaw_rate / sim.ego[i].v
        } else {
            0.0
        }
    };
    let steer = |i: usize| (WHEEL_BASE * kappa(i)).atan();
    let ego = EgoState {
        x: ego_pose.x,
        y: ego_pose.y,
        heading: ego_pose.heading,
        vx: e0.v,
        vy: 0.0,
        ax: e0.a,
        ay: e0.lat_acc,
        steering_angle: steer(t0),
        steering_rate: (steer(t0) - steer(t0 - 1)) / DT,
        yaw_rate: e0.yaw_rate,
        yaw_accel: (e0.yaw_rate - sim.ego[t0 - 1].yaw_rate) / DT,
    };
    let human = (1..=8)
        .map(|k| se2(e0.pose.relative(sim.ego[t0 + FRAME_STEPS * k].pose)))
        .collect();
    let history = [t0 - 15, t0 - 10, t0 - 5]
        .iter()
        .map(|&i| {
            let e = sim.ego[i];
            let p = g.compose(e.pose);
            HistoryState {
                t: relative_time(sim, i, t0),
                x: p.x,
                y: p.y,
                heading: p.heading,
                vx: e.v,
                vy: 0.0,
                ax: e.a,
                ay: e.lat_acc,
            }
        })
        .collect();
    let centerline = simplify(&world.ego.route.points, SIMPLIFY_TOL)
        .into_iter()
        .map(|p| pt(g, p))
        .collect();
    let ring_g = |ring: &[V2]| {
        simplify(ring, SIMPLIFY_TOL)
            .into_iter()
            .map(|p| pt(g, p))
            .collect::<Vec<_>>()
    };
    let mut map = Vec::new();
    for lane in &world.map.lanes {
        map.push(MapPolygon {
            token: lane.id.clone(),
            layer: if lane.kind == LaneKind::Lane {
                MapLayer::Lane
            } else {
                MapLayer::LaneConnector
            },
            polygon: ring_g(&lane.polygon()),
        });
    }
    for area in &world.map.areas {
        map.push(MapPolygon {
            token: area.id.clone(),
            layer: if area.intersection {
                MapLayer::Intersection
            } else {
                MapLayer::Roadblock
            },
            polygon: ring_g(&area.polygon),
        });
    }
    let route_connectors: Vec<&crate::road::Lane> = world
        .map
        .lanes
        .iter()
        .filter(|l| l.kind == LaneKind::Connector && world.route_lane_ids.contains(&l.id))
        .collect();
    let connector_rings: Vec<Vec<Point2>> = route_connectors
        .iter()
        .map(|l| ring_g(&l.polygon()))
        .collect();
    let frames = (t0..t0 + EXPORTED_FRAMES)
        .map(|i| {
            let objects = world
                .actors
                .iter()
                .zip(&sim.actors)
                .map(|(a, tr)| {
                    let s = tr[i];
                    let p = g.compose(s.pose);
                    let v = g.rotate(s.velocity);
                    TrackedObject {
                        token: a.id.clone(),
                        kind: a.class.object_type(),
                        x: p.x,
                        y: p.y,
                        heading: p.heading,
                        length: a.length,
                        width: a.width,
                        vx: v.x,
                        vy: v.y,
                    }
                })
                .collect();
            // Quirk (NAVSIM): light status held from the last 2 Hz log frame.
            let held_t = frame_time(frame) + 0.5 * (((i - t0) / FRAME_STEPS) as f64);
            let red_lights = route_connectors
                .iter()
                .zip(&connector_rings)
                .filter(|(l, _)| {
                    l.light
                        .is_some_and(|grp| world.plan.state(grp, held_t) == LightState::Red)
                })
                .map(|(l, ring)| RedLight {
                    id: l.id.clone(),
                    polygon: ring.clone(),
                })
                .collect();
            Frame {
                objects,
                red_lights,
            }
        })
        .collect();
    Scene {
        token: token.to_string(),
        log_name: log_name.to_string(),
        timestamp_us,
        scene_type: SceneType::Original,
        ego,
        pdm_closed: pdm_closed.iter().map(|&p| se2(g.compose(p))).collect(),
        human: Some(human),
        history,
        centerline,
        route_lane_ids: world.route_lane_ids.clone(),
        map,
        frames,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simplify_keeps_corners_and_drops_collinear_points() {
        let line: Vec<V2> = (0..=10)
            .map(|i| V2::new(i as f64, 0.0))
            .chain((1..=10).map(|i| V2::new(10.0, i as f64)))
            .collect();
        assert_eq!(
            simplify(&line, 0.005),
            vec![V2::new(0.0, 0.0), V2::new(10.0, 0.0), V2::new(10.0, 10.0)]
        );
        let arc: Vec<V2> = (0..=360)
            .map(|k| V2::from_angle((0.25 * k as f64).to_radians()).scale(50.0))
            .collect();
        let s = simplify(&arc, 0.005);
        assert!(s.len() > 10 && s.len() < arc.len());
        for p in &arc {
            let d = s
                .windows(2)
                .map(|w| crate::geometry::Path::new(w).project(*p).1.abs())
                .fold(f64::INFINITY, f64::min);
            assert!(d <= 0.0051, "{d}");
        }
    }
}
