//! The front camera: a pinhole at the ego, and exact image boxes of 3-D boxes.
//!
//! What it is: an ideal pinhole camera looking along the ego's heading, mounted
//! [`MOUNT_X`] m ahead of the rear axle and [`MOUNT_HEIGHT`] m above the flat ground, with no
//! pitch or roll and square pixels. The focal length follows NAVSIM's CAM_F0 (≈ 1545 px
//! at 1920 px width, a horizontal field of view of ≈ 64°), scaled to any resolution.
//! Camera axes: x right, y down, z forward; pixels: u right, v down, the centre of pixel
//! (i, j) at (i + ½, j + ½).
//!
//! The image box of a 3-D box is exact: the box is clipped against the near plane (its
//! in-front corners plus the points where its 12 edges cross the plane are the vertices
//! of the clipped solid), those vertices are projected and their extent is clipped to the
//! image — the tightest axis-aligned box around the object's projection.
//! What it is not: a lens model (no distortion) or a multi-camera rig.

use crate::geometry::{Pose, V2};
use serde::{Deserialize, Serialize};

/// Camera position ahead of the rear axle, m.
pub const MOUNT_X: f64 = 1.5;
/// Camera height above the ground, m.
pub const MOUNT_HEIGHT: f64 = 1.6;
/// Focal length over image width (NAVSIM CAM_F0: 1545 / 1920).
pub(crate) const FOCAL_OVER_WIDTH: f64 = 1545.0 / 1920.0;
/// Near clipping distance, m.
pub const NEAR: f64 = 0.2;

/// A 3-D point in camera coordinates (x right, y down, z forward), m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cam3 {
    /// Right, m.
    pub x: f64,
    /// Down, m.
    pub y: f64,
    /// Forward, m.
    pub z: f64,
}

/// An oriented 3-D box standing on the ground: centre pose (scene frame), size and base height, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Box3 {
    /// Centre of the footprint and heading (scene frame).
    pub pose: Pose,
    /// Length along the heading, m.
    pub length: f64,
    /// Width, m.
    pub width: f64,
    /// Height of the bottom face above the ground, m.
    pub z0: f64,
    /// Height of the top face above the ground, m.
    pub z1: f64,
}

impl Box3 {
    /// The 8 corners in the scene frame `(x, y, z)`: bottom FL, RL, RR, FR then top.
    pub fn corners(&self) -> [(f64, f64, f64); 8] {
        let (l, w) = (self.length / 2.0, self.width / 2.0);
        let base = [
            V2::new(l, w),
            V2::new(-l, w),
            V2::new(-l, -w),
            V2::new(l, -w),
        ];
        let mut out = [(0.0, 0.0, 0.0); 8];
        for (i, b) in base.iter().enumerate() {
            let p = self.pose.apply(*b);
            out[i] = (p.x, p.y, self.z0);
            out[i + 4] = (p.x, p.y, self.z1);
        }
        out
    }
}

/// Edges of a box as corner index pairs.
pub(crate) const BOX_EDGES: [(usize, usize); 12] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 0),
    (4, 5),
    (5, 6),
    (6, 7),
    (7, 4),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

/// A pixel box `[u0, u1] × [v0, v1]`, pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImageBox {
    /// Left, px.
    pub u0: f64,
    /// Top, px.
    pub v0: f64,
    /// Right, px.
    pub u1: f64,
    /// Bottom, px.
    pub v1: f64,
}

impl ImageBox {
    /// Centre, px.
    pub fn centre(&self) -> (f64, f64) {
        ((self.u0 + self.u1) / 2.0, (self.v0 + self.v1) / 2.0)
    }
    /// Area, px².
    pub fn area(&self) -> f64 {
        (self.u1 - self.u0).max(0.0) * (self.v1 - self.v0).max(0.0)
    }
}

/// The front camera of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Focal length, px.
    pub focal: f64,
    /// The ego's rear-axle pose (scene frame).
    pub ego: Pose,
}

impl Camera {
    /// The camera of an image of `width` × `height` pixels on an ego at `ego`.
    pub fn new(width: u32, height: u32, ego: Pose) -> Self {
        Self {
            width,
            height,
            focal: FOCAL_OVER_WIDTH * width as f64,
            ego,
        }
    }

    /// Principal point, px.
    pub(crate) fn principal(&self) -> (f64, f64) {
        (self.width as f64 / 2.0, self.height as f64 / 2.0)
    }

    /// A scene point `(x, y, z)` (z up from the ground) in camera coordinates.
    pub fn to_camera(&self, p: (f64, f64, f64)) -> Cam3 {
        let r = self.ego.relative(Pose::new(p.0, p.1, 0.0));
        Cam3 {
            x: -r.y,
            y: MOUNT_HEIGHT - p.2,
            z: r.x - MOUNT_X,
        }
    }

    /// The pixel of a camera point in front of the camera (`z > 0`).
    pub fn project(&self, c: Cam3) -> (f64, f64) {
        let (cx, cy) = self.principal();
        (cx + self.focal * c.x / c.z, cy + self.focal * c.y / c.z)
    }

    /// The ground point (scene frame) seen through pixel position `(u, v)`, if below the horizon.
    pub fn ground_point(&self, u: f64, v: f64) -> Option<V2> {
        let (cx, cy) = self.principal();
        let dy = (v - cy) / self.focal;
        if dy <= 1e-9 {
            return None;
        }
        let t = MOUNT_HEIGHT / dy; // forward distance from the camera
        let dx = (u - cx) / self.focal;
        Some(self.ego.apply(V2::new(MOUNT_X + t, -dx * t)))
    }

    /// The exact image box of a 3-D box, clipped to the image; `None` when no part of it is
    /// both in front of the camera and inside the image.
    pub fn image_box(&self, b: &Box3) -> Option<ImageBox> {
        let cam: Vec<Cam3> = b.corners().iter().map(|&p| self.to_camera(p)).collect();
        let mut pts: Vec<(f64, f64)> = cam
            .iter()
            .filter(|c| c.z >= NEAR)
            .map(|&c| self.project(c))
            .collect();
        for &(i, j) in &BOX_EDGES {
            let (a, c) = (cam[i], cam[j]);
            if (a.z >= NEAR) != (c.z >= NEAR) {
                let t = (NEAR - a.z) / (c.z - a.z);
                pts.push(self.project(Cam3 {
                    x: a.x + t * (c.x - a.x),
                    y: a.y + t * (c.y - a.y),
                    z: NEAR,
                }));
            }
        }
        if pts.is_empty() {
            return None;
        }
        let u0 = pts
            .iter()
            .map(|p| p.0)
            .fold(f64::INFINITY, f64::min)
            .max(0.0);
        let u1 = pts
            .iter()
            .map(|p| p.0)
            .fold(f64::NEG_INFINITY, f64::max)
            .min(self.width as f64);
        let v0 = pts
            .iter()
            .map(|p| p.1)
            .fold(f64::INFINITY, f64::min)
            .max(0.0);
        let v1 = pts
            .iter()
            .map(|p| p.1)
            .fold(f64::NEG_INFINITY, f64::max)
            .min(self.height as f64);
        (u1 > u0 && v1 > v0).then_some(ImageBox { u0, v0, u1, v1 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pinhole_projection_by_hand() {
        let cam = Camera::new(1920, 1080, Pose::new(0.0, 0.0, 0.0));
        // A point at camera height straight ahead lands on the principal point.
        let c = cam.to_camera((MOUNT_X + 10.0, 0.0, MOUNT_HEIGHT));
        assert_eq!(cam.project(c), (960.0, 540.0));
        // 1 m to the left at 10 m: 154.5 px left of centre; ground: 1.6 m down → 247.2 px below.
        let c = cam.to_camera((MOUNT_X + 10.0, 1.0, 0.0));
        let (u, v) = cam.project(c);
        assert!(
            (u - 805.5).abs() < 1e-9 && (v - 787.2).abs() < 1e-9,
            "{u} {v}"
        );
        // And the ground ray through that pixel comes back to the point.
        let g = cam.ground_point(u, v).expect("below horizon");
        assert!(
            (g.x - 11.5).abs() < 1e-9 && (g.y - 1.0).abs() < 1e-9,
            "{g:?}"
        );
    }

    #[test]
    fn rotated_ego() {
        let ego = Pose::new(5.0, -3.0, std::f64::consts::FRAC_PI_2);
        let cam = Camera::new(512, 288, ego);
        // Straight ahead of a north-facing ego is +y.
        let c = cam.to_camera((5.0, -3.0 + MOUNT_X + 20.0, MOUNT_HEIGHT));
        let (u, v) = cam.project(c);
        assert!((u - 256.0).abs() < 1e-9 && (v - 144.0).abs() < 1e-9);
    }

    #[test]
    fn box_behind_is_invisible_and_straddling_is_clipped() {
        let cam = Camera::new(512, 288, Pose::new(0.0, 0.0, 0.0));
        let behind = Box3 {
            pose: Pose::new(-10.0, 0.0, 0.0),
            length: 4.0,
            width: 2.0,
            z0: 0.0,
            z1: 1.5,
        };
        assert_eq!(cam.image_box(&behind), None);
        let beside = Box3 {
            pose: Pose::new(MOUNT_X, 3.0, 0.0),
            length: 10.0,
            width: 2.0,
            z0: 0.0,
            z1: 1.5,
        };
        let b = cam.image_box(&beside).expect("front half visible");
        assert_eq!(b.u0, 0.0);
        assert!(b.u1 > 0.0 && b.u1 < 256.0);
    }
}
