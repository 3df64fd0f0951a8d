//! The traffic simulation: ego "human" driver and every actor at 10 Hz.
//!
//! What it is: a deterministic, non-learned simulation from `T_START` = −4 s to +5 s around
//! the scene's current frame t0 = 0 (91 samples; t0 is sample 40), or longer for a log of
//! consecutive frames ([`simulate_log`]: frame k is t0 + [`FRAME_DT`]·k, sample
//! [`frame_index`]`(k)`, and every frame keeps its 1.5 s of history and 5 s of future). The
//! simulation is causal, so the samples of a longer run up to +5 s equal those of [`simulate`].
//! Drivers
//! (the ego and vehicle / cyclist actors) follow their paths with the intelligent driver
//! model (Treiber, Hennecke, Helbing 2000), taking as leaders every object whose centre lies
//! in their lane corridor ahead, stopping at red lights (and at yellow when they can stop at
//! 3 m/s²), slowing for curves (lateral acceleration ≤ 2 m/s², previewed 60 m ahead at
//! 1.5 m/s²) and yielding to crossing objects whose constant-velocity prediction enters their
//! corridor within 3 s. The ego additionally limits its jerk (human-like, and so the logged
//! history passes NAVSIM's comfort bounds). Pedestrians walk at constant speed once started.
//! The ego's pose is its rear axle on its route; actor poses are box centres.
//! What it is not: a physics engine (no tyre model, no collision response).

use crate::actor::{Actor, Behaviour, Idm};
use crate::geometry::{Path, Pose, V2};
use crate::lights::{LightGroup, LightState, SignalPlan};
use serde::{Deserialize, Serialize};

/// Simulation step, s.
pub(crate) const DT: f64 = 0.1;
/// First simulated time, s (t0 = 0). Two seconds of warm-up precede the 1.5 s history, so
/// that start-up transients never reach the logged history.
pub(crate) const T_START: f64 = -4.0;
/// Number of samples (−4.0 … 5.0 s).
pub(crate) const STEPS: usize = 91;
/// Sample index of t0.
pub const T0_INDEX: usize = 40;
/// Time between consecutive frames of a log, s (NAVSIM's 2 Hz log frames).
pub(crate) const FRAME_DT: f64 = 0.5;
/// Samples between consecutive frames of a log.
pub(crate) const FRAME_STEPS: usize = 5;

/// Sample index of frame `frame` of a log (frame 0 is t0).
pub(crate) fn frame_index(frame: usize) -> usize {
    T0_INDEX + FRAME_STEPS * frame
}

/// Time of frame `frame` of a log, s after t0.
pub(crate) fn frame_time(frame: usize) -> f64 {
    FRAME_DT * frame as f64
}

/// Sample `i` relative to sample `t0`, s, rounded to the microsecond (sample times are sums
/// of 0.1 s steps, whose binary rounding would otherwise show in the written history).
pub(crate) fn relative_time(sim: &Simulation, i: usize, t0: usize) -> f64 {
    ((sim.times[i] - sim.times[t0]) * 1e6).round() / 1e6
}

/// Ego geometry (nuPlan's Chrysler Pacifica, as NAVSIM scores it): rear axle to centre, m.
pub const EGO_REAR_AXLE_TO_CENTRE: f64 = 1.461;
/// Ego rear axle to front bumper, m.
pub const EGO_FRONT: f64 = 4.049;
/// Ego rear axle to rear bumper, m.
pub const EGO_REAR: f64 = 1.127;
/// Ego width, m.
pub const EGO_WIDTH: f64 = 2.297;

/// Lateral acceleration a driver accepts in curves, m/s².
pub(crate) const CURVE_LAT_ACC: f64 = 2.0;
/// Ego jerk limits (braking, accelerating), m/s³.
pub(crate) const EGO_JERK: (f64, f64) = (6.0, 2.0);

/// The ego driver of a scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EgoSpec {
    /// The route (rear-axle path), smoothed.
    pub route: Path,
    /// Arc length at `T_START`, m.
    pub s: f64,
    /// Speed at `T_START`, m/s.
    pub v: f64,
    /// Car following.
    pub idm: Idm,
    /// Stop lines on the route: (arc length, group).
    pub stops: Vec<(f64, LightGroup)>,
}

/// The ego at one sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EgoSample {
    /// Rear-axle pose, scene frame.
    pub pose: Pose,
    /// Arc length on the route, m.
    pub s: f64,
    /// Forward speed, m/s.
    pub v: f64,
    /// Forward acceleration, m/s².
    pub a: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Lateral acceleration (v²κ, left positive), m/s².
    pub lat_acc: f64,
}

/// An actor at one sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ActorSample {
    /// Box-centre pose, scene frame.
    pub pose: Pose,
    /// Velocity, scene frame, m/s.
    pub velocity: V2,
}

/// The simulated scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Simulation {
    /// Sample times, s (t0 = 0).
    pub times: Vec<f64>,
    /// Ego per sample.
    pub ego: Vec<EgoSample>,
    /// Per actor, per sample.
    pub actors: Vec<Vec<ActorSample>>,
}

/// A moving participant during the simulation.
struct Mover<'a> {
    path: &'a Path,
    s: f64,
    v: f64,
    a: f64,
    idm: Idm,
    stops: &'a [(f64, LightGroup)],
    committed: Vec<bool>,
    stop_event: Option<(f64, f64)>,
    /// Reference point (path point) to front bumper, m.
    front: f64,
    half_width: f64,
    jerk: Option<(f64, f64)>,
}

/// Footprint summary of any object at one instant.
#[derive(Clone, Copy)]
struct Body {
    centre: V2,
    velocity: V2,
    half_length: f64,
    half_width: f64,
    pedestrian: bool,
}

pub(crate) fn idm_accel(idm: &Idm, v: f64, v_des: f64, gap: Option<(f64, f64)>) -> f64 {
    let free = 1.0 - (v / v_des.max(0.1)).powi(4);
    let inter = gap.map_or(0.0, |(g, dv)| {
        let s_star =
            idm.s0 + (v * idm.headway + v * dv / (2.0 * (idm.a_max * idm.b).sqrt())).max(0.0);
        (s_star / g.max(0.1)).powi(2)
    });
    idm.a_max * (free - inter)
}

impl Mover<'_> {
    fn desired_speed(&self) -> f64 {
        let mut v = self.idm.v0;
        let mut d = 0.0;
        while d <= 60.0 {
            let k = self.path.curvature_at(self.s + self.front + d).abs();
            if k > 1e-4 {
                let v_curve = (CURVE_LAT_ACC / k).sqrt();
                v = v.min((v_curve * v_curve + 2.0 * 1.5 * d).sqrt());
            }
            d += 2.0;
        }
        v
    }

    /// Acceleration given the others (`me` is this mover's own index in `bodies`).
    fn accel(&mut self, t: f64, plan: &SignalPlan, bodies: &[Body], me: usize) -> f64 {
        let v_des = self.desired_speed();
        let s_front = self.s + self.front;
        let mut a = idm_accel(&self.idm, self.v, v_des, None);
        let mut obstacle = |gap: f64, v_lead: f64| {
            a = a.min(idm_accel(
                &self.idm,
                self.v,
                v_des,
                Some((gap, self.v - v_lead)),
            ));
        };
        // Bounding box of the searched part of the path, grown by the widest corridor test:
        // a body whose next 3 s stay outside it can be neither a leader nor a crossing conflict.
        let margin = self.half_width + 2.2;
        let (lo, hi) = self.path.bounds(self.s - 10.0, self.s + 100.0);
        let (lo, hi) = (
            V2::new(lo.x - margin, lo.y - margin),
            V2::new(hi.x + margin, hi.y + margin),
        );
        for (j, b) in bodies.iter().enumerate() {
            let end = b.centre.plus(b.velocity.scale(3.0));
            let outside = b.centre.x.max(end.x) < lo.x
                || b.centre.x.min(end.x) > hi.x
                || b.centre.y.max(end.y) < lo.y
                || b.centre.y.min(end.y) > hi.y;
            if j == me || outside {
                continue;
            }
            let (sj, lat) = self
                .path
                .project_near(b.centre, self.s - 10.0, self.s + 100.0);
            let tangent = V2::from_angle(self.path.heading_at(sj));
            let along = b.velocity.dot(tangent);
            let crossing = b.pedestrian || along < 0.87 * b.velocity.norm() - 0.3;
            if lat.abs() < self.half_width + b.half_width + 0.4
                && sj > self.s
                && sj + b.half_length > s_front - 0.5
                && (sj - self.s) < 90.0
            {
                obstacle(
                    sj - b.half_length - s_front,
                    if crossing { 0.0 } else { along.max(0.0) },
                );
            }
            if crossing {
                for k in 1..=6 {
                    let p = b.centre.plus(b.velocity.scale(0.5 * k as f64));
                    let (sp, lp) = self.path.project_near(p, self.s - 10.0, self.s + 100.0);
                    if lp.abs() < self.half_width + b.half_width + 0.8
                        && sp > s_front - 0.5
                        && sp - self.s < 60.0
                    {
                        obstacle(sp - b.half_length - s_front - 1.0, 0.0);
                        break;
                    }
                }
            }
        }
        for (i, &(s_stop, group)) in self.stops.iter().enumerate() {
            let d = s_stop - s_front;
            if !(-0.5..=90.0).contains(&d) {
                continue;
            }
            let must_stop = match plan.state(group, t) {
                LightState::Red => !self.committed[i],
                LightState::Yellow => {
                    if !self.committed[i] && d < self.v * self.v / (2.0 * 3.0) {
                        self.committed[i] = true;
                    }
                    !self.committed[i]
                }
                LightState::Green => {
                    self.committed[i] = d < 0.5;
                    false
                }
            };
            if must_stop {
                obstacle(d - 0.5, 0.0);
            }
        }
        if let Some((t_ev, s_ev)) = self.stop_event {
            if t >= t_ev {
                obstacle(s_ev - s_front, 0.0);
            }
        }
        let mut a = a.clamp(-8.0, self.idm.a_max);
        if let Some((down, up)) = self.jerk {
            a = self.a + (a - self.a).clamp(-down * DT, up * DT);
        }
        a
    }

    fn step(&mut self, a: f64) {
        let v1 = (self.v + a * DT).max(0.0);
        self.a = (v1 - self.v) / DT;
        self.s += 0.5 * (self.v + v1) * DT;
        self.v = v1;
    }
}

/// Runs the scene: [`STEPS`] samples, −4 … +5 s.
pub fn simulate(plan: &SignalPlan, actors: &[Actor], ego: &EgoSpec) -> Simulation {
    simulate_log(plan, actors, ego, 1)
}

/// Runs the scene long enough for a log of `frames` consecutive frames (at least 1):
/// [`STEPS`] + [`FRAME_STEPS`]·(frames − 1) samples.
pub(crate) fn simulate_log(
    plan: &SignalPlan,
    actors: &[Actor],
    ego: &EgoSpec,
    frames: usize,
) -> Simulation {
    let steps = STEPS + FRAME_STEPS * frames.max(1).saturating_sub(1);
    // Movers: index 0 is the ego; actor i is mover i + 1 when it drives.
    let mut movers: Vec<Option<Mover>> = Vec::with_capacity(actors.len() + 1);
    movers.push(Some(Mover {
        path: &ego.route,
        s: ego.s,
        v: ego.v,
        a: 0.0,
        idm: ego.idm,
        stops: &ego.stops,
        committed: vec![false; ego.stops.len()],
        stop_event: None,
        front: EGO_FRONT,
        half_width: EGO_WIDTH / 2.0,
        jerk: Some(EGO_JERK),
    }));
    let mut walk_s: Vec<f64> = Vec::with_capacity(actors.len());
    let mut walking: Vec<bool> = vec![false; actors.len()];
    for a in actors {
        match &a.behaviour {
            Behaviour::Drive {
                path,
                s,
                v,
                idm,
                stops,
                stop_event,
            } => {
                movers.push(Some(Mover {
                    path,
                    s: *s,
                    v: *v,
                    a: 0.0,
                    idm: *idm,
                    stops,
                    committed: vec![false; stops.len()],
                    stop_event: *stop_event,
                    front: a.length / 2.0,
                    half_width: a.width / 2.0,
                    jerk: None,
                }));
                walk_s.push(0.0);
            }
            Behaviour::Walk { s, .. } => {
                movers.push(None);
                walk_s.push(*s);
            }
            Behaviour::Static { .. } => {
                movers.push(None);
                walk_s.push(0.0);
            }
        }
    }
    let mut sim = Simulation {
        times: Vec::with_capacity(steps),
        ego: Vec::with_capacity(steps),
        actors: vec![Vec::with_capacity(steps); actors.len()],
    };
    for k in 0..steps {
        let t = T_START + k as f64 * DT;
        // 1. Record the state at t.
        let (es, ev, ea) = movers[0]
            .as_ref()
            .map_or((0.0, 0.0, 0.0), |m| (m.s, m.v, m.a));
        let kappa = ego.route.curvature_at(es);
        sim.times.push(t);
        sim.ego.push(EgoSample {
            pose: ego.route.pose_at(es),
            s: es,
            v: ev,
            a: ea,
            yaw_rate: ev * kappa,
            lat_acc: ev * ev * kappa,
        });
        let mut bodies = Vec::with_capacity(actors.len() + 1);
        let ego_pose = ego.route.pose_at(es);
        bodies.push(Body {
            centre: ego_pose.apply(V2::new(EGO_REAR_AXLE_TO_CENTRE, 0.0)),
            velocity: V2::from_angle(ego_pose.heading).scale(ev),
            half_length: (EGO_FRONT + EGO_REAR) / 2.0,
            half_width: EGO_WIDTH / 2.0,
            pedestrian: false,
        });
        for (i, a) in actors.iter().enumerate() {
            let sample = match &a.behaviour {
                Behaviour::Drive { path, .. } => {
                    let (s, v) = movers[i + 1].as_ref().map_or((0.0, 0.0), |m| (m.s, m.v));
                    let p = path.pose_at(s);
                    ActorSample {
                        pose: p,
                        velocity: V2::from_angle(p.heading).scale(v),
                    }
                }
                Behaviour::Walk { path, speed, .. } => {
                    let p = path.pose_at(walk_s[i]);
                    let v = if walking[i] { *speed } else { 0.0 };
                    ActorSample {
                        pose: p,
                        velocity: V2::from_angle(p.heading).scale(v),
                    }
                }
                Behaviour::Static { pose } => ActorSample {
                    pose: *pose,
                    velocity: V2::default(),
                },
            };
            sim.actors[i].push(sample);
            bodies.push(Body {
                centre: sample.pose.pos(),
                velocity: sample.velocity,
                half_length: a.length / 2.0,
                half_width: a.width / 2.0,
                pedestrian: a.class == crate::actor::ActorClass::Pedestrian,
            });
        }
        if k + 1 == steps {
            break;
        }
        // 2. Accelerations from the recorded state (all movers at once), then integrate.
        let accels: Vec<Option<f64>> = movers
            .iter_mut()
            .enumerate()
            .map(|(j, m)| m.as_mut().map(|m| m.accel(t, plan, &bodies, j)))
            .collect();
        for (m, a) in movers.iter_mut().zip(accels) {
            if let (Some(m), Some(a)) = (m.as_mut(), a) {
                m.step(a);
            }
        }
        for (i, a) in actors.iter().enumerate() {
            if let Behaviour::Walk {
                speed,
                start,
                wait_for,
                ..
            } = &a.behaviour
            {
                if !walking[i] && t >= *start {
                    walking[i] = wait_for.is_none_or(|g| plan.state(g, t) == LightState::Green);
                }
                if walking[i] {
                    walk_s[i] += speed * DT;
                }
            }
        }
    }
    sim
}
