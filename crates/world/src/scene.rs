//! One generated scene with every output the data layout stores.
//!
//! What it is: the pipeline seed → [`generate`] → [`simulate_log`] → labels. Per scene it
//! gives the front-camera image, the planning sample (command, ego status, history,
//! future, meta-action plan, focus and warm-up objects), the PDM scene with its PDM-Closed
//! stand-in, the ground-truth gaze map and the W3DA question / answer texts.
//!
//! The command is ours: NAVSIM derives it from the nuPlan route, which the world does not
//! model; we take the route's heading change over the next [`COMMAND_LOOKAHEAD`] m of the
//! ego's route — above +[`COMMAND_TURN`] rad `turn left`, below −[`COMMAND_TURN`] `turn
//! right`, otherwise `go straight` (the world never emits `unknown`).
//! The focus is the flagged candidate of highest risk ([`crate::risk`]) that is ahead of the
//! ego and visible (≥ [`MIN_VISIBLE_PX`] rendered pixels); scenes without one carry no focus.
//! The other relevant candidates ahead — flagged, or of risk ≥ [`RELEVANT_RISK`], the objects
//! the gaze map draws — follow it as the sample's `extra_foci`, by decreasing risk (ties: the
//! later candidate first, as the focus itself is chosen), at most [`MAX_FOCI`] foci in all —
//! the multi-focus variant's labels (ours: the paper has one focus); the dataset keeps the
//! first K ([`crate::dataset::WorldConfig::max_foci`]).
//!
//! A *log* ([`generate_log`]) is the same world simulated longer and cut into consecutive
//! frames 0.5 s apart ([`crate::sim::FRAME_DT`]), each with all of the outputs above; they share
//! the log name, their timestamps step by 0.5 s, and frame 0 is exactly [`generate_scene`]'s
//! scene (same token), so the scorer pairs each later frame with the one before it for
//! extended comfort (`../shared/spec/navsim-pdm.md` §2.10).
//! What it is not: the file writer ([`crate::dataset`]).

use crate::camera::{Box3, Camera, ImageBox};
use crate::describe::{category, describe_actor, describe_light, relative_position};
use crate::gaze::{gaze_map, object_sigma, Blob, ROAD_PRIOR};
use crate::geometry::Pose;
use crate::pdm_closed::pdm_closed;
use crate::pdm_export::pdm_scene;
use crate::render::{render, scene_drawables, signal_head_box};
use crate::risk::{screen_light, screen_object, PathRelation, Screen, NEAR_PATH_M};
use crate::scenario::{generate, LayoutKind, World};
use crate::sim::{
    frame_index, frame_time, relative_time, simulate_log, Simulation, EGO_FRONT, EGO_WIDTH,
    FRAME_DT, FRAME_STEPS,
};
use focusdrive_data::sample::{
    EgoStatus, FocusCategory, FocusLabel, HistoryPose, Intrinsics, ObjectLabel, PlanningSample,
};
use focusdrive_format::{DrivingCommand, MetaAction, Waypoint};
use focusdrive_pdm::scene::Scene;
use image::{GrayImage, RgbImage};

/// Route length over which the command looks for a turn, m.
pub(crate) const COMMAND_LOOKAHEAD: f64 = 50.0;
/// Heading change that makes a turn command, rad.
pub(crate) const COMMAND_TURN: f64 = 0.5;
/// Rendered pixels an object needs to be a focus or warm-up object.
pub(crate) const MIN_VISIBLE_PX: usize = 12;
/// Most warm-up objects per scene.
pub const MAX_OBJECTS: usize = 6;
/// Most foci (the focus and its extra foci) per scene.
pub const MAX_FOCI: usize = MAX_OBJECTS;
/// Risk from which an object ahead is relevant: drawn in the gaze map, and an extra focus.
pub const RELEVANT_RISK: f64 = 0.2;
/// The `rule` of an extra focus for which no screening rule fired (relevant by its risk).
pub const RISK_RULE: &str = "risk";

/// How to generate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SceneOptions {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
}

impl Default for SceneOptions {
    fn default() -> Self {
        Self {
            width: crate::render::DEFAULT_WIDTH,
            height: crate::render::DEFAULT_HEIGHT,
        }
    }
}

/// Every output of one scene.
#[derive(Debug, Clone)]
pub struct WorldScene {
    /// Front-camera image at t0.
    pub image: RgbImage,
    /// Ground-truth gaze map (same size as the image).
    pub gaze: GrayImage,
    /// The planning sample (its `image` path is `images/<token>.png`).
    pub sample: PlanningSample,
    /// The PDM scene.
    pub pdm: Scene,
    /// Scenario description (the gaze prompt's `{scene}`).
    pub description: String,
    /// W3DA-style answer: regions and reasons.
    pub answer: String,
}

/// The token of a scene seed: 16 hex digits (NAVSIM tokens are 16; 17 would mark synthetic scenes).
pub(crate) fn token_of(seed: u64) -> String {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03;
    x = (x ^ (x >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    format!("{:016x}", x ^ (x >> 29))
}

/// The token of frame `frame` of the log of `seed`: [`token_of`]`(seed)` for frame 0, a hash of
/// both otherwise (a clash with another seed's token has probability ~2⁻⁶⁴ per pair; the dataset
/// writer refuses duplicates).
pub(crate) fn frame_token(seed: u64, frame: usize) -> String {
    if frame == 0 {
        return token_of(seed);
    }
    token_of(seed.rotate_left(17) ^ (frame as u64).wrapping_mul(0xA24B_AED4_963E_E407))
}

/// The log name of a seed's scene (every frame of its log carries it).
pub(crate) fn log_name_of(seed: u64) -> String {
    format!("world-{seed:010}")
}

/// The timestamp of frame `frame` of a seed's log, µs: logs start 10 s apart per seed (modulo
/// 10⁹ seeds, so that any u64 seed fits an i64), frames 0.5 s apart.
pub(crate) fn timestamp_of(seed: u64, frame: usize) -> i64 {
    let frame_us = (FRAME_DT * 1e6) as i64;
    1_600_000_000_000_000 + (seed % 1_000_000_000) as i64 * 10_000_000 + frame as i64 * frame_us
}

/// Most frames a log may have: they must fit the 10 s between two seeds' timestamps.
pub(crate) const MAX_LOG_FRAMES: usize = 20;

struct Candidate {
    label: ObjectLabel,
    screen: Screen,
    ahead: bool,
}

fn label(
    token: String,
    category: FocusCategory,
    description: String,
    relative_position: String,
    b: ImageBox,
    cam: &Camera,
) -> ObjectLabel {
    let (cu, cv) = b.centre();
    ObjectLabel {
        token,
        category,
        description,
        relative_position,
        image_box: [b.u0, b.v0, b.u1, b.v1],
        location: [cu / cam.width as f64, cv / cam.height as f64],
    }
}

fn command_of(world: &World, sim: &Simulation, t0: usize) -> DrivingCommand {
    let route = &world.ego.route;
    let s = sim.ego[t0].s;
    let dh =
        crate::geometry::wrap_angle(route.heading_at(s + COMMAND_LOOKAHEAD) - route.heading_at(s));
    if dh > COMMAND_TURN {
        DrivingCommand::TurnLeft
    } else if dh < -COMMAND_TURN {
        DrivingCommand::TurnRight
    } else {
        DrivingCommand::GoStraight
    }
}

fn scene_text(world: &World, light: Option<crate::lights::LightState>) -> String {
    let lanes = world.map.arms.first().map_or(1, |a| a.incoming.len());
    let lanes_word = if lanes == 1 { "one lane" } else { "two lanes" };
    let road = match world.kind {
        LayoutKind::Straight => "a straight urban road",
        LayoutKind::Curve => "a curving road",
        LayoutKind::Intersection => "an urban road approaching a signalised intersection",
    };
    let mut s = format!("Daytime, clear weather, {road} with {lanes_word} in the ego direction.");
    if let Some(l) = light {
        s.push_str(&format!(
            " The ego signal shows {}.",
            describe_light(l).trim_end_matches(" traffic light")
        ));
    }
    s
}

/// Generates scene `seed` with its outputs.
pub fn generate_scene(seed: u64, opts: SceneOptions) -> WorldScene {
    let world = generate(seed);
    let sim = simulate_log(&world.plan, &world.actors, &world.ego, 1);
    frame_scene(&world, &sim, 0, opts)
}

/// Generates the log of `seed`: `frames` consecutive frames 0.5 s apart (1 ..=
/// [`MAX_LOG_FRAMES`]; larger counts are clamped), frame 0 being [`generate_scene`]`(seed)`.
pub fn generate_log(seed: u64, frames: usize, opts: SceneOptions) -> Vec<WorldScene> {
    let frames = frames.clamp(1, MAX_LOG_FRAMES);
    let world = generate(seed);
    let sim = simulate_log(&world.plan, &world.actors, &world.ego, frames);
    (0..frames)
        .map(|f| frame_scene(&world, &sim, f, opts))
        .collect()
}

/// Every output of frame `frame` of a simulated world.
fn frame_scene(world: &World, sim: &Simulation, frame: usize, opts: SceneOptions) -> WorldScene {
    let seed = world.seed;
    let t0 = frame_index(frame);
    let now = frame_time(frame);
    let e0 = sim.ego[t0];
    let ego = e0.pose;
    let cam = Camera::new(opts.width, opts.height, ego);
    let poses: Vec<Pose> = sim.actors.iter().map(|tr| tr[t0].pose).collect();
    let drawables = scene_drawables(&world.map, &world.plan, &world.actors, &poses, now);
    let rendered = render(&world.map, &cam, &drawables);
    let token = frame_token(seed, frame);
    // 1. Candidates: every actor, then the ego's signal.
    let mut cands: Vec<Candidate> = Vec::new();
    for (i, a) in world.actors.iter().enumerate() {
        let s = sim.actors[i][t0];
        let rel = ego.relative(s.pose);
        let vel = Pose::new(0.0, 0.0, -ego.heading).rotate(s.velocity);
        let (sj, lat) = world
            .ego
            .route
            .project_near(s.pose.pos(), e0.s - 10.0, e0.s + 100.0);
        let corridor = EGO_WIDTH / 2.0 + a.width / 2.0 + 0.3;
        let in_corridor = sj > e0.s && lat.abs() < corridor && rel.x > 0.0;
        let path = if in_corridor {
            PathRelation::Corridor
        } else if sj > e0.s && lat.abs() < corridor + NEAR_PATH_M {
            PathRelation::Near
        } else {
            PathRelation::Off
        };
        let screen = screen_object(a.class, rel, vel, (a.length, a.width), path, e0.v);
        let Some(b) = cam.image_box(&drawables[i].bound) else {
            continue;
        };
        if rendered.visible_pixels[i] < MIN_VISIBLE_PX {
            continue;
        }
        cands.push(Candidate {
            label: label(
                a.id.clone(),
                category(a.class),
                describe_actor(a),
                relative_position(rel, vel, in_corridor),
                b,
                &cam,
            ),
            screen,
            ahead: rel.x > EGO_FRONT,
        });
    }
    let mut ego_light = None;
    if let Some(&(s_stop, group)) = world
        .ego
        .stops
        .iter()
        .find(|(s, _)| *s > e0.s + EGO_FRONT - 0.5)
    {
        let state = world.plan.state(group, now);
        ego_light = Some(state);
        let li = world.map.lights.iter().position(|l| l.arm == 0);
        if let Some(li) = li {
            let head: Box3 = signal_head_box(&world.map.lights[li]);
            let di = world.actors.len() + li;
            if let Some(b) = cam
                .image_box(&head)
                .filter(|_| rendered.visible_pixels[di] >= MIN_VISIBLE_PX / 3)
            {
                let d = s_stop - e0.s - EGO_FRONT;
                let rel = ego.relative(Pose::new(
                    world.map.lights[li].head.x,
                    world.map.lights[li].head.y,
                    0.0,
                ));
                cands.push(Candidate {
                    label: label(
                        world.map.lights[li].id.clone(),
                        FocusCategory::TrafficLight,
                        describe_light(state),
                        format!(
                            "over the ego lane at the stop line, {:.0} m away",
                            rel.x.hypot(rel.y).max(d)
                        ),
                        b,
                        &cam,
                    ),
                    screen: screen_light(state, d),
                    ahead: true,
                });
            }
        }
    }
    // 2. Foci: the focus is flagged, ahead, highest risk (ties: the later candidate, as
    //    `max_by` picks); the extra foci are the other relevant ones ahead, in the same order.
    let by_risk = |(i, a): &(usize, &Candidate), (j, b): &(usize, &Candidate)| {
        b.screen.risk.total_cmp(&a.screen.risk).then(j.cmp(i))
    };
    let mut relevant: Vec<(usize, &Candidate)> = cands
        .iter()
        .enumerate()
        .filter(|(_, c)| c.ahead && (c.screen.rule.is_some() || c.screen.risk >= RELEVANT_RISK))
        .collect();
    relevant.sort_by(by_risk);
    let first = relevant.iter().position(|(_, c)| c.screen.rule.is_some());
    let to_label = |c: &Candidate| FocusLabel {
        object: c.label.clone(),
        rule: c.screen.rule.unwrap_or(RISK_RULE).to_string(),
        risk: c.screen.risk,
        ttc_s: c.screen.ttc,
        safety_field: c.screen.field,
    };
    let focus = first.map(|k| to_label(relevant[k].1));
    let extra_foci: Vec<FocusLabel> = match first {
        Some(k) => relevant
            .iter()
            .enumerate()
            .filter(|&(n, _)| n != k)
            .take(MAX_FOCI - 1)
            .map(|(_, (_, c))| to_label(c))
            .collect(),
        None => Vec::new(),
    };
    // 3. Warm-up objects: the most risky visible ones ahead.
    let mut ranked: Vec<&Candidate> = cands.iter().filter(|c| c.ahead).collect();
    ranked.sort_by(|a, b| b.screen.risk.total_cmp(&a.screen.risk));
    let objects: Vec<ObjectLabel> = ranked
        .iter()
        .take(MAX_OBJECTS)
        .map(|c| c.label.clone())
        .collect();
    // 4. Gaze map: relevant objects weighted by risk, plus the road ahead.
    let mut blobs: Vec<Blob> = ranked
        .iter()
        .filter(|c| c.screen.risk >= RELEVANT_RISK)
        .map(|c| {
            let [u0, v0, u1, v1] = c.label.image_box;
            Blob {
                u: (u0 + u1) / 2.0,
                v: (v0 + v1) / 2.0,
                sigma: object_sigma(u1 - u0, v1 - v0, cam.width),
                weight: c.screen.risk,
            }
        })
        .collect();
    let ahead = world.ego.route.point_at(e0.s + 30.0);
    let c_ahead = cam.to_camera((ahead.x, ahead.y, 0.8));
    if c_ahead.z > 1.0 {
        let (u, v) = cam.project(c_ahead);
        blobs.push(Blob {
            u,
            v,
            sigma: 0.06 * cam.width as f64,
            weight: ROAD_PRIOR,
        });
    }
    let gaze = gaze_map(cam.width, cam.height, &blobs);
    // 5. Planning targets.
    let future: Vec<Waypoint> = (1..=8)
        .map(|k| {
            let p = ego.relative(sim.ego[t0 + FRAME_STEPS * k].pose);
            Waypoint::new(p.x, p.y, p.heading)
        })
        .collect();
    let history: Vec<HistoryPose> = [15usize, 10, 5, 0]
        .iter()
        .map(|&d| {
            let p = ego.relative(sim.ego[t0 - d].pose);
            HistoryPose {
                t: relative_time(sim, t0 - d, t0),
                x: p.x,
                y: p.y,
                heading: p.heading,
            }
        })
        .collect();
    let command = command_of(world, sim, t0);
    let closed = pdm_closed(world, sim, frame);
    let log_name = log_name_of(seed);
    let timestamp_us = timestamp_of(seed, frame);
    let pdm = pdm_scene(world, sim, frame, &closed, &token, &log_name, timestamp_us);
    let (cx, cy) = cam.principal();
    let description = scene_text(world, ego_light);
    let answer = match &focus {
        Some(f) => {
            let why = match f.rule.as_str() {
                "traffic_light" => "obey the signal at the stop line",
                "ttc" => "avoid a collision on its current course",
                _ => "keep a safe distance from it",
            };
            format!("Number of regions: 2. Region 1: the {} {}. Reason 1: To {why}. Region 2: the road ahead. Reason 2: To keep the lane.", f.object.description, f.object.relative_position)
        }
        None => "Number of regions: 1. Region 1: the road ahead. Reason 1: To keep the lane and watch for hazards.".to_string(),
    };
    let sample = PlanningSample {
        token: token.clone(),
        log_name,
        timestamp_us,
        image: focusdrive_data::layout::image_rel_path(&token, "png"),
        image_width: cam.width,
        image_height: cam.height,
        intrinsics: Some(Intrinsics {
            focal: cam.focal,
            cx,
            cy,
        }),
        driving_command: command.one_hot(),
        ego: EgoStatus {
            vx: e0.v,
            vy: 0.0,
            ax: e0.a,
            ay: e0.lat_acc,
        },
        history,
        meta_action: MetaAction::from_future(&future).ok(),
        future,
        focus,
        extra_foci,
        objects,
    };
    WorldScene {
        image: rendered.image,
        gaze,
        sample,
        pdm,
        description,
        answer,
    }
}
