//! Road maps: straight roads, curves and four-way intersections with lane connectors.
//!
//! What it is: the static world of one scene in the scene frame (x east, y north, metres):
//! lanes and lane connectors as [`Path`]s with widths, roadblocks and the intersection as
//! polygons (nuPlan's layers, so they export to `../shared/spec/pdm-scene-format.md`), lane
//! markings, stop lines, crosswalks and traffic-light posts. Traffic drives on the right;
//! a road's *forward* lanes lie right of its reference line (the centre divider).
//! What it is not: a general map format (no nuPlan GPKG reader here) or a router: routes
//! are chosen by the scenario builder from the connectors listed here.

use crate::geometry::{Path, Pose, V2};
use crate::lights::LightGroup;
use serde::{Deserialize, Serialize};

/// Lane width, metres.
pub(crate) const LANE_WIDTH: f64 = 3.5;
/// Length of every road arm, metres.
pub(crate) const ARM_LENGTH: f64 = 160.0;
/// Width of a sidewalk, metres.
pub(crate) const SIDEWALK_WIDTH: f64 = 3.5;
/// Width of a crosswalk band, metres.
pub(crate) const CROSSWALK_WIDTH: f64 = 3.0;

/// Lane or lane connector (nuPlan layers LANE / LANE_CONNECTOR).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LaneKind {
    /// A lane of a road.
    Lane,
    /// A connector through an intersection.
    Connector,
}

/// One lane or connector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Lane {
    /// Map id, e.g. `lane_w_in_0`.
    pub id: String,
    /// Lane or connector.
    pub kind: LaneKind,
    /// Centre line in the direction of travel.
    pub path: Path,
    /// Width, metres.
    pub width: f64,
    /// Roadblock (or roadblock connector) it belongs to.
    pub roadblock: String,
    /// Speed limit, m/s.
    pub speed_limit: f64,
    /// The light group that controls a connector (none for lanes and uncontrolled connectors).
    pub light: Option<LightGroup>,
}

impl Lane {
    /// The lane polygon (exterior ring): left edge forward, right edge back.
    pub fn polygon(&self) -> Vec<V2> {
        let mut ring = self.path.offset(self.width / 2.0);
        let mut right = self.path.offset(-self.width / 2.0);
        right.reverse();
        ring.extend(right);
        ring
    }
}

/// A drivable polygon (nuPlan ROADBLOCK or INTERSECTION).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Area {
    /// Map id.
    pub id: String,
    /// Whether this is the intersection (else a roadblock).
    pub intersection: bool,
    /// Exterior ring.
    pub polygon: Vec<V2>,
}

/// Style of a painted line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MarkingStyle {
    /// Solid white (road edge).
    SolidWhite,
    /// Dashed white (between lanes of one direction): 3 m paint, 9 m gap.
    DashedWhite,
    /// Solid yellow (centre divider).
    SolidYellow,
}

/// A painted line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Marking {
    /// Style.
    pub style: MarkingStyle,
    /// The line.
    pub line: Vec<V2>,
}

/// A traffic-light post at an intersection arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LightPost {
    /// Id (used in descriptions and the PDM red lights).
    pub id: String,
    /// Foot of the post; the heading faces the traffic it controls.
    pub pose: Pose,
    /// Where the signal head hangs (over the middle of the incoming lanes), scene frame.
    pub head: V2,
    /// Phase group.
    pub group: LightGroup,
    /// The arm whose incoming lanes it controls.
    pub arm: usize,
}

/// A crosswalk: a band across an arm; pedestrians walk from `a` to `b` or back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Crosswalk {
    /// One kerb end of the centre line.
    pub a: V2,
    /// The other kerb end.
    pub b: V2,
    /// Band width, metres.
    pub width: f64,
    /// The vehicle group whose green lets pedestrians walk here (the parallel group).
    pub walk_with: LightGroup,
}

/// One arm of an intersection (or the single road of a straight / curve scene).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Arm {
    /// Incoming lane ids, leftmost first.
    pub incoming: Vec<String>,
    /// Outgoing lane ids, leftmost (nearest the divider) first.
    pub outgoing: Vec<String>,
    /// Stop line across the incoming lanes (none for open roads).
    pub stop_line: Option<(V2, V2)>,
}

/// The static map of one scene.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RoadMap {
    /// Lanes and connectors.
    pub lanes: Vec<Lane>,
    /// Roadblocks and the intersection.
    pub areas: Vec<Area>,
    /// Painted lines.
    pub markings: Vec<Marking>,
    /// Crosswalks.
    pub crosswalks: Vec<Crosswalk>,
    /// Traffic-light posts.
    pub lights: Vec<LightPost>,
    /// Arms (index 0 is the ego's approach).
    pub arms: Vec<Arm>,
    /// Connectors as `(from lane, connector, to lane)`.
    pub connections: Vec<(String, String, String)>,
    /// Sidewalk polygons (3.5 m bands beside each road; rendering only, not drivable).
    pub sidewalks: Vec<Vec<V2>>,
}

impl RoadMap {
    /// The lane with id `id`.
    pub fn lane(&self, id: &str) -> Option<&Lane> {
        self.lanes.iter().find(|l| l.id == id)
    }
}

/// Adds the lanes, roadblocks and markings of one road along `reference` (the divider,
/// pointing the way the forward lanes drive). Returns (forward ids, backward ids).
fn add_road(
    map: &mut RoadMap,
    name: &str,
    reference: &Path,
    n_fwd: usize,
    n_bwd: usize,
    limit: f64,
) -> (Vec<String>, Vec<String>) {
    let w = LANE_WIDTH;
    let mut fwd = Vec::new();
    let mut bwd = Vec::new();
    for i in 0..n_fwd {
        let id = format!("lane_{name}_in_{i}");
        map.lanes.push(Lane {
            id: id.clone(),
            kind: LaneKind::Lane,
            path: Path::new(&reference.offset(-(i as f64 + 0.5) * w)),
            width: w,
            roadblock: format!("rb_{name}_in"),
            speed_limit: limit,
            light: None,
        });
        fwd.push(id);
    }
    for i in 0..n_bwd {
        let id = format!("lane_{name}_out_{i}");
        let mut pts = reference.offset((i as f64 + 0.5) * w);
        pts.reverse();
        map.lanes.push(Lane {
            id: id.clone(),
            kind: LaneKind::Lane,
            path: Path::new(&pts),
            width: w,
            roadblock: format!("rb_{name}_out"),
            speed_limit: limit,
            light: None,
        });
        bwd.push(id);
    }
    let band = |a: f64, b: f64| {
        let mut ring = reference.offset(a);
        let mut other = reference.offset(b);
        other.reverse();
        ring.extend(other);
        ring
    };
    if n_fwd > 0 {
        map.areas.push(Area {
            id: format!("rb_{name}_in"),
            intersection: false,
            polygon: band(0.0, -(n_fwd as f64) * w),
        });
    }
    if n_bwd > 0 {
        map.areas.push(Area {
            id: format!("rb_{name}_out"),
            intersection: false,
            polygon: band(n_bwd as f64 * w, 0.0),
        });
    }
    let edge_r = -(n_fwd as f64) * w;
    let edge_l = n_bwd as f64 * w;
    map.sidewalks.push(band(edge_l + SIDEWALK_WIDTH, edge_l));
    map.sidewalks.push(band(edge_r, edge_r - SIDEWALK_WIDTH));
    let style_divider = if n_bwd > 0 && n_fwd > 0 {
        MarkingStyle::SolidYellow
    } else {
        MarkingStyle::SolidWhite
    };
    map.markings.push(Marking {
        style: style_divider,
        line: reference.offset(0.0),
    });
    for i in 1..n_fwd {
        map.markings.push(Marking {
            style: MarkingStyle::DashedWhite,
            line: reference.offset(-(i as f64) * w),
        });
    }
    for i in 1..n_bwd {
        map.markings.push(Marking {
            style: MarkingStyle::DashedWhite,
            line: reference.offset(i as f64 * w),
        });
    }
    map.markings.push(Marking {
        style: MarkingStyle::SolidWhite,
        line: reference.offset(-(n_fwd as f64) * w),
    });
    map.markings.push(Marking {
        style: MarkingStyle::SolidWhite,
        line: reference.offset(n_bwd as f64 * w),
    });
    (fwd, bwd)
}

/// A road through the scene: straight, or bending by `angle` (rad, left positive) on an arc
/// of `radius` starting `curve_start` metres ahead of the origin. The ego's lane (forward
/// lane `ego_lane`, 0 = leftmost) runs along y = 0 before the bend.
pub(crate) fn open_road(
    n_fwd: usize,
    n_bwd: usize,
    ego_lane: usize,
    curve_start: f64,
    radius: f64,
    angle: f64,
    limit: f64,
) -> RoadMap {
    let y0 = (ego_lane as f64 + 0.5) * LANE_WIDTH;
    let mut pts = vec![V2::new(-ARM_LENGTH, y0), V2::new(curve_start, y0)];
    if angle.abs() > 1e-6 {
        // The divider's arc: radius seen from the divider, bending about a centre left (angle > 0) or right.
        let side = angle.signum();
        let r_div = radius - side * y0;
        let steps = (angle.abs() * r_div / 1.0).ceil().max(4.0) as usize;
        for k in 1..=steps {
            let a = angle * k as f64 / steps as f64;
            pts.push(V2::new(
                curve_start + r_div * a.abs().sin(),
                y0 + side * r_div * (1.0 - a.cos()),
            ));
        }
        let end = *pts.last().unwrap_or(&V2::default());
        pts.push(end.plus(V2::from_angle(angle).scale(ARM_LENGTH)));
    } else {
        pts.push(V2::new(curve_start + ARM_LENGTH, y0));
    }
    let reference = Path::new(&pts);
    let mut map = RoadMap::default();
    let (incoming, outgoing) = add_road(&mut map, "main", &reference, n_fwd, n_bwd, limit);
    map.arms.push(Arm {
        incoming,
        outgoing,
        stop_line: None,
    });
    map
}

/// Lane counts and limit of one intersection arm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArmSpec {
    /// Incoming lanes.
    pub n_in: usize,
    /// Outgoing lanes.
    pub n_out: usize,
    /// Speed limit, m/s.
    pub limit: f64,
}

/// A four-way signalised intersection centred `distance` metres ahead of the origin on the
/// x axis. Arms in order W (ego approach), N, E, S; `ego_road` sets W and E, `cross_road` N and S.
/// The ego's approach lane `ego_lane` (0 = leftmost) runs along y = 0.
pub fn intersection(
    distance: f64,
    ego_road: ArmSpec,
    cross_road: ArmSpec,
    ego_lane: usize,
) -> RoadMap {
    let w = LANE_WIDTH;
    let y_shift = -(ego_lane as f64 + 0.5) * w; // the W divider is at y = −y_shift
    let c = V2::new(distance, -y_shift);
    let max_lanes = |a: &ArmSpec| a.n_in.max(a.n_out) as f64 * w;
    let h_x = max_lanes(&cross_road) + 1.5; // half-size along x (the crossing road's half width)
    let h_y = max_lanes(&ego_road) + 1.5;
    // (outward direction, half-size, spec, group)
    let arms = [
        (std::f64::consts::PI, h_x, ego_road, LightGroup::A, "w"),
        (
            std::f64::consts::FRAC_PI_2,
            h_y,
            cross_road,
            LightGroup::B,
            "n",
        ),
        (0.0, h_x, ego_road, LightGroup::A, "e"),
        (
            -std::f64::consts::FRAC_PI_2,
            h_y,
            cross_road,
            LightGroup::B,
            "s",
        ),
    ];
    let mut map = RoadMap::default();
    for (phi, h, spec, group, name) in arms {
        let u = V2::from_angle(phi);
        let reference = Path::new(&[c.plus(u.scale(h + ARM_LENGTH)), c.plus(u.scale(h))]);
        let (incoming, outgoing) = add_road(
            &mut map, name, &reference, spec.n_in, spec.n_out, spec.limit,
        );
        // Incoming travel direction d = −u; its right normal r.
        let d = u.scale(-1.0);
        let r = V2::new(d.y, -d.x);
        let stop = (
            c.plus(u.scale(h + CROSSWALK_WIDTH + 1.0)),
            c.plus(u.scale(h + CROSSWALK_WIDTH + 1.0))
                .plus(r.scale(spec.n_in as f64 * w)),
        );
        map.crosswalks.push(Crosswalk {
            a: c.plus(u.scale(h + 0.5 + CROSSWALK_WIDTH / 2.0))
                .plus(r.scale(spec.n_in as f64 * w + 1.0)),
            b: c.plus(u.scale(h + 0.5 + CROSSWALK_WIDTH / 2.0))
                .minus(r.scale(spec.n_out as f64 * w + 1.0)),
            width: CROSSWALK_WIDTH,
            walk_with: match group {
                LightGroup::A => LightGroup::B,
                LightGroup::B => LightGroup::A,
            },
        });
        let post = c
            .plus(u.scale(h + 0.5))
            .plus(r.scale(spec.n_in as f64 * w + 1.2));
        map.lights.push(LightPost {
            id: format!("light_{name}"),
            pose: Pose::new(post.x, post.y, d.y.atan2(d.x) + std::f64::consts::PI),
            head: c
                .plus(u.scale(h + 0.5))
                .plus(r.scale(spec.n_in as f64 * w / 2.0)),
            group,
            arm: map.arms.len(),
        });
        map.arms.push(Arm {
            incoming,
            outgoing,
            stop_line: Some(stop),
        });
    }
    map.areas.push(Area {
        id: "intersection_0".into(),
        intersection: true,
        polygon: vec![
            V2::new(c.x - h_x - 0.05, c.y - h_y - 0.05),
            V2::new(c.x + h_x + 0.05, c.y - h_y - 0.05),
            V2::new(c.x + h_x + 0.05, c.y + h_y + 0.05),
            V2::new(c.x - h_x - 0.05, c.y + h_y + 0.05),
        ],
    });
    // Connectors: straight (lane i → lane i of the opposite arm), left (leftmost → leftmost
    // of the arm to the left), right (rightmost → rightmost of the arm to the right).
    let names = ["w", "n", "e", "s"];
    for a in 0..4 {
        let arm = map.arms[a].clone();
        let group = arms[a].3;
        let limit = arms[a].2.limit;
        let mut add = |from: &str, to_arm: usize, to: &str, turn: &str| {
            let (Some(l_in), Some(l_out)) = (map.lane(from), map.lane(to)) else {
                return;
            };
            let (p0, p2) = (*l_in.path.points.last().unwrap_or(&c), l_out.path.points[0]);
            let d0 = V2::from_angle(l_in.path.heading_at(l_in.path.length()));
            let d2 = V2::from_angle(l_out.path.heading_at(0.0));
            let denom = d0.cross(d2);
            let pts: Vec<V2> = if denom.abs() < 1e-6 {
                vec![p0, p2]
            } else {
                let t = p2.minus(p0).cross(d2) / denom;
                let p1 = p0.plus(d0.scale(t));
                (0..=40)
                    .map(|k| {
                        let s = k as f64 / 40.0;
                        p0.scale((1.0 - s) * (1.0 - s))
                            .plus(p1.scale(2.0 * s * (1.0 - s)))
                            .plus(p2.scale(s * s))
                    })
                    .collect()
            };
            let id = format!(
                "conn_{}_{}_{}_{}",
                names[a],
                turn,
                from.rsplit('_').next().unwrap_or("0"),
                names[to_arm]
            );
            map.lanes.push(Lane {
                id: id.clone(),
                kind: LaneKind::Connector,
                path: Path::new(&pts),
                width: LANE_WIDTH,
                roadblock: format!("rbc_{}_{}", names[a], names[to_arm]),
                speed_limit: limit,
                light: Some(group),
            });
            map.connections.push((from.to_string(), id, to.to_string()));
        };
        let opposite = (a + 2) % 4;
        let left = (a + 1) % 4; // W→N is a left turn for traffic heading east
        let right = (a + 3) % 4;
        let opp_out = arms[opposite].2.n_out;
        for (i, from) in arm.incoming.iter().enumerate() {
            if i < opp_out {
                add(
                    from,
                    opposite,
                    &format!("lane_{}_out_{i}", names[opposite]),
                    "straight",
                );
            }
        }
        if let Some(first) = arm.incoming.first() {
            add(first, left, &format!("lane_{}_out_0", names[left]), "left");
        }
        if let Some(last) = arm.incoming.last() {
            let n_out = arms[right].2.n_out;
            if n_out > 0 {
                add(
                    last,
                    right,
                    &format!("lane_{}_out_{}", names[right], n_out - 1),
                    "right",
                );
            }
        }
    }
    map
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ego_lane_runs_along_x_axis() {
        let m = open_road(2, 1, 1, 30.0, 80.0, 0.8, 12.0);
        let lane = m.lane("lane_main_in_1").expect("ego lane");
        let (s, lat) = lane.path.project(V2::new(0.0, 0.0));
        assert!(
            lat.abs() < 1e-6 && (s - ARM_LENGTH).abs() < 0.6,
            "{s} {lat}"
        );
        // After the bend the lane heads along the bend angle.
        let h = lane.path.heading_at(lane.path.length() - 1.0);
        assert!((h - 0.8).abs() < 1e-3, "{h}");
    }

    #[test]
    fn intersection_connectors_join_lanes() {
        let spec = ArmSpec {
            n_in: 2,
            n_out: 2,
            limit: 12.0,
        };
        let m = intersection(
            40.0,
            spec,
            ArmSpec {
                n_in: 1,
                n_out: 1,
                limit: 10.0,
            },
            0,
        );
        assert_eq!(m.arms.len(), 4);
        for (from, conn, to) in &m.connections {
            let (a, c, b) = (
                m.lane(from).expect("from"),
                m.lane(conn).expect("conn"),
                m.lane(to).expect("to"),
            );
            let end = *a.path.points.last().expect("points");
            assert!(end.dist(c.path.points[0]) < 1e-6, "{conn}");
            assert!(
                c.path.points.last().expect("points").dist(b.path.points[0]) < 1e-6,
                "{conn}"
            );
        }
        // Ego approach W lane 0 along y = 0, ending at the intersection box.
        let w0 = m.lane("lane_w_in_0").expect("lane");
        assert!(w0.path.points.iter().all(|p| p.y.abs() < 1e-9));
        assert!(m
            .connections
            .iter()
            .any(|(f, c, _)| f == "lane_w_in_0" && c.contains("_left_")));
        assert!(m
            .connections
            .iter()
            .any(|(f, c, _)| f == "lane_w_in_1" && c.contains("_right_")));
    }
}
