//! Per-scene structures built once and shared by every proposal scored on the scene.
//!
//! What it is: the scorer's view of one [`Scene`] — map polygons with their layers and a uniform
//! grid index for point queries, the centreline polyline, per-frame object boxes (corners,
//! bounding box, area centroid), the first-seen attributes of every track (NAVSIM
//! `unique_objects`), the red-light polygons per frame, the v2 log-replay removal set, and the
//! interpolated history used by HC.
//! What it is not: the metric logic (see [`crate::metrics`]).
//! Reference: `../shared/spec/navsim-pdm.md` §4.1 (observation, log replay), §2.1 (map layers).
//!
//! **Quirk (log replay, v2):** every track whose t0 box intersects the ego's t0 box is removed from
//! *every* frame (`LogReplayTrafficAgents.simulate_environment`); v1 keeps them.
//! **Quirk (first sighting):** NC and TTC read a track's type and velocity from its first
//! appearance, whatever it does later.

use crate::geometry::{ray_crossing, ring_centroid, Aabb, Point2, Polygon, Polyline};
use crate::interpolate::history_states;
use crate::scene::{FieldError, MapLayer, ObjectType, Scene};
use crate::simulate::State;
use crate::vehicle::{box_corners, EgoBox};
use std::collections::{HashMap, HashSet};

/// The token prefix of red-light polygons in NAVSIM's occupancy maps.
pub(crate) const RED_LIGHT_TOKEN: &str = "red_light";

/// A map polygon with its role flags.
#[derive(Debug, Clone)]
pub struct MapEntry {
    /// The polygon (global frame).
    pub polygon: Polygon,
    /// Its layer.
    pub layer: MapLayer,
    /// Lane or lane connector whose token is on the route.
    pub on_route_lane: bool,
}

/// A polygon listed in a grid cell: its index and whether the whole (closed) cell lies strictly
/// inside it, so that any point of the cell is inside without an exact test; for a *boundary*
/// entry, what the exact test of a point in the cell needs of the polygon's edges.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellEntry {
    /// Index into [`MapIndex::entries`].
    pub polygon: u32,
    /// The closed cell lies in the polygon's interior (no boundary crosses or touches it).
    pub inside: bool,
    /// Boundary entry: the parity of the crossings of the edges wholly right of the cell whose
    /// breakpoints (y extremes) lie below it.
    right_parity: bool,
    /// Boundary entry: its near edges are `near_edges[near .. near + n_near]`.
    near: u32,
    n_near: u32,
    /// Boundary entry: the breakpoints of the right edges within the cell's rows are
    /// `breaks[brk .. brk + n_brk]`, ascending.
    brk: u32,
    n_brk: u32,
}

/// Map polygons with a uniform grid for point queries. Each cell lists the polygons that overlap
/// it: *inside* when no polygon edge touches the closed cell and its centre is interior (then
/// every point of the cell is strictly inside), *boundary* when an edge may touch it (an exact
/// test decides); polygons that miss the cell are not listed.
///
/// The exact test of a boundary entry is GEOS's ray crossing (towards +x) on fewer edges, with the
/// same answer: an edge whose closed y-range misses the cell's rows, or that lies wholly left of
/// the cell, neither touches nor crosses the ray of a point in the cell (see
/// [`crate::geometry::ray_crossing`]); the *near* edges (those overlapping the cell's columns and
/// rows) are tested as GEOS does; an edge wholly right of the cell crosses the ray exactly when
/// `lo ≤ y < hi` for its y-range `[lo, hi)` (its orientation against a point at least the margin
/// to its left is far above GEOS's error filter, so it is never in doubt), so the parity of
/// those crossings is the parity of the breakpoints `lo`, `hi` at or below `y`, counted from a
/// sorted list.
#[derive(Debug, Clone)]
pub struct MapIndex {
    entries: Vec<MapEntry>,
    origin: Point2,
    cell: f64,
    nx: usize,
    ny: usize,
    /// Cell `c` lists `entries_flat[offsets[c] .. offsets[c + 1]]` (compressed rows).
    offsets: Vec<u32>,
    entries_flat: Vec<CellEntry>,
    /// Near edges `(a, b)` of the boundary entries.
    near_edges: Vec<[Point2; 2]>,
    /// Breakpoints of the boundary entries' right edges.
    breaks: Vec<f64>,
}

impl MapIndex {
    fn new(entries: Vec<MapEntry>) -> Self {
        let mut all = Aabb {
            min_x: 0.0,
            min_y: 0.0,
            max_x: 0.0,
            max_y: 0.0,
        };
        if let Some(first) = entries.first() {
            all = *first.polygon.bbox();
        }
        for e in &entries {
            let b = e.polygon.bbox();
            all.min_x = all.min_x.min(b.min_x);
            all.min_y = all.min_y.min(b.min_y);
            all.max_x = all.max_x.max(b.max_x);
            all.max_y = all.max_y.max(b.max_y);
        }
        let extent = (all.max_x - all.min_x).max(all.max_y - all.min_y);
        let cell = (extent / 256.0).max(4.0);
        let nx = (((all.max_x - all.min_x) / cell).floor() as usize)
            .saturating_add(1)
            .min(1024);
        let ny = (((all.max_y - all.min_y) / cell).floor() as usize)
            .saturating_add(1)
            .min(1024);
        // A cell size that covers the extent even when the cell count was capped.
        let cell = cell
            .max((all.max_x - all.min_x) / nx as f64)
            .max((all.max_y - all.min_y) / ny as f64);
        let origin = Point2::new(all.min_x, all.min_y);
        let mut index = Self {
            entries: Vec::new(),
            origin,
            cell,
            nx,
            ny,
            offsets: Vec::new(),
            entries_flat: Vec::new(),
            near_edges: Vec::new(),
            breaks: Vec::new(),
        };
        // Cells are widened by this margin when the edges of an exact test are chosen: more than
        // the rounding of a point's cell and of the cell bounds.
        let edge_margin =
            1e-9 * cell.max(extent) + 1e-12 * (origin.x.abs() + origin.y.abs() + extent);
        // (cell, entry) in polygon order; a stable counting sort by cell builds the rows below.
        let mut listed: Vec<(u32, CellEntry)> = Vec::with_capacity(2 * nx * ny);
        index.near_edges.reserve(4 * nx * ny);
        index.breaks.reserve(nx * ny);
        let mut boundary = vec![false; nx * ny];
        for (i, e) in entries.iter().enumerate() {
            let ring = e.polygon.ring();
            let b = e.polygon.bbox();
            let (x0, x1) = (index.col(b.min_x), index.col(b.max_x));
            let (y0, y1) = (index.row(b.min_y), index.row(b.max_y));
            for cy in y0..=y1 {
                for cx in x0..=x1 {
                    boundary[cy * nx + cx] = false;
                }
            }
            // Mark every cell an edge may touch, with a margin against rounding.
            let margin = 1e-9 * cell.max(extent);
            let mut p = ring[ring.len() - 1];
            for &q in ring {
                index.mark_segment(p, q, margin, &mut boundary);
                p = q;
            }
            let mut row_edges: Vec<[Point2; 2]> = Vec::new();
            for cy in y0..=y1 {
                // The edges whose closed y-range meets this row (with the margin): the only ones
                // an exact test in the row needs (see `boundary_entry`).
                let ya = origin.y + cy as f64 * cell - edge_margin;
                let yb = origin.y + (cy + 1) as f64 * cell + edge_margin;
                row_edges.clear();
                let mut a = ring[ring.len() - 1];
                for &b in ring {
                    if !(a.y.max(b.y) < ya || a.y.min(b.y) > yb) {
                        row_edges.push([a, b]);
                    }
                    a = b;
                }
                // Adjacent unmarked cells share a closed edge that no polygon edge touches, so a
                // run of unmarked cells is all inside or all outside: test one centre per run.
                let mut run_inside: Option<bool> = None;
                for cx in x0..=x1 {
                    let id = cy * nx + cx;
                    if boundary[id] {
                        run_inside = None;
                        let entry = index.boundary_entry(
                            i as u32,
                            ring.len() >= 3,
                            &row_edges,
                            cx,
                            cy,
                            edge_margin,
                        );
                        listed.push((id as u32, entry));
                        continue;
                    }
                    let inside = *run_inside.get_or_insert_with(|| {
                        let centre = Point2::new(
                            origin.x + (cx as f64 + 0.5) * cell,
                            origin.y + (cy as f64 + 0.5) * cell,
                        );
                        crate::geometry::locate_in_ring(centre, ring)
                            == crate::geometry::Location::Interior
                    });
                    if inside {
                        listed.push((
                            id as u32,
                            CellEntry {
                                polygon: i as u32,
                                inside: true,
                                right_parity: false,
                                near: 0,
                                n_near: 0,
                                brk: 0,
                                n_brk: 0,
                            },
                        ));
                    }
                }
            }
        }
        let mut offsets = vec![0u32; nx * ny + 1];
        for &(c, _) in &listed {
            offsets[c as usize + 1] += 1;
        }
        for c in 0..nx * ny {
            offsets[c + 1] += offsets[c];
        }
        let mut fill = offsets.clone();
        let mut flat = vec![
            listed.first().map_or(
                CellEntry {
                    polygon: 0,
                    inside: false,
                    right_parity: false,
                    near: 0,
                    n_near: 0,
                    brk: 0,
                    n_brk: 0,
                },
                |l| l.1,
            );
            listed.len()
        ];
        for (c, e) in listed {
            flat[fill[c as usize] as usize] = e;
            fill[c as usize] += 1;
        }
        index.offsets = offsets;
        index.entries_flat = flat;
        index.entries = entries;
        index
    }

    /// The boundary entry of polygon `polygon` in cell `(cx, cy)`: its near edges and the
    /// breakpoints of its right edges (see the type's doc), from `edges`, which hold every edge
    /// of the polygon's exterior ring that meets the cell's row (none count for a ring of fewer
    /// than three vertices, `valid` false, as GEOS has it).
    fn boundary_entry(
        &mut self,
        polygon: u32,
        valid: bool,
        edges: &[[Point2; 2]],
        cx: usize,
        cy: usize,
        margin: f64,
    ) -> CellEntry {
        let x0 = self.origin.x + cx as f64 * self.cell - margin;
        let x1 = self.origin.x + (cx + 1) as f64 * self.cell + margin;
        let y0 = self.origin.y + cy as f64 * self.cell - margin;
        let y1 = self.origin.y + (cy + 1) as f64 * self.cell + margin;
        let (near, brk) = (self.near_edges.len(), self.breaks.len());
        let mut right_parity = false;
        for &[a, b] in edges.iter().filter(|_| valid) {
            let (lo, hi) = (a.y.min(b.y), a.y.max(b.y));
            if hi < y0 || lo > y1 || a.x.max(b.x) < x0 {
                continue;
            }
            if a.x.min(b.x) <= x1 {
                self.near_edges.push([a, b]);
            } else if lo < hi {
                for v in [lo, hi] {
                    if v < y0 {
                        right_parity = !right_parity;
                    } else if v <= y1 {
                        self.breaks.push(v);
                    }
                }
            }
        }
        // Insertion sort: an entry has a handful of breakpoints at most.
        let breaks = &mut self.breaks[brk..];
        for k in 1..breaks.len() {
            let mut m = k;
            while m > 0 && breaks[m - 1].total_cmp(&breaks[m]).is_gt() {
                breaks.swap(m - 1, m);
                m -= 1;
            }
        }
        CellEntry {
            polygon,
            inside: false,
            right_parity,
            near: near as u32,
            n_near: (self.near_edges.len() - near) as u32,
            brk: brk as u32,
            n_brk: (self.breaks.len() - brk) as u32,
        }
    }

    // `v.max(0.0) as usize` is `floor` for the non-negative values it keeps (the cast
    // truncates), without a library call at the baseline x86-64 level.
    fn col(&self, x: f64) -> usize {
        (((x - self.origin.x) / self.cell).max(0.0) as usize).min(self.nx - 1)
    }

    fn row(&self, y: f64) -> usize {
        (((y - self.origin.y) / self.cell).max(0.0) as usize).min(self.ny - 1)
    }

    /// Marks the cells the segment `p–q` (widened by `margin`) may touch.
    fn mark_segment(&self, p: Point2, q: Point2, margin: f64, marks: &mut [bool]) {
        let (lo_x, hi_x) = (p.x.min(q.x) - margin, p.x.max(q.x) + margin);
        let (c0, c1) = (self.col(lo_x), self.col(hi_x));
        for cx in c0..=c1 {
            // The segment's y-range over this column's x-interval.
            let xa = (self.origin.x + cx as f64 * self.cell).max(lo_x);
            let xb = (self.origin.x + (cx + 1) as f64 * self.cell).min(hi_x);
            let (ya, yb) = if (q.x - p.x).abs() <= f64::EPSILON * q.x.abs().max(p.x.abs()).max(1.0)
            {
                (p.y.min(q.y), p.y.max(q.y))
            } else {
                let y_at = |x: f64| {
                    let t = ((x - p.x) / (q.x - p.x)).clamp(0.0, 1.0);
                    p.y + t * (q.y - p.y)
                };
                let (u, v) = (y_at(xa), y_at(xb));
                (u.min(v), u.max(v))
            };
            let (r0, r1) = (self.row(ya - margin), self.row(yb + margin));
            for cy in r0..=r1 {
                marks[cy * self.nx + cx] = true;
            }
        }
    }

    /// The polygons.
    pub fn entries(&self) -> &[MapEntry] {
        &self.entries
    }

    /// The polygons listed in the cell of `p` (a superset of those containing `p`).
    pub fn candidates(&self, p: Point2) -> &[CellEntry] {
        let fx = (p.x - self.origin.x) / self.cell;
        let fy = (p.y - self.origin.y) / self.cell;
        if !(fx >= 0.0 && fy >= 0.0) {
            return &[];
        }
        let (cx, cy) = (fx as usize, fy as usize);
        if cx >= self.nx || cy >= self.ny {
            return &[];
        }
        let c = cy * self.nx + cx;
        &self.entries_flat[self.offsets[c] as usize..self.offsets[c + 1] as usize]
    }

    /// Whether `p` is strictly inside polygon `c` of the list of `p`'s cell
    /// ([`MapIndex::candidates`]); the answer of the polygon's `contains_strict`.
    pub fn contains(&self, c: CellEntry, p: Point2) -> bool {
        if c.inside {
            return true;
        }
        if !self.entries[c.polygon as usize].polygon.bbox().contains(p) {
            return false;
        }
        let mut crossings = 0u32;
        let near = &self.near_edges[c.near as usize..(c.near + c.n_near) as usize];
        for &[a, b] in near {
            if ray_crossing(p, a, b, &mut crossings) {
                return false;
            }
        }
        let breaks = &self.breaks[c.brk as usize..(c.brk + c.n_brk) as usize];
        let right = breaks.iter().take_while(|&&v| v <= p.y).count() as u32;
        (crossings + right + u32::from(c.right_parity)) % 2 == 1
    }

    /// Whether `p` is strictly inside some polygon of `layer` (`PDMDrivableMap.is_in_layer`).
    pub(crate) fn in_layer(&self, p: Point2, layer: MapLayer) -> bool {
        self.candidates(p)
            .iter()
            .any(|&c| self.entries[c.polygon as usize].layer == layer && self.contains(c, p))
    }
}

/// First-seen attributes of a track (NAVSIM `unique_objects[token]`).
#[derive(Debug, Clone)]
pub struct Track {
    /// Track token.
    pub token: String,
    /// Type at first sighting.
    pub kind: ObjectType,
    /// Speed |(vx, vy)| at first sighting (m/s).
    pub first_speed: f64,
    /// The token contains `red_light` (skipped by NC and TTC).
    pub contains_red_light: bool,
    /// The token starts with `red_light` (counted by TLC).
    pub starts_red_light: bool,
    /// Removed by v2 log replay (t0 box overlaps the ego's t0 box).
    pub removed_v2: bool,
}

/// One object box in one frame.
#[derive(Debug, Clone)]
pub struct ObjectBox {
    /// Index into [`PreparedScene::tracks`].
    pub track: u32,
    /// Corners FL, RL, RR, FR (global frame).
    pub corners: [Point2; 4],
    /// Bounding box of the corners.
    pub bbox: Aabb,
    /// Area centroid of the box polygon.
    pub centroid: Point2,
}

/// A red-light polygon in one frame.
#[derive(Debug, Clone)]
pub struct RedLightArea {
    /// The lane-connector polygon.
    pub polygon: Polygon,
}

/// One observation frame.
#[derive(Debug, Clone, Default)]
pub struct PreparedFrame {
    /// Object boxes.
    pub objects: Vec<ObjectBox>,
    /// Red lights (v2 only).
    pub red_lights: Vec<RedLightArea>,
}

/// A scene ready to score any number of proposals (Send + Sync; build once per scene).
#[derive(Debug, Clone)]
pub struct PreparedScene {
    /// The scene as read.
    pub scene: Scene,
    /// Map polygons and their grid.
    pub map: MapIndex,
    /// The PDM centreline.
    pub centerline: Polyline,
    /// First-seen track attributes, indexed by [`ObjectBox::track`].
    pub tracks: Vec<Track>,
    /// Observation frames (t0 + 0.1·k s).
    pub frames: Vec<PreparedFrame>,
    /// Interpolated history states for HC (14 or 15; empty without history).
    pub history: Vec<State>,
    /// Whether the map has any intersection polygon.
    pub has_intersections: bool,
}

impl PreparedScene {
    /// Validates the scene ([`Scene::validate`]) and builds the per-scene structures.
    pub fn new(scene: Scene) -> Result<Self, FieldError> {
        scene.validate()?;
        Ok(Self::build(scene))
    }

    fn build(scene: Scene) -> Self {
        let route: HashSet<&str> = scene.route_lane_ids.iter().map(|s| s.as_str()).collect();
        let entries: Vec<MapEntry> = scene
            .map
            .iter()
            .map(|m| MapEntry {
                polygon: Polygon::new(m.polygon.clone()),
                layer: m.layer,
                on_route_lane: m.layer.is_lane() && route.contains(m.token.as_str()),
            })
            .collect();
        let has_intersections = entries.iter().any(|e| e.layer == MapLayer::Intersection);
        let map = MapIndex::new(entries);
        let centerline = Polyline::new(scene.centerline.clone());

        let ego_box = EgoBox::at(scene.ego.x, scene.ego.y, scene.ego.heading);
        let mut index: HashMap<&str, u32> = HashMap::new();
        let mut tracks: Vec<Track> = Vec::new();
        let mut frames = Vec::with_capacity(scene.frames.len());
        for (k, f) in scene.frames.iter().enumerate() {
            let mut objects = Vec::with_capacity(f.objects.len());
            for o in &f.objects {
                let corners = box_corners(o.x, o.y, o.heading, o.length / 2.0, o.width / 2.0);
                let bbox = Aabb::of(&corners);
                let id = *index.entry(o.token.as_str()).or_insert_with(|| {
                    tracks.push(Track {
                        token: o.token.clone(),
                        kind: o.kind,
                        first_speed: if o.kind.is_agent() {
                            o.vx.hypot(o.vy)
                        } else {
                            0.0
                        },
                        contains_red_light: o.token.contains(RED_LIGHT_TOKEN),
                        starts_red_light: o.token.starts_with(RED_LIGHT_TOKEN),
                        removed_v2: false,
                    });
                    (tracks.len() - 1) as u32
                });
                if k == 0
                    && crate::geometry::rings_intersect(
                        &corners,
                        &bbox,
                        &ego_box.corners,
                        &ego_box.bbox,
                    )
                {
                    tracks[id as usize].removed_v2 = true;
                }
                objects.push(ObjectBox {
                    track: id,
                    corners,
                    bbox,
                    centroid: ring_centroid(&corners),
                });
            }
            let red_lights = f
                .red_lights
                .iter()
                .map(|r| RedLightArea {
                    polygon: Polygon::new(r.polygon.clone()),
                })
                .collect();
            frames.push(PreparedFrame {
                objects,
                red_lights,
            });
        }
        let history = history_states(&scene);
        Self {
            scene,
            map,
            centerline,
            tracks,
            frames,
            history,
            has_intersections,
        }
    }

    /// Tokens of the tracks removed by the v2 log replay, in first-seen order.
    pub fn removed_t0_tracks(&self) -> Vec<&str> {
        self.tracks
            .iter()
            .filter(|t| t.removed_v2)
            .map(|t| t.token.as_str())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform draws in [0, 1) from a 64-bit LCG seeded with `seed` (Knuth's MMIX constants).
    fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn entry(points: &[(f64, f64)], layer: MapLayer) -> MapEntry {
        MapEntry {
            polygon: Polygon::new(points.iter().map(|&(x, y)| Point2::new(x, y)).collect()),
            layer,
            on_route_lane: false,
        }
    }

    #[test]
    fn grid_classification_agrees_with_exact_tests() {
        let (s, c) = 0.6f64.sin_cos();
        let rot = |x: f64, y: f64| (3e5 + x * c - y * s, 4e6 + x * s + y * c);
        let strip: Vec<(f64, f64)> = [
            (-200.0, -1.75),
            (200.0, -1.75),
            (200.0, 1.75),
            (-200.0, 1.75),
        ]
        .iter()
        .map(|&(x, y)| rot(x, y))
        .collect();
        let tri: Vec<(f64, f64)> = [(0.0, 0.0), (40.0, 5.0), (10.0, 30.0)]
            .iter()
            .map(|&(x, y)| rot(x, y))
            .collect();
        let map = MapIndex::new(vec![
            entry(&strip, MapLayer::Lane),
            entry(&tri, MapLayer::Roadblock),
        ]);
        let mut rnd = uniform(12345);
        let mut points: Vec<Point2> = (0..20000)
            .map(|_| {
                let (x, y) = rot(rnd() * 440.0 - 220.0, rnd() * 60.0 - 10.0);
                Point2::new(x, y)
            })
            .collect();
        // Vertices and edge points, which are boundary (outside) by the strict rule.
        for ring in [&strip, &tri] {
            for (i, &(x, y)) in ring.iter().enumerate() {
                let (nx, ny) = ring[(i + 1) % ring.len()];
                points.push(Point2::new(x, y));
                points.push(Point2::new((x + nx) / 2.0, (y + ny) / 2.0));
            }
        }
        let inside = check_against_exact(&map, &points);
        assert!(
            inside > 500,
            "the test exercises interior points ({inside})"
        );
    }

    /// Asserts that the index and the exact test agree on every point and polygon; returns how
    /// many (point, polygon) pairs are inside.
    fn check_against_exact(map: &MapIndex, points: &[Point2]) -> usize {
        let mut inside = 0;
        for &p in points {
            for (i, e) in map.entries().iter().enumerate() {
                let exact = e.polygon.contains_strict(p);
                let listed = map
                    .candidates(p)
                    .iter()
                    .find(|c| c.polygon as usize == i)
                    .is_some_and(|c| map.contains(*c, p));
                assert_eq!(exact, listed, "point {p:?} polygon {i}");
                inside += usize::from(exact);
            }
        }
        inside
    }

    #[test]
    fn many_edged_polygons_with_rays_through_vertices_agree_with_exact_tests() {
        // A comb of axis-parallel edges (horizontal edges and vertices on the rays of many
        // points), a zigzag band whose edges lie right of most cells of its rows, and a star.
        let mut comb = vec![(0.0, 0.0), (120.0, 0.0), (120.0, 40.0)];
        for k in (0..12).rev() {
            let x = 10.0 * k as f64;
            comb.push((x + 10.0, 40.0));
            comb.push((x + 10.0, 10.0 + 2.0 * k as f64));
            comb.push((x + 5.0, 10.0 + 2.0 * k as f64));
            comb.push((x + 5.0, 40.0));
        }
        comb.push((0.0, 40.0));
        let mut zigzag: Vec<(f64, f64)> = (0..=40)
            .map(|k| (3.0 * k as f64, 50.0 + if k % 2 == 0 { 0.0 } else { 3.0 }))
            .collect();
        zigzag.extend(
            (0..=40)
                .rev()
                .map(|k| (3.0 * k as f64, 58.0 + (k % 3) as f64)),
        );
        let star: Vec<(f64, f64)> = (0..18)
            .map(|k| {
                let a = k as f64 * std::f64::consts::PI / 9.0;
                let r = if k % 2 == 0 { 25.0 } else { 9.0 };
                (60.0 + r * a.cos(), 90.0 + r * a.sin())
            })
            .collect();
        let map = MapIndex::new(vec![
            entry(&comb, MapLayer::Lane),
            entry(&zigzag, MapLayer::Roadblock),
            entry(&star, MapLayer::Intersection),
        ]);
        let mut rnd = uniform(99);
        let mut points: Vec<Point2> = (0..20000)
            .map(|_| Point2::new(rnd() * 130.0 - 5.0, rnd() * 125.0 - 5.0))
            .collect();
        for ring in [&comb, &zigzag, &star] {
            for (i, &(x, y)) in ring.iter().enumerate() {
                let (nx, ny) = ring[(i + 1) % ring.len()];
                points.push(Point2::new(x, y));
                points.push(Point2::new((x + nx) / 2.0, (y + ny) / 2.0));
                // On the ray through the vertex, left and right of it.
                for dx in [-7.0, -1.5, -1e-9, 1e-9, 2.0] {
                    points.push(Point2::new(x + dx, y));
                }
            }
        }
        let inside = check_against_exact(&map, &points);
        assert!(
            inside > 2000,
            "the test exercises interior points ({inside})"
        );
    }
}
