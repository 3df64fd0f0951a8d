//! Scenario generation: a random but reproducible scene from a seed.
//!
//! What it is: the sampler that picks a layout (straight road, curve, signalised four-way
//! intersection), lane counts and speed limits, the ego's lane, route and desired speed,
//! the signal plan, and the other participants — lead vehicles (some braking to a stop),
//! neighbours and oncoming traffic, cross traffic, parked cars, jaywalkers, pedestrians at
//! crosswalks and on sidewalks, cyclists, cones and barriers. Everything comes from one
//! ChaCha8 stream seeded with the scene seed, so a seed always gives the same scene.
//! What it is not: the simulation ([`crate::sim`]) or the outputs ([`crate::scene`]).

use crate::actor::{Actor, ActorClass, Behaviour, Colour, Idm, PEDESTRIAN_COLOUR, VEHICLE_COLOURS};
use crate::geometry::{boxes_overlap, Path, Pose, V2};
use crate::lights::{LightGroup, SignalPlan};
use crate::road::{intersection, open_road, ArmSpec, RoadMap, LANE_WIDTH};
use crate::sim::{EgoSpec, EGO_FRONT, EGO_REAR, EGO_REAR_AXLE_TO_CENTRE, EGO_WIDTH, T_START};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// The kind of road a scene is built on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LayoutKind {
    /// A straight road.
    Straight,
    /// A road bending left or right.
    Curve,
    /// A signalised four-way intersection.
    Intersection,
}

/// A generated scene before simulation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct World {
    /// The seed it came from.
    pub seed: u64,
    /// Layout.
    pub kind: LayoutKind,
    /// Static map.
    pub map: RoadMap,
    /// Signal plan (also present, unused, without an intersection).
    pub plan: SignalPlan,
    /// Other participants.
    pub actors: Vec<Actor>,
    /// The ego driver.
    pub ego: EgoSpec,
    /// Lanes and connectors the ego's route uses, in order.
    pub route_lanes: Vec<String>,
    /// Every lane and connector of the route's roadblocks (NAVSIM `route_lane_ids`).
    pub route_lane_ids: Vec<String>,
}

/// Smoothing half-window (samples of 0.5 m) applied to every driven path.
const SMOOTH: usize = 8;

fn idm(v0: f64) -> Idm {
    Idm {
        v0,
        a_max: 1.5,
        b: 2.0,
        s0: 3.0,
        headway: 1.4,
    }
}

fn chain(map: &RoadMap, ids: &[&str]) -> Path {
    let mut pts: Vec<V2> = Vec::new();
    for id in ids {
        if let Some(l) = map.lane(id) {
            pts.extend(l.path.points.iter().copied());
        }
    }
    Path::smoothed(&pts, SMOOTH)
}

fn pick_colour(rng: &mut ChaCha8Rng) -> Colour {
    VEHICLE_COLOURS[rng.gen_range(0..VEHICLE_COLOURS.len())]
}

/// Builds actors one by one, refusing any that would overlap the ego or earlier actors at
/// the simulation start.
struct Cast {
    actors: Vec<Actor>,
    ego_start: Pose,
    next: usize,
}

impl Cast {
    fn start_pose(a: &Actor) -> Pose {
        match &a.behaviour {
            Behaviour::Static { pose } => *pose,
            Behaviour::Drive { path, s, .. } | Behaviour::Walk { path, s, .. } => path.pose_at(*s),
        }
    }

    fn push(&mut self, class: ActorClass, colour: Colour, behaviour: Behaviour) -> bool {
        let (length, width, height) = class.size();
        let prefix = match class.object_type() {
            focusdrive_pdm::scene::ObjectType::Vehicle => "veh",
            focusdrive_pdm::scene::ObjectType::Pedestrian => "ped",
            focusdrive_pdm::scene::ObjectType::Bicycle => "cyc",
            _ => "obj",
        };
        let actor = Actor {
            id: format!("{prefix}_{}", self.next),
            class,
            colour,
            length,
            width,
            height,
            behaviour,
        };
        let pose = Self::start_pose(&actor);
        let ego_centre = self
            .ego_start
            .compose(Pose::new(EGO_REAR_AXLE_TO_CENTRE, 0.0, 0.0));
        if boxes_overlap(
            (pose, length, width),
            (ego_centre, EGO_FRONT + EGO_REAR, EGO_WIDTH),
            1.0,
        ) {
            return false;
        }
        if self.actors.iter().any(|o| {
            boxes_overlap(
                (pose, length, width),
                (Self::start_pose(o), o.length, o.width),
                0.8,
            )
        }) {
            return false;
        }
        self.next += 1;
        self.actors.push(actor);
        true
    }
}

fn vehicle_class(rng: &mut ChaCha8Rng) -> ActorClass {
    match rng.gen_range(0..10) {
        0 => ActorClass::Truck,
        1 => ActorClass::Bus,
        _ => ActorClass::Car,
    }
}

/// Adds a vehicle of random class and colour with a `Behaviour::Drive`.
fn add_vehicle(cast: &mut Cast, rng: &mut ChaCha8Rng, behaviour: Behaviour) -> bool {
    let class = vehicle_class(rng);
    let colour = pick_colour(rng);
    cast.push(class, colour, behaviour)
}

/// A driving behaviour: `path` from arc length `s` at speed `v`, desired speed `v0`.
fn drive(
    path: Path,
    s: f64,
    v: f64,
    v0: f64,
    stops: Vec<(f64, LightGroup)>,
    stop_event: Option<(f64, f64)>,
) -> Behaviour {
    Behaviour::Drive {
        path,
        s,
        v,
        idm: idm(v0),
        stops,
        stop_event,
    }
}

/// Arc length on `path` of the stop line of `map.arms[arm]`, when the path crosses it.
fn stop_on(map: &RoadMap, path: &Path, arm: usize) -> Option<f64> {
    let (a, b) = map.arms.get(arm)?.stop_line?;
    let mid = a.plus(b).scale(0.5);
    let (s, lat) = path.project(mid);
    (lat.abs() < 0.6 * a.dist(b) && s > 0.5 && s < path.length() - 0.5).then_some(s)
}

/// Generates the scene of `seed`.
pub fn generate(seed: u64) -> World {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let kind = match rng.gen_range(0..10) {
        0..=2 => LayoutKind::Straight,
        3..=4 => LayoutKind::Curve,
        _ => LayoutKind::Intersection,
    };
    let limit = [8.9, 11.2, 13.4, 15.6][rng.gen_range(0..4)]; // 20, 25, 30, 35 mph
    let plan = SignalPlan {
        green_a: rng.gen_range(8.0..16.0),
        green_b: rng.gen_range(8.0..14.0),
        yellow: 3.5,
        all_red: 2.0,
        offset: 0.0,
    };
    let plan = SignalPlan {
        offset: -rng.gen_range(0.0..plan.cycle()),
        ..plan
    };
    let v0 = limit * rng.gen_range(0.85..1.0);
    let v_start = v0 * rng.gen_range(0.55..1.0);
    match kind {
        LayoutKind::Straight | LayoutKind::Curve => {
            open_scene(&mut rng, seed, kind, limit, plan, v0, v_start)
        }
        LayoutKind::Intersection => intersection_scene(&mut rng, seed, limit, plan, v0, v_start),
    }
}

fn open_scene(
    rng: &mut ChaCha8Rng,
    seed: u64,
    kind: LayoutKind,
    limit: f64,
    plan: SignalPlan,
    v0: f64,
    v_start: f64,
) -> World {
    let n_fwd = rng.gen_range(1..=2);
    let n_bwd = rng.gen_range(1..=2);
    let ego_lane = rng.gen_range(0..n_fwd);
    let (curve_start, radius, angle) = match kind {
        LayoutKind::Curve => {
            let sign = if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
            (
                rng.gen_range(5.0..40.0),
                rng.gen_range(45.0..120.0),
                sign * rng.gen_range(0.6..1.4),
            )
        }
        _ => (0.0, 0.0, 0.0),
    };
    let map = open_road(n_fwd, n_bwd, ego_lane, curve_start, radius, angle, limit);
    let ego_lane_id = format!("lane_main_in_{ego_lane}");
    let route = chain(&map, &[&ego_lane_id]);
    let s_t0 = route.project(V2::new(0.0, 0.0)).0;
    let s_ego = s_t0 + T_START * v_start;
    let ego = EgoSpec {
        route: route.clone(),
        s: s_ego,
        v: v_start,
        idm: idm(v0),
        stops: vec![],
    };
    let mut cast = Cast {
        actors: Vec::new(),
        ego_start: route.pose_at(s_ego),
        next: 0,
    };
    let road_right = -((n_fwd - ego_lane) as f64 - 0.5) * LANE_WIDTH; // lateral of the right road edge from the ego lane
    let road_left = (ego_lane as f64 + 0.5 + n_bwd as f64) * LANE_WIDTH;
    // Lead vehicle, sometimes braking to a stop.
    if rng.gen_bool(0.65) {
        let gap = rng.gen_range(8.0..45.0);
        let v = v_start * rng.gen_range(0.0..1.0);
        let s = s_ego + EGO_FRONT + gap + 2.5;
        let event = rng.gen_bool(0.35).then(|| {
            let t_ev = rng.gen_range(-1.5..1.5);
            (t_ev, s + v * (t_ev - T_START) + rng.gen_range(12.0..30.0))
        });
        let v_lead = v0 * rng.gen_range(0.8..1.0);
        add_vehicle(
            &mut cast,
            rng,
            drive(route.clone(), s, v, v_lead, vec![], event),
        );
    }
    // Neighbours in the other forward lanes and oncoming traffic.
    for lane in 0..n_fwd {
        if lane == ego_lane {
            continue;
        }
        for _ in 0..rng.gen_range(0..=2) {
            let path = chain(&map, &[&format!("lane_main_in_{lane}")]);
            let s = s_ego + rng.gen_range(-25.0..70.0);
            let v = limit * rng.gen_range(0.6..1.0);
            add_vehicle(&mut cast, rng, drive(path, s, v, v, vec![], None));
        }
    }
    for lane in 0..n_bwd {
        for _ in 0..rng.gen_range(0..=2) {
            let path = chain(&map, &[&format!("lane_main_out_{lane}")]);
            let (s_near, _) = path.project(route.point_at(s_t0));
            let s = s_near + rng.gen_range(-140.0..-10.0);
            let v = limit * rng.gen_range(0.6..1.0);
            add_vehicle(&mut cast, rng, drive(path, s, v, v, vec![], None));
        }
    }
    // Parked cars on the right shoulder.
    for _ in 0..rng.gen_range(0..=2) {
        let s = s_t0 + rng.gen_range(5.0..70.0);
        let p = route.pose_at(s);
        let pos = p.apply(V2::new(0.0, road_right - 1.6));
        cast.push(
            ActorClass::Car,
            pick_colour(rng),
            Behaviour::Static {
                pose: Pose::new(pos.x, pos.y, p.heading),
            },
        );
    }
    // Cones closing the right shoulder, or a barrier.
    if rng.gen_bool(0.2) {
        let s = s_t0 + rng.gen_range(15.0..60.0);
        let class = if rng.gen_bool(0.5) {
            ActorClass::TrafficCone
        } else {
            ActorClass::Barrier
        };
        for k in 0..3 {
            let p = route.pose_at(s + 4.0 * k as f64);
            let pos = p.apply(V2::new(0.0, road_right - 0.6));
            cast.push(
                class,
                Colour {
                    name: "orange",
                    rgb: [235, 110, 20],
                },
                Behaviour::Static {
                    pose: Pose::new(pos.x, pos.y, p.heading),
                },
            );
        }
    }
    // A cyclist riding the right edge of the rightmost lane.
    if rng.gen_bool(0.25) {
        let right_lane = chain(&map, &[&format!("lane_main_in_{}", n_fwd - 1)]);
        let path = Path::new(&right_lane.offset(-1.0));
        let s = s_ego + rng.gen_range(15.0..50.0);
        let v = rng.gen_range(3.5..6.0);
        cast.push(
            ActorClass::Cyclist,
            Colour {
                name: "yellow",
                rgb: [230, 200, 40],
            },
            Behaviour::Drive {
                path,
                s,
                v,
                idm: idm(v),
                stops: vec![],
                stop_event: None,
            },
        );
    }
    // A jaywalker crossing from the right (or left) kerb ahead.
    if rng.gen_bool(0.3) {
        let d = rng.gen_range(18.0..45.0);
        let p = route.pose_at(s_t0 + d);
        let (from, to) = if rng.gen_bool(0.7) {
            (road_right - 1.5, road_left + 1.5)
        } else {
            (road_left + 1.5, road_right - 1.5)
        };
        let path = Path::new(&[p.apply(V2::new(0.0, from)), p.apply(V2::new(0.0, to))]);
        let speed = rng.gen_range(1.1..1.7);
        cast.push(
            ActorClass::Pedestrian,
            PEDESTRIAN_COLOUR,
            Behaviour::Walk {
                path,
                s: 0.0,
                speed,
                start: rng.gen_range(-2.0..0.5),
                wait_for: None,
            },
        );
    }
    // Pedestrians on the sidewalks.
    for _ in 0..rng.gen_range(0..=3) {
        let s = s_t0 + rng.gen_range(-5.0..60.0);
        let right = rng.gen_bool(0.5);
        let lat = if right {
            road_right - 3.0
        } else {
            road_left + 3.0
        };
        let a = route.pose_at(s).apply(V2::new(0.0, lat));
        let b = route.pose_at(s + 40.0).apply(V2::new(0.0, lat));
        let (a, b) = if rng.gen_bool(0.5) { (a, b) } else { (b, a) };
        cast.push(
            ActorClass::Pedestrian,
            Colour {
                name: "dark",
                rgb: [70, 60, 80],
            },
            Behaviour::Walk {
                path: Path::new(&[a, b]),
                s: 0.0,
                speed: rng.gen_range(1.0..1.6),
                start: -2.0,
                wait_for: None,
            },
        );
    }
    let route_lane_ids = (0..n_fwd).map(|i| format!("lane_main_in_{i}")).collect();
    World {
        seed,
        kind,
        map,
        plan,
        actors: cast.actors,
        ego,
        route_lanes: vec![ego_lane_id],
        route_lane_ids,
    }
}

fn intersection_scene(
    rng: &mut ChaCha8Rng,
    seed: u64,
    limit: f64,
    plan: SignalPlan,
    v0: f64,
    v_start: f64,
) -> World {
    let ego_road = ArmSpec {
        n_in: rng.gen_range(1..=2),
        n_out: rng.gen_range(1..=2),
        limit,
    };
    let cross_road = ArmSpec {
        n_in: rng.gen_range(1..=2),
        n_out: rng.gen_range(1..=2),
        limit: [8.9, 11.2, 13.4][rng.gen_range(0..3)],
    };
    let turn = match rng.gen_range(0..4) {
        0 => "left",
        1 => "right",
        _ => "straight",
    };
    let ego_lane = match turn {
        "left" => 0,
        "right" => ego_road.n_in - 1,
        _ => rng.gen_range(0..ego_road.n_in),
    };
    let h_x = cross_road.n_in.max(cross_road.n_out) as f64 * LANE_WIDTH + 1.5;
    let distance = h_x + rng.gen_range(10.0..70.0);
    let map = intersection(distance, ego_road, cross_road, ego_lane);
    let from = format!("lane_w_in_{ego_lane}");
    let conn = map
        .connections
        .iter()
        .find(|(f, c, _)| *f == from && c.contains(&format!("_{turn}_")))
        .or_else(|| map.connections.iter().find(|(f, _, _)| *f == from))
        .cloned()
        .unwrap_or_default();
    let route_lanes = vec![conn.0.clone(), conn.1.clone(), conn.2.clone()];
    let refs: Vec<&str> = route_lanes.iter().map(String::as_str).collect();
    let route = chain(&map, &refs);
    let s_t0 = route.project(V2::new(0.0, 0.0)).0;
    let s_ego = s_t0 + T_START * v_start;
    let stops: Vec<(f64, LightGroup)> = stop_on(&map, &route, 0)
        .map(|s| vec![(s, LightGroup::A)])
        .unwrap_or_default();
    let ego = EgoSpec {
        route: route.clone(),
        s: s_ego,
        v: v_start,
        idm: idm(v0),
        stops,
    };
    let mut cast = Cast {
        actors: Vec::new(),
        ego_start: route.pose_at(s_ego),
        next: 0,
    };
    let group_of = |arm: usize| {
        if arm % 2 == 0 {
            LightGroup::A
        } else {
            LightGroup::B
        }
    };
    // Vehicles on every arm's incoming lanes, through a random connector.
    for arm in 0..4 {
        let name = ["w", "n", "e", "s"][arm];
        let count = if arm == 0 {
            usize::from(rng.gen_bool(0.6))
        } else {
            rng.gen_range(0..=2)
        };
        for _ in 0..count {
            let options: Vec<&(String, String, String)> = map
                .connections
                .iter()
                .filter(|(f, _, _)| f.starts_with(&format!("lane_{name}_in_")))
                .collect();
            if options.is_empty() {
                continue;
            }
            let (f, c, t) = options[rng.gen_range(0..options.len())].clone();
            let path = chain(&map, &[&f, &c, &t]);
            let stops = stop_on(&map, &path, arm)
                .map(|s| vec![(s, group_of(arm))])
                .unwrap_or_default();
            let s_stop = stops.first().map_or(path.length() / 2.0, |x| x.0);
            let s = if arm == 0 && f == from {
                s_ego + EGO_FRONT + rng.gen_range(8.0..40.0)
            } else {
                s_stop - rng.gen_range(5.0..80.0)
            };
            let v = limit * rng.gen_range(0.3..1.0);
            let v_des = limit * rng.gen_range(0.8..1.0);
            add_vehicle(&mut cast, rng, drive(path, s, v, v_des, stops, None));
        }
    }
    // Pedestrians at crosswalks, waiting for their walk signal.
    for _ in 0..rng.gen_range(0..=3) {
        let cw = map.crosswalks[rng.gen_range(0..map.crosswalks.len())].clone();
        let (a, b) = if rng.gen_bool(0.5) {
            (cw.a, cw.b)
        } else {
            (cw.b, cw.a)
        };
        let path = Path::new(&[a, b]);
        let s = if rng.gen_bool(0.4) {
            rng.gen_range(0.0..path.length())
        } else {
            0.0
        };
        cast.push(
            ActorClass::Pedestrian,
            PEDESTRIAN_COLOUR,
            Behaviour::Walk {
                path,
                s,
                speed: rng.gen_range(1.1..1.6),
                start: rng.gen_range(-2.0..2.0),
                wait_for: Some(cw.walk_with),
            },
        );
    }
    // Parked car before the intersection on the right.
    if rng.gen_bool(0.3) {
        let right_edge = -((ego_road.n_in - ego_lane) as f64 - 0.5) * LANE_WIDTH;
        let s = s_t0 + rng.gen_range(-5.0..(distance - h_x - 15.0).max(0.0));
        let p = route.pose_at(s);
        let pos = p.apply(V2::new(0.0, right_edge - 1.6));
        cast.push(
            ActorClass::Car,
            pick_colour(rng),
            Behaviour::Static {
                pose: Pose::new(pos.x, pos.y, p.heading),
            },
        );
    }
    let mut route_lane_ids: Vec<String> = Vec::new();
    for (f, c, t) in &map.connections {
        if f.starts_with("lane_w_in_") && t.starts_with(&conn.2[..conn.2.rfind('_').unwrap_or(0)]) {
            for id in [f, c, t] {
                if !route_lane_ids.contains(id) {
                    route_lane_ids.push(id.clone());
                }
            }
        }
    }
    World {
        seed,
        kind: LayoutKind::Intersection,
        map,
        plan,
        actors: cast.actors,
        ego,
        route_lanes,
        route_lane_ids,
    }
}
