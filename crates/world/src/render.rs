//! The front-camera renderer: flat ground, lane markings, shaded 3-D boxes and lights.
//!
//! What it is: a small software rasteriser for [`Camera`]. The ground is a bird's-eye
//! texture (0.1 m cells, 130 m ahead × 110 m wide, in the ego frame) painted with grass,
//! sidewalks, asphalt, crosswalks, stop lines and lane markings, then looked up per pixel
//! through the ground-plane ray and hazed with distance. Objects are unions of boxes
//! (car: wheels, body, glass cabin; pedestrian: legs, torso, head; signal: pole, mast arm,
//! head with lit lamp), drawn far to near (painter's algorithm), each face clipped to the
//! near plane and Lambert-shaded under a fixed sun. An id buffer records which object owns
//! each pixel, so visibility (pixels actually seen) comes with the image.
//! What it is not: photorealistic, and it draws no shadows or textures on objects.

use crate::actor::{Actor, ActorClass};
use crate::camera::{Box3, Cam3, Camera, MOUNT_HEIGHT, MOUNT_X, NEAR};
use crate::geometry::{Pose, V2};
use crate::lights::{LightState, SignalPlan};
use crate::road::{LightPost, MarkingStyle, RoadMap};
use focusdrive_draw::raster::{draw_polyline, fill_polygon};
use image::{Rgb, RgbImage};

/// Default image width, px.
pub(crate) const DEFAULT_WIDTH: u32 = 512;
/// Default image height, px.
pub(crate) const DEFAULT_HEIGHT: u32 = 288;

const CELL: f64 = 0.1;
const TEX_BACK: f64 = 5.0;
const TEX_AHEAD: f64 = 125.0;
const TEX_HALF: f64 = 55.0;
const GRASS: [u8; 3] = [92, 118, 70];
const SIDEWALK: [u8; 3] = [150, 148, 140];
const ASPHALT: [u8; 3] = [78, 78, 82];
const WHITE: [u8; 3] = [225, 225, 215];
const YELLOW: [u8; 3] = [215, 180, 50];
const HAZE: [u8; 3] = [190, 200, 210];

/// One box of an object with its colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Part {
    /// The box.
    pub shape: Box3,
    /// sRGB colour.
    pub colour: [u8; 3],
    /// Lit (unshaded), e.g. a lamp.
    pub emissive: bool,
}

/// Something to draw: its parts and the bounding box that defines its image box.
#[derive(Debug, Clone, PartialEq)]
pub struct Drawable {
    /// Parts.
    pub parts: Vec<Part>,
    /// Bounding box (the object's 3-D box).
    pub bound: Box3,
}

/// A box part at offset `(dx, dy)` in the object frame, of size `(length, width)`, between heights `(z0, z1)`.
fn part(
    pose: Pose,
    (dx, dy): (f64, f64),
    (length, width): (f64, f64),
    (z0, z1): (f64, f64),
    colour: [u8; 3],
) -> Part {
    let c = pose.apply(V2::new(dx, dy));
    Part {
        shape: Box3 {
            pose: Pose::new(c.x, c.y, pose.heading),
            length,
            width,
            z0,
            z1,
        },
        colour,
        emissive: false,
    }
}

/// The parts of an actor at box-centre pose `pose`.
pub fn actor_drawable(actor: &Actor, pose: Pose) -> Drawable {
    let (l, w, h) = (actor.length, actor.width, actor.height);
    let c = actor.colour.rgb;
    let dark = [25, 25, 28];
    let parts = match actor.class {
        ActorClass::Car => vec![
            part(
                pose,
                (l / 2.0 - 0.9, w / 2.0 - 0.2),
                (0.7, 0.3),
                (0.0, 0.62),
                dark,
            ),
            part(
                pose,
                (l / 2.0 - 0.9, -(w / 2.0 - 0.2)),
                (0.7, 0.3),
                (0.0, 0.62),
                dark,
            ),
            part(
                pose,
                (-(l / 2.0 - 0.9), w / 2.0 - 0.2),
                (0.7, 0.3),
                (0.0, 0.62),
                dark,
            ),
            part(
                pose,
                (-(l / 2.0 - 0.9), -(w / 2.0 - 0.2)),
                (0.7, 0.3),
                (0.0, 0.62),
                dark,
            ),
            part(pose, (0.0, 0.0), (l, w), (0.3, 0.62 * h), c),
            part(
                pose,
                (-0.05 * l, 0.0),
                (0.5 * l, w - 0.2),
                (0.62 * h, h),
                [55, 65, 80],
            ),
        ],
        ActorClass::Truck | ActorClass::Bus => vec![
            part(pose, (l / 2.0 - 1.2, 0.0), (0.9, w), (0.0, 0.8), dark),
            part(pose, (-(l / 2.0 - 1.5), 0.0), (0.9, w), (0.0, 0.8), dark),
            part(pose, (0.0, 0.0), (l, w), (0.45, 0.7 * h), c),
            part(
                pose,
                (0.0, 0.0),
                (l, w),
                (0.7 * h, h),
                if actor.class == ActorClass::Bus {
                    [60, 70, 85]
                } else {
                    c
                },
            ),
        ],
        ActorClass::Pedestrian => vec![
            part(pose, (0.0, 0.0), (0.25, 0.35), (0.0, 0.85), [40, 40, 60]),
            part(pose, (0.0, 0.0), (0.3, 0.5), (0.85, 1.5), [150, 60, 50]),
            part(pose, (0.0, 0.0), (0.22, 0.22), (1.5, h), [200, 160, 130]),
        ],
        ActorClass::Cyclist => vec![
            part(pose, (0.0, 0.0), (l, 0.1), (0.25, 0.9), dark),
            part(pose, (-0.1, 0.0), (0.4, 0.4), (0.9, 1.5), c),
            part(pose, (0.0, 0.0), (0.22, 0.22), (1.5, h), [200, 160, 130]),
        ],
        ActorClass::TrafficCone | ActorClass::Barrier => {
            vec![part(pose, (0.0, 0.0), (l, w), (0.0, h), c)]
        }
    };
    Drawable {
        parts,
        bound: Box3 {
            pose,
            length: l,
            width: w,
            z0: 0.0,
            z1: h,
        },
    }
}

/// Height of the bottom and top of a signal head, m.
pub(crate) const SIGNAL_HEAD_Z: (f64, f64) = (4.1, 5.1);

/// The bounding box of a signal head.
pub(crate) fn signal_head_box(post: &LightPost) -> Box3 {
    Box3 {
        pose: Pose::new(post.head.x, post.head.y, post.pose.heading),
        length: 0.35,
        width: 0.4,
        z0: SIGNAL_HEAD_Z.0,
        z1: SIGNAL_HEAD_Z.1,
    }
}

/// The parts of a traffic-light post showing `state`; the bound is the signal head.
pub(crate) fn light_drawable(post: &LightPost, state: LightState) -> Drawable {
    let grey = [110, 110, 115];
    let foot = post.pose;
    let head = signal_head_box(post);
    let arm_vec = post.head.minus(foot.pos());
    let arm_len = arm_vec.norm();
    let mid = foot.pos().plus(arm_vec.scale(0.5));
    let arm_heading = arm_vec.y.atan2(arm_vec.x);
    let mut parts = vec![
        part(
            foot,
            (0.0, 0.0),
            (0.18, 0.18),
            (0.0, SIGNAL_HEAD_Z.1 + 0.2),
            grey,
        ),
        part(
            Pose::new(mid.x, mid.y, arm_heading),
            (0.0, 0.0),
            (arm_len, 0.12),
            (SIGNAL_HEAD_Z.1 + 0.05, SIGNAL_HEAD_Z.1 + 0.18),
            grey,
        ),
        Part {
            shape: head,
            colour: [20, 20, 22],
            emissive: false,
        },
    ];
    for (k, lamp) in [LightState::Red, LightState::Yellow, LightState::Green]
        .into_iter()
        .enumerate()
    {
        let on = lamp == state;
        let colour = match (lamp, on) {
            (LightState::Red, true) => [255, 40, 30],
            (LightState::Yellow, true) => [255, 200, 30],
            (LightState::Green, true) => [40, 255, 110],
            _ => [45, 45, 45],
        };
        let z = SIGNAL_HEAD_Z.1 - 0.2 - 0.3 * k as f64;
        let mut p = part(
            head.pose,
            (0.2, 0.0),
            (0.06, 0.24),
            (z - 0.12, z + 0.12),
            colour,
        );
        p.emissive = on;
        parts.push(p);
    }
    Drawable { parts, bound: head }
}

/// The ground texture around the ego: an image in the ego frame (column = forward, row = left to right).
fn ground_texture(map: &RoadMap, ego: Pose) -> RgbImage {
    let cols = ((TEX_BACK + TEX_AHEAD) / CELL) as u32;
    let rows = (2.0 * TEX_HALF / CELL) as u32;
    let mut tex = RgbImage::from_pixel(cols, rows, Rgb(GRASS));
    let to_px = |p: V2| {
        let r = ego.relative(Pose::new(p.x, p.y, 0.0));
        ((r.x + TEX_BACK) / CELL, (TEX_HALF - r.y) / CELL)
    };
    let ring = |pts: &[V2]| pts.iter().map(|&p| to_px(p)).collect::<Vec<_>>();
    for sw in &map.sidewalks {
        fill_polygon(&mut tex, &ring(sw), SIDEWALK);
    }
    for area in &map.areas {
        fill_polygon(&mut tex, &ring(&area.polygon), ASPHALT);
    }
    for cw in &map.crosswalks {
        let along = cw.b.minus(cw.a);
        let len = along.norm();
        let dir = along.scale(1.0 / len.max(1e-9));
        let across = dir.perp().scale(cw.width / 2.0);
        let mut d = 0.4;
        while d + 0.5 < len {
            let p0 = cw.a.plus(dir.scale(d));
            let p1 = cw.a.plus(dir.scale(d + 0.5));
            fill_polygon(
                &mut tex,
                &ring(&[
                    p0.plus(across),
                    p1.plus(across),
                    p1.minus(across),
                    p0.minus(across),
                ]),
                WHITE,
            );
            d += 1.1;
        }
    }
    for arm in &map.arms {
        if let Some((a, b)) = arm.stop_line {
            draw_polyline(&mut tex, &ring(&[a, b]), 0.4 / CELL, WHITE);
        }
    }
    for m in &map.markings {
        let colour = if m.style == MarkingStyle::SolidYellow {
            YELLOW
        } else {
            WHITE
        };
        let width = 0.15 / CELL;
        if m.style == MarkingStyle::DashedWhite {
            let mut s = 0.0;
            let mut seg: Vec<V2> = Vec::new();
            for w in m.line.windows(2) {
                if s % 12.0 < 3.0 {
                    if seg.is_empty() {
                        seg.push(w[0]);
                    }
                    seg.push(w[1]);
                } else if !seg.is_empty() {
                    draw_polyline(&mut tex, &ring(&seg), width, colour);
                    seg.clear();
                }
                s += w[0].dist(w[1]);
            }
            draw_polyline(&mut tex, &ring(&seg), width, colour);
        } else {
            draw_polyline(&mut tex, &ring(&m.line), width, colour);
        }
    }
    tex
}

fn mix(a: [u8; 3], b: [u8; 3], f: f64) -> [u8; 3] {
    let m = |x: u8, y: u8| {
        (x as f64 * (1.0 - f) + y as f64 * f)
            .round()
            .clamp(0.0, 255.0) as u8
    };
    [m(a[0], b[0]), m(a[1], b[1]), m(a[2], b[2])]
}

/// A rendered frame: the image and, per drawable, how many pixels it owns.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// The RGB image.
    pub image: RgbImage,
    /// Visible pixel count per drawable, in the order given.
    pub visible_pixels: Vec<usize>,
}

/// Renders `drawables` over the map as seen by `camera`.
pub fn render(map: &RoadMap, camera: &Camera, drawables: &[Drawable]) -> Rendered {
    let (w, h) = (camera.width, camera.height);
    let mut img = RgbImage::new(w, h);
    let (_, cy) = camera.principal();
    let tex = ground_texture(map, camera.ego);
    let (tw, th) = (tex.width() as f64, tex.height() as f64);
    for v in 0..h {
        let vc = v as f64 + 0.5;
        for u in 0..w {
            let uc = u as f64 + 0.5;
            let colour = match camera.ground_point(uc, vc) {
                Some(g) => {
                    let r = camera.ego.relative(Pose::new(g.x, g.y, 0.0));
                    let (col, row) = ((r.x + TEX_BACK) / CELL, (TEX_HALF - r.y) / CELL);
                    let base = if col >= 0.0 && row >= 0.0 && col < tw && row < th {
                        tex.get_pixel(col as u32, row as u32).0
                    } else {
                        GRASS
                    };
                    let dist = r.x - MOUNT_X;
                    mix(base, HAZE, 1.0 - (-dist / 220.0).exp())
                }
                None => {
                    let f = ((cy - vc) / cy).clamp(0.0, 1.0);
                    mix(HAZE, [110, 150, 205], f.sqrt())
                }
            };
            img.put_pixel(u, v, Rgb(colour));
        }
    }
    let cam_pos = camera.ego.apply(V2::new(MOUNT_X, 0.0));
    let depth = |b: &Box3| b.pose.pos().dist(cam_pos);
    let mut order: Vec<usize> = (0..drawables.len()).collect();
    order.sort_by(|&a, &b| depth(&drawables[b].bound).total_cmp(&depth(&drawables[a].bound)));
    let mut owner: Vec<u32> = vec![u32::MAX; (w * h) as usize];
    let sun = {
        let (x, y, z) = (0.35f64, 0.55f64, 0.75f64);
        let n = (x * x + y * y + z * z).sqrt();
        (x / n, y / n, z / n)
    };
    for &di in &order {
        let d = &drawables[di];
        let mut parts: Vec<&Part> = d.parts.iter().collect();
        parts.sort_by(|a, b| depth(&b.shape).total_cmp(&depth(&a.shape)));
        for p in parts {
            let corners = p.shape.corners();
            let hd = V2::from_angle(p.shape.pose.heading);
            let left = hd.perp();
            // (corner indices, outward normal)
            let faces: [([usize; 4], (f64, f64, f64)); 5] = [
                ([0, 3, 7, 4], (hd.x, hd.y, 0.0)),
                ([1, 5, 6, 2], (-hd.x, -hd.y, 0.0)),
                ([0, 4, 5, 1], (left.x, left.y, 0.0)),
                ([3, 2, 6, 7], (-left.x, -left.y, 0.0)),
                ([4, 7, 6, 5], (0.0, 0.0, 1.0)),
            ];
            for (idx, n) in faces {
                let fc = idx.iter().fold((0.0, 0.0, 0.0), |acc, &i| {
                    (
                        acc.0 + corners[i].0 / 4.0,
                        acc.1 + corners[i].1 / 4.0,
                        acc.2 + corners[i].2 / 4.0,
                    )
                });
                let view = (fc.0 - cam_pos.x, fc.1 - cam_pos.y, fc.2 - MOUNT_HEIGHT);
                if n.0 * view.0 + n.1 * view.1 + n.2 * view.2 >= 0.0 {
                    continue;
                }
                let shade = if p.emissive {
                    1.0
                } else {
                    0.45 + 0.55 * (n.0 * sun.0 + n.1 * sun.1 + n.2 * sun.2).max(0.0)
                };
                let colour = [
                    (p.colour[0] as f64 * shade).min(255.0) as u8,
                    (p.colour[1] as f64 * shade).min(255.0) as u8,
                    (p.colour[2] as f64 * shade).min(255.0) as u8,
                ];
                let poly = clip_near(&idx.map(|i| camera.to_camera(corners[i])));
                if poly.len() < 3 {
                    continue;
                }
                let px: Vec<(f64, f64)> = poly.iter().map(|&c| camera.project(c)).collect();
                fill_polygon_owned(&mut img, &mut owner, &px, colour, di as u32);
            }
        }
    }
    let mut visible_pixels = vec![0; drawables.len()];
    for &o in &owner {
        if let Some(c) = visible_pixels.get_mut(o as usize) {
            *c += 1;
        }
    }
    Rendered {
        image: img,
        visible_pixels,
    }
}

/// Fills a polygon and records its owner per pixel.
fn fill_polygon_owned(
    img: &mut RgbImage,
    owner: &mut [u32],
    pts: &[(f64, f64)],
    colour: [u8; 3],
    id: u32,
) {
    let w = img.width();
    let (x0, x1) = pts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.0), b.max(p.0))
        });
    let (y0, y1) = pts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
    let (c0, r0) = ((x0.floor().max(0.0)) as u32, (y0.floor().max(0.0)) as u32);
    let (c1, r1) = (
        (x1.ceil().min(w as f64)) as u32,
        (y1.ceil().min(img.height() as f64)) as u32,
    );
    if c1 <= c0 || r1 <= r0 {
        return;
    }
    let mut local = RgbImage::new(c1 - c0, r1 - r0);
    let shifted: Vec<(f64, f64)> = pts
        .iter()
        .map(|p| (p.0 - c0 as f64, p.1 - r0 as f64))
        .collect();
    fill_polygon(&mut local, &shifted, [255, 255, 255]);
    for (x, y, p) in local.enumerate_pixels() {
        if p.0[0] == 255 {
            let (gx, gy) = (x + c0, y + r0);
            img.put_pixel(gx, gy, Rgb(colour));
            owner[(gy * w + gx) as usize] = id;
        }
    }
}

/// Sutherland–Hodgman clipping of a polygon to `z ≥ NEAR`.
fn clip_near(poly: &[Cam3]) -> Vec<Cam3> {
    let mut out = Vec::with_capacity(poly.len() + 2);
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let (ia, ib) = (a.z >= NEAR, b.z >= NEAR);
        if ia {
            out.push(a);
        }
        if ia != ib {
            let t = (NEAR - a.z) / (b.z - a.z);
            out.push(Cam3 {
                x: a.x + t * (b.x - a.x),
                y: a.y + t * (b.y - a.y),
                z: NEAR,
            });
        }
    }
    out
}

/// The drawables of a scene at simulation sample `index`: actors (in order) then light posts.
pub fn scene_drawables(
    map: &RoadMap,
    plan: &SignalPlan,
    actors: &[Actor],
    poses: &[Pose],
    t: f64,
) -> Vec<Drawable> {
    let mut out: Vec<Drawable> = actors
        .iter()
        .zip(poses)
        .map(|(a, &p)| actor_drawable(a, p))
        .collect();
    out.extend(
        map.lights
            .iter()
            .map(|l| light_drawable(l, plan.state(l.group, t))),
    );
    out
}
