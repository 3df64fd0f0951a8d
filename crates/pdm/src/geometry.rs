//! Planar geometry with shapely's (GEOS's) semantics: SE2 poses, angle wrapping, polygons, polylines.
//!
//! What it is: the few predicates the NAVSIM scorer asks shapely for, written so that a Rust port
//! answers the same way — `intersects` is **closed** (touching counts), point-in-polygon is **strict
//! interior** (a point on the boundary is outside, as `contains_xy` / `Point.within`), `project` is the
//! arc length of the closest point (GEOS `LengthIndexOfPoint`), `centroid` is the area centroid (GEOS
//! `Centroid`, triangle fan from the first vertex).
//! What it is not: a general computational-geometry library (no boolean operations, no holes).
//! Reference: `../shared/spec/navsim-pdm.md` §0 (shapely semantics to mirror); GEOS
//! `RayCrossingCounter`, `LengthIndexOfPoint`, `Distance::pointToSegment`, `Centroid`.
//!
//! We write our own small kernels instead of using `geo` because the scorer needs GEOS's exact
//! boundary conventions (strict containment, ray-crossing rules) and must run in microseconds on
//! 4-corner boxes; orientation tests fall back to double-double arithmetic near zero, as GEOS's
//! `CGAlgorithmsDD` does.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// A point in a planar frame (metres). Serialised as `[x, y]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(from = "[f64; 2]", into = "[f64; 2]")]
pub struct Point2 {
    /// x (metres).
    pub x: f64,
    /// y (metres).
    pub y: f64,
}

impl Point2 {
    /// A point at (x, y).
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// Euclidean distance, `sqrt(dx² + dy²)` as GEOS `Coordinate::distance` computes it.
    pub fn distance(self, other: Point2) -> f64 {
        let dx = self.x - other.x;
        let dy = self.y - other.y;
        (dx * dx + dy * dy).sqrt()
    }
}

impl From<[f64; 2]> for Point2 {
    fn from(a: [f64; 2]) -> Self {
        Self::new(a[0], a[1])
    }
}

impl From<Point2> for [f64; 2] {
    fn from(p: Point2) -> Self {
        [p.x, p.y]
    }
}

/// A pose in SE(2): position (metres) and heading (radians, counter-clockwise from +x).
/// Serialised as `[x, y, heading]`. The frame (global or ego) is stated where a pose is used.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(from = "[f64; 3]", into = "[f64; 3]")]
pub struct Se2 {
    /// x (metres).
    pub x: f64,
    /// y (metres).
    pub y: f64,
    /// Heading (radians).
    pub heading: f64,
}

impl Se2 {
    /// A pose at (x, y) with `heading`.
    pub const fn new(x: f64, y: f64, heading: f64) -> Self {
        Self { x, y, heading }
    }

    /// The position of the pose.
    pub fn point(self) -> Point2 {
        Point2::new(self.x, self.y)
    }

    /// `self ∘ rel`: the pose `rel`, given in the frame of `self`, expressed in the frame `self` lives in.
    ///
    /// Computed as nuPlan `relative_to_absolute_poses` does: the product of the two 3×3 SE2 matrices,
    /// heading `atan2(R10, R00)` of the product (so it is wrapped to (−π, π]).
    pub fn compose(self, rel: Se2) -> Se2 {
        let (s0, c0) = self.heading.sin_cos();
        let (s1, c1) = rel.heading.sin_cos();
        let r00 = c0 * c1 + -s0 * s1;
        let r10 = s0 * c1 + c0 * s1;
        let x = c0 * rel.x + -s0 * rel.y + self.x;
        let y = s0 * rel.x + c0 * rel.y + self.y;
        Se2::new(x, y, r10.atan2(r00))
    }
}

impl From<[f64; 3]> for Se2 {
    fn from(a: [f64; 3]) -> Self {
        Self::new(a[0], a[1], a[2])
    }
}

impl From<Se2> for [f64; 3] {
    fn from(p: Se2) -> Self {
        [p.x, p.y, p.heading]
    }
}

/// `atan2(sin a, cos a)`: wraps to (−π, π] (NAVSIM `normalize_angle`).
pub fn normalize_angle(a: f64) -> f64 {
    a.sin().atan2(a.cos())
}

/// nuPlan `principal_value`: `((a + π) mod 2π) − π`, in [−π, π), with numpy's floored modulo.
pub(crate) fn principal_value(a: f64) -> f64 {
    let two_pi = 2.0 * PI;
    let m = (a + PI) % two_pi;
    let m = if m != 0.0 && m < 0.0 { m + two_pi } else { m };
    m - PI
}

/// An axis-aligned bounding box (metres), used to reject far pairs before exact tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Smallest x.
    pub min_x: f64,
    /// Smallest y.
    pub min_y: f64,
    /// Largest x.
    pub max_x: f64,
    /// Largest y.
    pub max_y: f64,
}

impl Aabb {
    /// The bounding box of `points`; an empty slice gives an inverted (empty) box.
    pub(crate) fn of(points: &[Point2]) -> Self {
        let mut b = Aabb {
            min_x: f64::INFINITY,
            min_y: f64::INFINITY,
            max_x: f64::NEG_INFINITY,
            max_y: f64::NEG_INFINITY,
        };
        for p in points {
            b.min_x = b.min_x.min(p.x);
            b.min_y = b.min_y.min(p.y);
            b.max_x = b.max_x.max(p.x);
            b.max_y = b.max_y.max(p.y);
        }
        b
    }

    /// Closed overlap test.
    pub(crate) fn intersects(&self, o: &Aabb) -> bool {
        self.min_x <= o.max_x
            && o.min_x <= self.max_x
            && self.min_y <= o.max_y
            && o.min_y <= self.max_y
    }

    /// Closed containment of a point.
    pub(crate) fn contains(&self, p: Point2) -> bool {
        self.min_x <= p.x && p.x <= self.max_x && self.min_y <= p.y && p.y <= self.max_y
    }
}

/// Orientation of `q` relative to the directed line `p1 → p2`: +1 left, −1 right, 0 collinear.
///
/// A floating-point determinant with an error-bound filter, falling back to double-double
/// arithmetic near zero (GEOS `CGAlgorithmsDD::orientationIndex`).
pub(crate) fn orientation(p1: Point2, p2: Point2, q: Point2) -> i32 {
    let dx1 = p2.x - p1.x;
    let dy1 = p2.y - p1.y;
    let dx2 = q.x - p2.x;
    let dy2 = q.y - p2.y;
    let det_left = dx1 * dy2;
    let det_right = dy1 * dx2;
    let det = det_left - det_right;
    let bound = 1e-15 * (det_left.abs() + det_right.abs());
    if det > bound {
        return 1;
    }
    if det < -bound {
        return -1;
    }
    orientation_dd(p1, p2, q)
}

/// `a + b` as an unevaluated double-double `(hi, lo)`.
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

/// `a · b` as an unevaluated double-double `(hi, lo)`.
fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    (p, a.mul_add(b, -p))
}

/// Double-double product of two double-doubles (enough precision for the sign of a 2×2 determinant).
fn dd_mul(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    let (p, e) = two_prod(a.0, b.0);
    let e = e + (a.0 * b.1 + a.1 * b.0);
    two_sum(p, e)
}

fn orientation_dd(p1: Point2, p2: Point2, q: Point2) -> i32 {
    let dx1 = two_sum(p2.x, -p1.x);
    let dy1 = two_sum(p2.y, -p1.y);
    let dx2 = two_sum(q.x, -p2.x);
    let dy2 = two_sum(q.y, -p2.y);
    let l = dd_mul(dx1, dy2);
    let r = dd_mul(dy1, dx2);
    let (s, e) = two_sum(l.0, -r.0);
    let v = s + (e + (l.1 - r.1));
    if v > 0.0 {
        1
    } else if v < 0.0 {
        -1
    } else {
        0
    }
}

/// Where a point lies relative to a ring.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Location {
    /// Strictly inside.
    Interior,
    /// On an edge or a vertex.
    Boundary,
    /// Outside.
    Exterior,
}

/// Locates `p` against the closed ring `ring` (the last vertex joins the first), with the rules of
/// GEOS `RayCrossingCounter` (horizontal edges are not counted; a collinear point is on the boundary).
pub fn locate_in_ring(p: Point2, ring: &[Point2]) -> Location {
    let n = ring.len();
    if n < 3 {
        return Location::Exterior;
    }
    let mut crossings = 0u32;
    let mut p1 = ring[n - 1];
    // Edges in the order (last → 0), (0 → 1), …; the count does not depend on the order.
    for &p2 in ring {
        if ray_crossing(p, p1, p2, &mut crossings) {
            return Location::Boundary;
        }
        p1 = p2;
    }
    if crossings % 2 == 1 {
        Location::Interior
    } else {
        Location::Exterior
    }
}

/// One edge `a → b` of GEOS `RayCrossingCounter::countSegment` for the ray from `p` towards +x:
/// true when `p` lies on the edge, otherwise adds the edge's crossing to `crossings`. An edge whose
/// closed y-range misses `p.y`, or that lies wholly left of `p`, neither touches nor crosses.
#[inline]
pub(crate) fn ray_crossing(p: Point2, a: Point2, b: Point2, crossings: &mut u32) -> bool {
    if a.x < p.x && b.x < p.x {
        return false;
    }
    if p.x == b.x && p.y == b.y {
        return true;
    }
    if a.y == p.y && b.y == p.y {
        let (lo, hi) = if a.x < b.x { (a.x, b.x) } else { (b.x, a.x) };
        return lo <= p.x && p.x <= hi;
    }
    if (a.y > p.y && b.y <= p.y) || (b.y > p.y && a.y <= p.y) {
        let mut orient = orientation(a, b, p);
        if orient == 0 {
            return true;
        }
        if b.y < a.y {
            orient = -orient;
        }
        if orient == 1 {
            *crossings += 1;
        }
    }
    false
}

/// Closed intersection test of segments `a0a1` and `b0b1` (touching and collinear overlap count).
pub(crate) fn segments_intersect(a0: Point2, a1: Point2, b0: Point2, b1: Point2) -> bool {
    let o1 = orientation(a0, a1, b0);
    let o2 = orientation(a0, a1, b1);
    let o3 = orientation(b0, b1, a0);
    let o4 = orientation(b0, b1, a1);
    if o1 * o2 < 0 && o3 * o4 < 0 {
        return true;
    }
    let on = |p: Point2, q0: Point2, q1: Point2| Aabb::of(&[q0, q1]).contains(p);
    (o1 == 0 && on(b0, a0, a1))
        || (o2 == 0 && on(b1, a0, a1))
        || (o3 == 0 && on(a0, b0, b1))
        || (o4 == 0 && on(a1, b0, b1))
}

/// Closed intersection of two simple rings (shapely `intersects`): an edge pair touches or crosses,
/// or one ring lies inside the other.
pub(crate) fn rings_intersect(a: &[Point2], a_box: &Aabb, b: &[Point2], b_box: &Aabb) -> bool {
    if !a_box.intersects(b_box) || a.is_empty() || b.is_empty() {
        return false;
    }
    let mut a0 = a[a.len() - 1];
    for &a1 in a {
        let seg_box = Aabb::of(&[a0, a1]);
        if seg_box.intersects(b_box) {
            let mut b0 = b[b.len() - 1];
            for &b1 in b {
                if seg_box.intersects(&Aabb::of(&[b0, b1])) && segments_intersect(a0, a1, b0, b1) {
                    return true;
                }
                b0 = b1;
            }
        }
        a0 = a1;
    }
    // No edges meet: either disjoint or one strictly inside the other.
    locate_in_ring(a[0], b) != Location::Exterior || locate_in_ring(b[0], a) != Location::Exterior
}

/// Area centroid of a simple ring, as GEOS `Centroid` computes it (triangle fan from vertex 0).
/// A degenerate ring (zero area) gives the mean of its vertices.
pub(crate) fn ring_centroid(ring: &[Point2]) -> Point2 {
    let n = ring.len();
    if n == 0 {
        return Point2::default();
    }
    // GEOS iterates over the closed coordinate sequence; the final (closing) triangle is degenerate.
    let base = ring[0];
    let area2 = |p0: Point2, p1: Point2, p2: Point2| {
        (p1.x - p0.x) * (p2.y - p0.y) - (p2.x - p0.x) * (p1.y - p0.y)
    };
    let signed: f64 = (0..n)
        .map(|i| {
            let j = (i + 1) % n;
            ring[i].x * ring[j].y - ring[j].x * ring[i].y
        })
        .sum();
    // GEOS flips the sign for counter-clockwise shells so that the area sum is positive.
    let sign = if signed > 0.0 { -1.0 } else { 1.0 };
    let (mut cx, mut cy, mut asum) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let p1 = ring[i];
        let p2 = ring[(i + 1) % n];
        let a2 = area2(base, p1, p2);
        cx += sign * a2 * (base.x + p1.x + p2.x);
        cy += sign * a2 * (base.y + p1.y + p2.y);
        asum += sign * a2;
    }
    if asum == 0.0 {
        let k = n as f64;
        return Point2::new(
            ring.iter().map(|p| p.x).sum::<f64>() / k,
            ring.iter().map(|p| p.y).sum::<f64>() / k,
        );
    }
    Point2::new(cx / 3.0 / asum, cy / 3.0 / asum)
}

/// A simple polygon without holes (exterior ring, not closed), with its bounding box.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    ring: Vec<Point2>,
    bbox: Aabb,
}

impl Polygon {
    /// A polygon from an exterior ring, closed or not (a repeated last vertex is dropped).
    pub(crate) fn new(mut ring: Vec<Point2>) -> Self {
        if ring.len() > 1 && ring.first() == ring.last() {
            ring.pop();
        }
        let bbox = Aabb::of(&ring);
        Self { ring, bbox }
    }

    /// The vertices of the exterior ring (not closed).
    pub(crate) fn ring(&self) -> &[Point2] {
        &self.ring
    }

    /// The bounding box.
    pub(crate) fn bbox(&self) -> &Aabb {
        &self.bbox
    }

    /// Strict-interior containment (shapely `contains_xy`, `Point.within`); the scorer asks the
    /// map index ([`crate::prepare::MapIndex::contains`]), which is tested against this.
    #[cfg(test)]
    pub(crate) fn contains_strict(&self, p: Point2) -> bool {
        self.bbox.contains(p) && locate_in_ring(p, &self.ring) == Location::Interior
    }

    /// Closed intersection test with another ring and its box (shapely `intersects`).
    pub(crate) fn intersects_ring(&self, ring: &[Point2], bbox: &Aabb) -> bool {
        rings_intersect(&self.ring, &self.bbox, ring, bbox)
    }
}

/// A polyline (the PDM centreline) with cumulative arc lengths, for `project` and `distance`.
#[derive(Debug, Clone, PartialEq)]
pub struct Polyline {
    points: Vec<Point2>,
}

impl Polyline {
    /// A polyline through `points` (metres).
    pub fn new(points: Vec<Point2>) -> Self {
        Self { points }
    }

    /// The vertices.
    pub fn points(&self) -> &[Point2] {
        &self.points
    }

    /// Shapely `LineString.project(p)`: the arc length (metres) of the closest point, with GEOS
    /// `LengthIndexOfPoint` rules (first segment of strictly smaller distance wins).
    pub fn project(&self, p: Point2) -> f64 {
        let mut min_dist = f64::INFINITY;
        let mut measure = -1.0;
        let mut start = 0.0;
        for w in self.points.windows(2) {
            let (a, b) = (w[0], w[1]);
            let seg_dist = point_segment_distance(p, a, b);
            let len = a.distance(b);
            let f = projection_factor(p, a, b);
            let m = if f <= 0.0 {
                start
            } else if f <= 1.0 {
                start + f * len
            } else {
                start + len
            };
            if seg_dist < min_dist && m > -1.0 {
                measure = m;
                min_dist = seg_dist;
            }
            start += len;
        }
        if self.points.len() == 1 {
            return 0.0;
        }
        measure
    }

    /// `self.distance(p) > d`, stopping at the first segment within `d`, tried from segment
    /// `*hint` on (wrapping); `*hint` becomes that segment, where the next point along a path
    /// is likely to find one again. The same answer as the comparison: the minimum is within `d`
    /// exactly when some segment is (a NaN segment distance counts for neither).
    pub fn farther_than(&self, p: Point2, d: f64, hint: &mut usize) -> bool {
        if self.points.len() == 1 {
            return p.distance(self.points[0]) > d;
        }
        let n = self.points.len().saturating_sub(1);
        let start = if *hint < n { *hint } else { 0 };
        for i in (start..n).chain(0..start) {
            if point_segment_distance(p, self.points[i], self.points[i + 1]) <= d {
                *hint = i;
                return false;
            }
        }
        true
    }

    /// Shapely `Point.distance(LineString)`: the smallest distance (metres) to any segment.
    pub fn distance(&self, p: Point2) -> f64 {
        if self.points.len() == 1 {
            return p.distance(self.points[0]);
        }
        self.points
            .windows(2)
            .map(|w| point_segment_distance(p, w[0], w[1]))
            .fold(f64::INFINITY, f64::min)
    }
}

/// GEOS `LineSegment::projectionFactor`.
fn projection_factor(p: Point2, a: Point2, b: Point2) -> f64 {
    if p == a {
        return 0.0;
    }
    if p == b {
        return 1.0;
    }
    let dx = b.x - a.x;
    let dy = b.y - a.y;
    let len2 = dx * dx + dy * dy;
    ((p.x - a.x) * dx + (p.y - a.y) * dy) / len2
}

/// GEOS `Distance::pointToSegment`.
pub(crate) fn point_segment_distance(p: Point2, a: Point2, b: Point2) -> f64 {
    if a == b {
        return p.distance(a);
    }
    let len2 = (b.x - a.x) * (b.x - a.x) + (b.y - a.y) * (b.y - a.y);
    let r = ((p.x - a.x) * (b.x - a.x) + (p.y - a.y) * (b.y - a.y)) / len2;
    if r <= 0.0 {
        return p.distance(a);
    }
    if r >= 1.0 {
        return p.distance(b);
    }
    let s = ((a.y - p.y) * (b.x - a.x) - (a.x - p.x) * (b.y - a.y)) / len2;
    s.abs() * len2.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Vec<Point2> {
        vec![
            Point2::new(0.0, 0.0),
            Point2::new(2.0, 0.0),
            Point2::new(2.0, 2.0),
            Point2::new(0.0, 2.0),
        ]
    }

    #[test]
    fn containment_is_strict_interior() {
        let poly = Polygon::new(square());
        assert!(poly.contains_strict(Point2::new(1.0, 1.0)));
        assert!(!poly.contains_strict(Point2::new(0.0, 1.0)), "left edge");
        assert!(!poly.contains_strict(Point2::new(1.0, 2.0)), "top edge");
        assert!(!poly.contains_strict(Point2::new(2.0, 2.0)), "vertex");
        assert!(!poly.contains_strict(Point2::new(3.0, 1.0)));
    }

    #[test]
    fn closed_ring_drops_repeated_vertex() {
        let mut r = square();
        r.push(r[0]);
        assert_eq!(Polygon::new(r).ring().len(), 4);
    }

    #[test]
    fn intersects_is_closed() {
        let a = square();
        let touching = vec![
            Point2::new(2.0, 0.5),
            Point2::new(3.0, 0.5),
            Point2::new(3.0, 1.0),
            Point2::new(2.0, 1.0),
        ];
        let apart = vec![
            Point2::new(2.1, 0.5),
            Point2::new(3.0, 0.5),
            Point2::new(3.0, 1.0),
            Point2::new(2.1, 1.0),
        ];
        let inner = vec![
            Point2::new(0.5, 0.5),
            Point2::new(1.0, 0.5),
            Point2::new(1.0, 1.0),
        ];
        let ba = Aabb::of(&a);
        assert!(rings_intersect(&a, &ba, &touching, &Aabb::of(&touching)));
        assert!(!rings_intersect(&a, &ba, &apart, &Aabb::of(&apart)));
        assert!(rings_intersect(&a, &ba, &inner, &Aabb::of(&inner)));
        assert!(rings_intersect(&inner, &Aabb::of(&inner), &a, &ba));
    }

    #[test]
    fn compose_matches_hand_rotation() {
        let origin = Se2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2);
        let p = origin.compose(Se2::new(3.0, 0.0, std::f64::consts::FRAC_PI_2));
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y - 5.0).abs() < 1e-12);
        assert!((p.heading - PI).abs() < 1e-12);
    }

    #[test]
    fn principal_value_is_half_open_below() {
        assert_eq!(principal_value(PI), -PI);
        assert!((principal_value(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-15);
        assert!((normalize_angle(-1.5 * PI) - PI / 2.0).abs() < 1e-15);
    }

    #[test]
    fn polyline_project_and_distance() {
        let l = Polyline::new(vec![
            Point2::new(0.0, 0.0),
            Point2::new(10.0, 0.0),
            Point2::new(10.0, 10.0),
        ]);
        assert_eq!(l.project(Point2::new(4.0, 3.0)), 4.0);
        assert_eq!(l.project(Point2::new(12.0, 5.0)), 15.0);
        assert_eq!(l.project(Point2::new(-5.0, 0.0)), 0.0);
        assert_eq!(l.distance(Point2::new(4.0, 3.0)), 3.0);
    }

    #[test]
    fn centroid_of_square() {
        let c = ring_centroid(&square());
        assert_eq!((c.x, c.y), (1.0, 1.0));
    }
}
