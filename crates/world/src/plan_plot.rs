//! The picture of one planning prediction: the front image with the focus cell and the
//! trajectory projected into it, beside a bird's-eye view with the logged human trajectory.
//!
//! What it is: for `focusdrive plan predict --overlay`. The trajectory (ego frame, rear axle,
//! 8 poses) is drawn on the ground plane through the sample's pinhole intrinsics with this
//! world's camera mount ([`MOUNT_X`] ahead of the rear axle, [`MOUNT_HEIGHT`] up, no pitch); a
//! sample without intrinsics (a NAVSIM export) gets the bird's-eye view only. Colours: predicted
//! trajectory blue, human green and PDM-Closed magenta (as [`bird_eye`] draws them), focus cell
//! yellow.
//! What it is not: a calibrated NAVSIM camera model (real CAM_F0 extrinsics are not exported).

use crate::camera::{MOUNT_HEIGHT, MOUNT_X};
use crate::geometry::V2;
use crate::plot::{bev_pixel, bird_eye, overlay_grid, side_by_side};
use focusdrive_data::sample::Intrinsics;
use focusdrive_draw::raster::{draw_polyline, draw_rect};
use focusdrive_format::{PatchGrid, Waypoint};
use focusdrive_pdm::scene::Scene;
use image::RgbImage;

/// Colour of the predicted trajectory.
pub const PREDICTED: [u8; 3] = [30, 90, 255];

/// The pixel of an ego-frame ground point `(x, y)` through `k`, when in front of the camera.
fn project(k: &Intrinsics, x: f64, y: f64) -> Option<(f64, f64)> {
    let z = x - MOUNT_X;
    (z > 0.2).then(|| (k.cx + k.focal * -y / z, k.cy + k.focal * MOUNT_HEIGHT / z))
}

/// The prediction picture (module doc): `front` is the stored front image, `grid` its patch grid.
pub fn plan_overlay(
    front: &RgbImage,
    intrinsics: Option<&Intrinsics>,
    grid: &PatchGrid,
    scene: &Scene,
    predicted: &[Waypoint],
    focus_cell: Option<u32>,
) -> RgbImage {
    let mut img = front.clone();
    overlay_grid(&mut img, grid);
    if let Some(b) = focus_cell.and_then(|c| grid.cell_box(c).ok()) {
        draw_rect(&mut img, b.x0, b.y0, b.x1, b.y1, 2.0, [255, 230, 0]);
    }
    if let Some(k) = intrinsics {
        // The path on the ground from the rear axle through every waypoint.
        let pts: Vec<(f64, f64)> = std::iter::once((0.0, 0.0))
            .chain(predicted.iter().map(|w| (w.x, w.y)))
            .filter_map(|(x, y)| project(k, x, y))
            .collect();
        draw_polyline(&mut img, &pts, 3.0, PREDICTED);
    }
    let size = front.height().max(256);
    let mut bev = bird_eye(scene, size);
    let path: Vec<(f64, f64)> = std::iter::once(V2::new(0.0, 0.0))
        .chain(predicted.iter().map(|w| V2::new(w.x, w.y)))
        .map(|p| bev_pixel(size, p))
        .collect();
    draw_polyline(&mut bev, &path, 3.0, PREDICTED);
    side_by_side(&img, &bev)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_ahead_projects_below_the_principal_point_on_the_centre_column() {
        let k = Intrinsics {
            focal: 400.0,
            cx: 256.0,
            cy: 144.0,
        };
        let (u, v) = project(&k, 11.5, 0.0).unwrap();
        assert!((u - 256.0).abs() < 1e-9);
        assert!((v - (144.0 + 400.0 * MOUNT_HEIGHT / 10.0)).abs() < 1e-9);
        assert!(project(&k, 1.0, 0.0).is_none(), "behind the camera");
    }
}
