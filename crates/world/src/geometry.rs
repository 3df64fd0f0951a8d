//! Plane geometry of the world: vectors, SE(2) poses and arc-length paths.
//!
//! What it is: the small kernels the world needs — a 2-D vector, an SE(2) pose with
//! compose / inverse (same convention as nuPlan's `relative_to_absolute_poses`: rotate then
//! translate, heading counter-clockwise from +x), and [`Path`], a polyline resampled at a
//! fixed step with arc length, tangent heading and curvature, used for lanes, routes and the
//! ego's logged path. All lengths are metres, angles radians, in the world's *scene frame*
//! (x east, y north; the ego starts near the origin heading +x).
//! What it is not: polygon predicates for scoring (those belong to `focusdrive-pdm`).

use serde::{Deserialize, Serialize};

/// A 2-D vector / point, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct V2 {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
}

impl V2 {
    /// A vector from its coordinates.
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }
    /// Unit vector at angle `a` (radians from +x).
    pub(crate) fn from_angle(a: f64) -> Self {
        Self::new(a.cos(), a.sin())
    }
    /// Sum.
    pub fn plus(self, o: V2) -> V2 {
        V2::new(self.x + o.x, self.y + o.y)
    }
    /// Difference.
    pub(crate) fn minus(self, o: V2) -> V2 {
        V2::new(self.x - o.x, self.y - o.y)
    }
    /// Scaled.
    pub fn scale(self, k: f64) -> V2 {
        V2::new(self.x * k, self.y * k)
    }
    /// Dot product.
    pub fn dot(self, o: V2) -> f64 {
        self.x * o.x + self.y * o.y
    }
    /// z of the cross product.
    pub(crate) fn cross(self, o: V2) -> f64 {
        self.x * o.y - self.y * o.x
    }
    /// Length.
    pub(crate) fn norm(self) -> f64 {
        self.x.hypot(self.y)
    }
    /// Left normal (rotated +90°).
    pub(crate) fn perp(self) -> V2 {
        V2::new(-self.y, self.x)
    }
    /// Distance to another point.
    pub fn dist(self, o: V2) -> f64 {
        self.minus(o).norm()
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    a.sin().atan2(a.cos())
}

/// A pose: position (m) and heading (rad, counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// Heading, radians.
    pub heading: f64,
}

impl Pose {
    /// A pose from its values.
    pub const fn new(x: f64, y: f64, heading: f64) -> Self {
        Self { x, y, heading }
    }
    /// The position.
    pub fn pos(self) -> V2 {
        V2::new(self.x, self.y)
    }
    /// `self ∘ rel`: `rel` expressed in this pose's frame, mapped to the outer frame.
    pub fn compose(self, rel: Pose) -> Pose {
        let (s, c) = self.heading.sin_cos();
        Pose::new(
            self.x + c * rel.x - s * rel.y,
            self.y + s * rel.x + c * rel.y,
            wrap_angle(self.heading + rel.heading),
        )
    }
    /// `self⁻¹ ∘ abs`: an outer-frame pose expressed in this pose's frame
    /// (NAVSIM `convert_absolute_to_relative_se2_array`).
    pub fn relative(self, abs: Pose) -> Pose {
        let (s, c) = self.heading.sin_cos();
        let (dx, dy) = (abs.x - self.x, abs.y - self.y);
        Pose::new(
            c * dx + s * dy,
            -s * dx + c * dy,
            wrap_angle(abs.heading - self.heading),
        )
    }
    /// Maps a point given in this pose's frame to the outer frame.
    pub fn apply(self, p: V2) -> V2 {
        self.compose(Pose::new(p.x, p.y, 0.0)).pos()
    }
    /// Rotates a vector (no translation) from this pose's frame to the outer frame.
    pub fn rotate(self, v: V2) -> V2 {
        let (s, c) = self.heading.sin_cos();
        V2::new(c * v.x - s * v.y, s * v.x + c * v.y)
    }
}

/// Arc-length step of every [`Path`], metres.
pub const PATH_STEP: f64 = 0.5;

/// A polyline resampled every [`PATH_STEP`] metres, with arc length, heading and curvature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Path {
    /// Points every [`PATH_STEP`] m (the last one may be closer).
    pub points: Vec<V2>,
}

impl Path {
    /// Resamples a polyline (consecutive duplicate points are dropped).
    ///
    /// A polyline of fewer than two distinct points gives a path of one point.
    pub fn new(poly: &[V2]) -> Self {
        let mut pts: Vec<V2> = Vec::with_capacity(poly.len());
        for &p in poly {
            if pts.last().is_none_or(|q: &V2| q.dist(p) > 1e-9) {
                pts.push(p);
            }
        }
        if pts.len() < 2 {
            return Self { points: pts };
        }
        let mut out = vec![pts[0]];
        let mut carry = 0.0; // distance from the last output point along the polyline
        for w in pts.windows(2) {
            let (a, b) = (w[0], w[1]);
            let len = a.dist(b);
            let dir = b.minus(a).scale(1.0 / len);
            let mut d = PATH_STEP - carry;
            while d <= len + 1e-12 {
                out.push(a.plus(dir.scale(d)));
                d += PATH_STEP;
            }
            carry = len - (d - PATH_STEP);
        }
        let last = pts[pts.len() - 1];
        if out.last().is_some_and(|q| q.dist(last) > 1e-6) {
            out.push(last);
        }
        Self { points: out }
    }

    /// Resamples and smooths with a centred moving average of `half_window` samples each side
    /// (end points kept), which turns curvature steps (straight → arc) into ramps so that a
    /// car following the path has bounded yaw acceleration.
    pub fn smoothed(poly: &[V2], half_window: usize) -> Self {
        let raw = Self::new(poly);
        let n = raw.points.len();
        if n < 3 || half_window == 0 {
            return raw;
        }
        let pts: Vec<V2> = (0..n)
            .map(|i| {
                let h = half_window.min(i).min(n - 1 - i);
                let mut acc = V2::default();
                for p in &raw.points[i - h..=i + h] {
                    acc = acc.plus(*p);
                }
                acc.scale(1.0 / (2 * h + 1) as f64)
            })
            .collect();
        Self::new(&pts)
    }

    /// Total arc length, metres.
    pub fn length(&self) -> f64 {
        self.points.windows(2).map(|w| w[0].dist(w[1])).sum()
    }

    fn segment(&self, s: f64) -> (usize, f64) {
        let n = self.points.len();
        if n < 2 {
            return (0, 0.0);
        }
        let s = s.max(0.0);
        let i = ((s / PATH_STEP).floor() as usize).min(n - 2);
        (
            i,
            (s - i as f64 * PATH_STEP).min(self.points[i].dist(self.points[i + 1])),
        )
    }

    /// Position at arc length `s` (clamped to the path; extrapolated past the end along the last segment).
    pub fn point_at(&self, s: f64) -> V2 {
        let n = self.points.len();
        if n < 2 {
            return self.points.first().copied().unwrap_or_default();
        }
        let (i, r) = self.segment(s);
        let extra = if i == n - 2 {
            (s - self.length()).max(0.0)
        } else {
            0.0
        };
        let (a, b) = (self.points[i], self.points[i + 1]);
        let dir = b.minus(a).scale(1.0 / a.dist(b).max(1e-12));
        a.plus(dir.scale(r + extra))
    }

    /// Tangent heading at arc length `s`, linearly blended between segment headings.
    pub(crate) fn heading_at(&self, s: f64) -> f64 {
        let n = self.points.len();
        if n < 2 {
            return 0.0;
        }
        let seg_heading = |i: usize| {
            let d = self.points[i + 1].minus(self.points[i]);
            d.y.atan2(d.x)
        };
        // Blend between the headings of the segments around s (headings belong to segment mid-points).
        let u = (s / PATH_STEP - 0.5).max(0.0);
        let i = (u.floor() as usize).min(n - 2);
        let j = (i + 1).min(n - 2);
        let f = (u - i as f64).clamp(0.0, 1.0);
        let (h0, h1) = (seg_heading(i), seg_heading(j));
        wrap_angle(h0 + f * wrap_angle(h1 - h0))
    }

    /// Pose (position and tangent heading) at arc length `s`.
    pub(crate) fn pose_at(&self, s: f64) -> Pose {
        let p = self.point_at(s);
        Pose::new(p.x, p.y, self.heading_at(s))
    }

    /// Signed curvature at `s` (1/m, positive to the left), from the heading change over ±1 m.
    pub(crate) fn curvature_at(&self, s: f64) -> f64 {
        let d = 1.0;
        let (a, b) = ((s - d).max(0.0), (s + d).min(self.length()));
        if b - a < 1e-6 {
            return 0.0;
        }
        wrap_angle(self.heading_at(b) - self.heading_at(a)) / (b - a)
    }

    /// Projects a point: `(s, lateral)` of the closest path point (lateral positive to the left).
    pub fn project(&self, p: V2) -> (f64, f64) {
        self.project_near(p, 0.0, f64::INFINITY)
    }

    /// Projects a point onto the part of the path between arc lengths `s_lo` and `s_hi`.
    pub fn project_near(&self, p: V2, s_lo: f64, s_hi: f64) -> (f64, f64) {
        let n = self.points.len();
        if n < 2 {
            return (0.0, self.points.first().map_or(0.0, |q| q.dist(p)));
        }
        let lo = ((s_lo.max(0.0) / PATH_STEP).floor() as usize).min(n - 2);
        let hi = if s_hi.is_finite() {
            ((s_hi.max(0.0) / PATH_STEP).ceil() as usize).clamp(lo + 1, n - 1)
        } else {
            n - 1
        };
        let mut best = (f64::INFINITY, 0.0, 0.0);
        let mut s0 = lo as f64 * PATH_STEP;
        for w in self.points[lo..=hi].windows(2) {
            let (a, b) = (w[0], w[1]);
            let ab = b.minus(a);
            let len2 = ab.dot(ab).max(1e-12);
            let t = (p.minus(a).dot(ab) / len2).clamp(0.0, 1.0);
            let q = a.plus(ab.scale(t));
            let d = p.dist(q);
            if d < best.0 {
                let side = ab.cross(p.minus(a)).signum();
                best = (d, s0 + t * len2.sqrt(), side * d);
            }
            s0 += len2.sqrt();
        }
        (best.1, best.2)
    }

    /// Bounding box `(min, max)` of the path points between arc lengths `s_lo` and `s_hi`
    /// (one segment beyond each end included).
    pub(crate) fn bounds(&self, s_lo: f64, s_hi: f64) -> (V2, V2) {
        let n = self.points.len();
        if n == 0 {
            return (V2::default(), V2::default());
        }
        let lo = ((s_lo.max(0.0) / PATH_STEP).floor() as usize).min(n - 1);
        let hi = ((s_hi.max(0.0) / PATH_STEP).ceil() as usize + 1).clamp(lo, n - 1);
        self.points[lo..=hi].iter().fold(
            (
                V2::new(f64::INFINITY, f64::INFINITY),
                V2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
            ),
            |(a, b), p| {
                (
                    V2::new(a.x.min(p.x), a.y.min(p.y)),
                    V2::new(b.x.max(p.x), b.y.max(p.y)),
                )
            },
        )
    }

    /// The polyline offset by `lateral` metres (positive to the left).
    pub(crate) fn offset(&self, lateral: f64) -> Vec<V2> {
        let len = self.length();
        let n = self.points.len();
        (0..n)
            .map(|i| {
                let s = (i as f64 * PATH_STEP).min(len);
                let h = self.heading_at(s);
                self.points[i].plus(V2::from_angle(h).perp().scale(lateral))
            })
            .collect()
    }
}

/// Corners of a box (centre pose, length along the heading, width), counter-clockwise
/// from front-left: FL, RL, RR, FR (nuPlan's order).
pub fn box_corners(centre: Pose, length: f64, width: f64) -> [V2; 4] {
    let (l, w) = (length / 2.0, width / 2.0);
    [
        centre.apply(V2::new(l, w)),
        centre.apply(V2::new(-l, w)),
        centre.apply(V2::new(-l, -w)),
        centre.apply(V2::new(l, -w)),
    ]
}

/// Whether two boxes, each grown by `margin` metres on every side, overlap (separating axes).
pub(crate) fn boxes_overlap(a: (Pose, f64, f64), b: (Pose, f64, f64), margin: f64) -> bool {
    let ca = box_corners(a.0, a.1 + 2.0 * margin, a.2 + 2.0 * margin);
    let cb = box_corners(b.0, b.1 + 2.0 * margin, b.2 + 2.0 * margin);
    for (pose, _) in [(a.0, 0), (b.0, 1)] {
        for axis in [
            V2::from_angle(pose.heading),
            V2::from_angle(pose.heading).perp(),
        ] {
            let span = |c: &[V2; 4]| {
                c.iter()
                    .map(|p| p.dot(axis))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), d| {
                        (lo.min(d), hi.max(d))
                    })
            };
            let (a0, a1) = span(&ca);
            let (b0, b1) = span(&cb);
            if a1 < b0 || b1 < a0 {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compose_relative_inverse() {
        let a = Pose::new(3.0, -2.0, 0.7);
        let b = Pose::new(-1.0, 5.0, -2.9);
        let r = a.relative(b);
        let back = a.compose(r);
        assert!((back.x - b.x).abs() < 1e-12 && (back.y - b.y).abs() < 1e-12);
        assert!(wrap_angle(back.heading - b.heading).abs() < 1e-12);
    }

    #[test]
    fn box_overlap_cases() {
        let car = |x: f64, y: f64, h: f64| (Pose::new(x, y, h), 4.6, 1.9);
        assert!(boxes_overlap(car(0.0, 0.0, 0.0), car(4.0, 0.0, 0.0), 0.0));
        assert!(!boxes_overlap(car(0.0, 0.0, 0.0), car(5.0, 0.0, 0.0), 0.0));
        assert!(!boxes_overlap(car(0.0, 0.0, 0.0), car(0.0, 3.5, 0.0), 0.5));
        assert!(boxes_overlap(car(0.0, 0.0, 0.0), car(0.0, 2.5, 0.0), 0.5));
        assert!(boxes_overlap(car(0.0, 0.0, 0.0), car(2.0, 2.0, 0.8), 0.0));
    }

    #[test]
    fn path_on_circle() {
        let r = 20.0;
        let pts: Vec<V2> = (0..=90)
            .map(|k| V2::from_angle((k as f64).to_radians()).scale(r))
            .collect();
        let p = Path::new(&pts);
        let quarter = std::f64::consts::FRAC_PI_2 * r;
        assert!((p.length() - quarter).abs() < 0.01, "{}", p.length());
        assert!((p.curvature_at(10.0) - 1.0 / r).abs() < 1e-3);
        let (s, lat) = p.project(V2::from_angle(0.3).scale(r - 1.0));
        assert!(
            (s - 0.3 * r).abs() < 0.05 && (lat - 1.0).abs() < 0.01,
            "{s} {lat}"
        );
        let h = p.heading_at(0.3 * r);
        assert!(
            (h - (0.3 + std::f64::consts::FRAC_PI_2)).abs() < 1e-3,
            "{h}"
        );
    }
}
