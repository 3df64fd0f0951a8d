//! The PDM-Closed reference of a scene (a simplified stand-in).
//!
//! What it is: the EP normaliser every PDM scene carries. NAVSIM's PDM-Closed
//! (`../shared/spec/navsim-pdm.md` §4.1) scores 15 IDM proposals (centreline ±1 m × speed
//! fractions 0.2 … 1.0 of the limit) and keeps the best. Ours is **one** proposal: IDM with
//! PDM-Closed's parameters (min gap 1 m, headway 1.5 s, a_max 1.5 m/s², d_max 3.0 m/s²,
//! desired speed = the lane's speed limit) along the route centreline, with leaders from
//! constant-velocity forecasts of the objects seen at t0 (as PDM-Closed forecasts them),
//! stopping before the route's stop line while its light is red at t0, and — unlike
//! PDM-Closed — slowing for curves (lateral acceleration ≤ [`CURVE_LAT_ACC`]), since
//! without lateral offsets or scoring it would otherwise leave the road in sharp turns.
//! What it is not: a port of PDM-Closed's proposal scoring.

use crate::actor::Idm;
use crate::geometry::{Pose, V2};
use crate::lights::LightState;
use crate::scenario::World;
use crate::sim::{
    frame_index, frame_time, idm_accel, Simulation, CURVE_LAT_ACC, DT, EGO_FRONT, EGO_WIDTH,
};

/// PDM-Closed's IDM (desired speed filled in per scene).
pub(crate) const PDM_IDM: Idm = Idm {
    v0: 0.0,
    a_max: 1.5,
    b: 3.0,
    s0: 1.0,
    headway: 1.5,
};

/// 41 rear-axle poses (scene frame) at t0 + 0.1·k s, k = 0 … 40, for frame `frame` of the
/// simulation (0 for a single scene; t0 is then [`crate::sim::frame_index`]`(frame)`).
pub fn pdm_closed(world: &World, sim: &Simulation, frame: usize) -> Vec<Pose> {
    let t0 = frame_index(frame);
    let route = &world.ego.route;
    let limit = world
        .route_lanes
        .first()
        .and_then(|id| world.map.lane(id))
        .map_or(world.ego.idm.v0, |l| l.speed_limit);
    let idm = Idm {
        v0: limit,
        ..PDM_IDM
    };
    let start = sim.ego[t0];
    let (mut s, mut v) = (start.s, start.v);
    let red_at_t0: Vec<f64> = world
        .ego
        .stops
        .iter()
        .filter(|(_, g)| world.plan.state(*g, frame_time(frame)) == LightState::Red)
        .map(|(s, _)| *s)
        .collect();
    let objects: Vec<(V2, V2, f64, f64)> = world
        .actors
        .iter()
        .zip(&sim.actors)
        .map(|(a, tr)| {
            (
                tr[t0].pose.pos(),
                tr[t0].velocity,
                a.length / 2.0,
                a.width / 2.0,
            )
        })
        .collect();
    let mut out = Vec::with_capacity(41);
    for k in 0..41 {
        out.push(route.pose_at(s));
        let tau = k as f64 * DT;
        let s_front = s + EGO_FRONT;
        let mut v_des = idm.v0;
        let mut d = 0.0;
        while d <= 60.0 {
            let kappa = route.curvature_at(s_front + d).abs();
            if kappa > 1e-4 {
                let vc = (CURVE_LAT_ACC / kappa).sqrt();
                v_des = v_des.min((vc * vc + 2.0 * 1.5 * d).sqrt());
            }
            d += 2.0;
        }
        let mut a = idm_accel(&idm, v, v_des, None);
        for &(p, vel, hl, hw) in &objects {
            let q = p.plus(vel.scale(tau));
            let (sq, lat) = route.project_near(q, s - 10.0, s + 100.0);
            if lat.abs() < EGO_WIDTH / 2.0 + hw + 0.4 && sq > s && sq + hl > s_front - 0.5 {
                let along = vel.dot(V2::from_angle(route.heading_at(sq))).max(0.0);
                a = a.min(idm_accel(
                    &idm,
                    v,
                    v_des,
                    Some((sq - hl - s_front, v - along)),
                ));
            }
        }
        for &stop in &red_at_t0 {
            if stop - s_front > -0.5 {
                a = a.min(idm_accel(&idm, v, v_des, Some((stop - s_front - 0.5, v))));
            }
        }
        let a = a.clamp(-idm.b, idm.a_max);
        let v1 = (v + a * DT).max(0.0);
        s += 0.5 * (v + v1) * DT;
        v = v1;
    }
    out
}
