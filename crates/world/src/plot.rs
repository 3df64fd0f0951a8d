//! Pictures for people: the bird's-eye plot of a PDM scene and camera overlays.
//!
//! What it is: a bird's-eye view of a PDM scene (`focusdrive-pdm`'s [`Scene`]) in the ego
//! frame at t0, ego heading up — roadblocks and the intersection filled, lanes outlined,
//! red-light connectors in red, objects at t0 as boxes, the ego box, the PDM centreline, the
//! PDM-Closed reference (a wide magenta band) under the logged human trajectory (a narrow
//! green line with a dot every 0.5 s), so that both show where they coincide — plus overlays
//! for the camera image (the merged patch grid, the focus box and its cell) and
//! [`scene_sheet`], camera and plot side by side with a [`LEGEND`].
//! What it is not: a plotting library; scales and colours are fixed.

use crate::geometry::{box_corners, Pose, V2};
use crate::sim::{EGO_FRONT, EGO_REAR, EGO_REAR_AXLE_TO_CENTRE, EGO_WIDTH};
use focusdrive_draw::font::{draw_text, GLYPH};
use focusdrive_draw::raster::{draw_polyline, draw_rect, fill_polygon};
use focusdrive_format::PatchGrid;
use focusdrive_pdm::scene::{MapLayer, ObjectType, Scene};
use image::{Rgb, RgbImage};

/// Colour of the logged human trajectory.
pub const HUMAN_COLOUR: [u8; 3] = [30, 160, 60];
/// Colour of the PDM-Closed reference.
pub const PDM_CLOSED_COLOUR: [u8; 3] = [200, 40, 200];
/// Colour of the focus object's box.
pub const FOCUS_COLOUR: [u8; 3] = [255, 40, 40];
/// Colour of the focus object's merged patch cell.
pub const FOCUS_CELL_COLOUR: [u8; 3] = [255, 230, 0];
/// Width of the PDM-Closed band, px (wider than the human line drawn over it).
const PDM_CLOSED_WIDTH: f64 = 7.0;
/// Width of the human line, px.
const HUMAN_WIDTH: f64 = 2.5;

/// How a legend entry is marked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    /// A line of the given width, px.
    Line(u32),
    /// A box outline.
    Box,
}

/// The legend of [`scene_sheet`]: label, colour, mark.
pub const LEGEND: [(&str, [u8; 3], Mark); 4] = [
    ("human (logged)", HUMAN_COLOUR, Mark::Line(3)),
    ("PDM-Closed", PDM_CLOSED_COLOUR, Mark::Line(7)),
    ("focus object", FOCUS_COLOUR, Mark::Box),
    ("focus cell", FOCUS_CELL_COLOUR, Mark::Box),
];

/// Draws `entries` in a white box with its top-left corner at (`x`, `y`).
pub fn legend(img: &mut RgbImage, x: u32, y: u32, entries: &[(&str, [u8; 3], Mark)]) {
    let row = GLYPH + 6;
    let swatch = 22;
    let text_w = entries
        .iter()
        .map(|e| e.0.chars().count() as u32)
        .max()
        .unwrap_or(0)
        * GLYPH;
    let (w, h) = (swatch + 12 + text_w, entries.len() as u32 * row + 6);
    let (x0, y0, x1, y1) = (x as f64, y as f64, (x + w) as f64, (y + h) as f64);
    fill_polygon(
        img,
        &[(x0, y0), (x1, y0), (x1, y1), (x0, y1)],
        [255, 255, 255],
    );
    draw_rect(img, x0, y0, x1, y1, 1.0, [120, 120, 120]);
    for (i, (label, colour, mark)) in entries.iter().enumerate() {
        let top = y + 5 + i as u32 * row;
        let mid = top as f64 + GLYPH as f64 / 2.0;
        let (sx0, sx1) = (x0 + 5.0, x0 + 5.0 + swatch as f64);
        match mark {
            Mark::Line(width) => {
                draw_polyline(img, &[(sx0, mid), (sx1, mid)], *width as f64, *colour)
            }
            Mark::Box => draw_rect(
                img,
                sx0,
                top as f64,
                sx1,
                (top + GLYPH) as f64,
                2.0,
                *colour,
            ),
        }
        draw_text(img, x + swatch + 10, top, label, 1, [20, 20, 20]);
    }
}

/// The picture of `world show`: the camera image (with its overlays) and the bird's-eye plot
/// of `scene` side by side, the plot at least 400 px tall, the [`LEGEND`] in the plot's
/// top-left corner.
pub fn scene_sheet(camera: &RgbImage, scene: &Scene) -> RgbImage {
    let bev = bird_eye(scene, camera.height().max(400));
    let mut sheet = side_by_side(camera, &bev);
    legend(&mut sheet, camera.width() + 6, 6, &LEGEND);
    sheet
}

/// Metres shown behind the ego.
const BEHIND: f64 = 15.0;
/// Metres shown ahead of the ego.
const AHEAD: f64 = 60.0;

/// The pixel of ego-frame point `p` (x forward, y left, m) in a [`bird_eye`] plot of `size`
/// pixels: forward up, left to the left.
pub fn bev_pixel(size: u32, p: V2) -> (f64, f64) {
    let scale = size as f64 / (BEHIND + AHEAD);
    (size as f64 / 2.0 - p.y * scale, (AHEAD - p.x) * scale)
}

/// The bird's-eye plot of `scene`, `size` × `size` pixels.
pub fn bird_eye(scene: &Scene, size: u32) -> RgbImage {
    let mut img = RgbImage::from_pixel(size, size, Rgb([236, 236, 230]));
    let ego = Pose::new(scene.ego.x, scene.ego.y, scene.ego.heading);
    let px_ego = |p: V2| bev_pixel(size, p);
    let px = |x: f64, y: f64| px_ego(ego.relative(Pose::new(x, y, 0.0)).pos());
    let ring = |pts: &[focusdrive_pdm::geometry::Point2]| {
        pts.iter().map(|p| px(p.x, p.y)).collect::<Vec<_>>()
    };
    for m in scene.map.iter().filter(|m| m.layer.is_drivable()) {
        let colour = if m.layer == MapLayer::Intersection {
            [170, 170, 172]
        } else {
            [190, 190, 192]
        };
        fill_polygon(&mut img, &ring(&m.polygon), colour);
    }
    for m in scene.map.iter().filter(|m| m.layer.is_lane()) {
        let mut r = ring(&m.polygon);
        if let Some(&first) = r.first() {
            r.push(first);
        }
        let colour = if scene.route_lane_ids.contains(&m.token) {
            [120, 150, 200]
        } else {
            [150, 150, 150]
        };
        draw_polyline(&mut img, &r, 1.0, colour);
    }
    if let Some(f) = scene.frames.first() {
        for red in &f.red_lights {
            let mut r = ring(&red.polygon);
            if let Some(&first) = r.first() {
                r.push(first);
            }
            draw_polyline(&mut img, &r, 2.0, [220, 30, 30]);
        }
        for o in &f.objects {
            let colour = match o.kind {
                ObjectType::Vehicle => [60, 90, 170],
                ObjectType::Pedestrian => [230, 120, 20],
                ObjectType::Bicycle => [40, 160, 70],
                _ => [110, 110, 110],
            };
            let c = box_corners(Pose::new(o.x, o.y, o.heading), o.length, o.width);
            fill_polygon(
                &mut img,
                &c.iter().map(|p| px(p.x, p.y)).collect::<Vec<_>>(),
                colour,
            );
        }
    }
    let centerline: Vec<(f64, f64)> = scene.centerline.iter().map(|p| px(p.x, p.y)).collect();
    draw_polyline(&mut img, &centerline, 1.0, [250, 250, 250]);
    let closed: Vec<(f64, f64)> = scene.pdm_closed.iter().map(|p| px(p.x, p.y)).collect();
    draw_polyline(&mut img, &closed, PDM_CLOSED_WIDTH, PDM_CLOSED_COLOUR);
    if let Some(h) = &scene.human {
        let mut pts = vec![px_ego(V2::default())];
        pts.extend(h.iter().map(|p| px_ego(V2::new(p.x, p.y))));
        draw_polyline(&mut img, &pts, HUMAN_WIDTH, HUMAN_COLOUR);
        for p in &pts[1..] {
            fill_polygon(
                &mut img,
                &[
                    (p.0 - 3.0, p.1 - 3.0),
                    (p.0 + 3.0, p.1 - 3.0),
                    (p.0 + 3.0, p.1 + 3.0),
                    (p.0 - 3.0, p.1 + 3.0),
                ],
                HUMAN_COLOUR,
            );
        }
    }
    let ego_box = box_corners(
        Pose::new(EGO_REAR_AXLE_TO_CENTRE, 0.0, 0.0),
        EGO_FRONT + EGO_REAR,
        EGO_WIDTH,
    );
    let mut r: Vec<(f64, f64)> = ego_box.iter().map(|&p| px_ego(p)).collect();
    r.push(r[0]);
    draw_polyline(&mut img, &r, 2.0, [10, 10, 10]);
    img
}

/// Draws the merged patch grid of `grid` over an image of the grid's original size.
pub fn overlay_grid(img: &mut RgbImage, grid: &PatchGrid) {
    let (w, h) = (img.width(), img.height());
    let shade = |p: &mut Rgb<u8>| {
        for c in p.0.iter_mut() {
            *c = ((*c as u16 * 3 + 255) / 4) as u8;
        }
    };
    for c in 1..grid.cols {
        let x = (c as f64 * w as f64 / grid.cols as f64).floor() as u32;
        for y in 0..h {
            shade(img.get_pixel_mut(x.min(w - 1), y));
        }
    }
    for r in 1..grid.rows {
        let y = (r as f64 * h as f64 / grid.rows as f64).floor() as u32;
        for x in 0..w {
            shade(img.get_pixel_mut(x, y.min(h - 1)));
        }
    }
}

/// Draws a focus: its box (red) and the outline of its merged cell (yellow).
pub fn overlay_focus(img: &mut RgbImage, image_box: [f64; 4], grid: &PatchGrid, cell: u32) {
    let [u0, v0, u1, v1] = image_box;
    draw_rect(img, u0, v0, u1, v1, 2.0, FOCUS_COLOUR);
    if let Ok(b) = grid.cell_box(cell) {
        draw_rect(img, b.x0, b.y0, b.x1, b.y1, 2.0, FOCUS_CELL_COLOUR);
    }
}

/// Places `left` and `right` side by side on a white canvas, top-aligned.
pub fn side_by_side(left: &RgbImage, right: &RgbImage) -> RgbImage {
    let (w, h) = (
        left.width() + right.width(),
        left.height().max(right.height()),
    );
    let mut out = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    for (x, y, p) in left.enumerate_pixels() {
        out.put_pixel(x, y, *p);
    }
    for (x, y, p) in right.enumerate_pixels() {
        out.put_pixel(x + left.width(), y, *p);
    }
    out
}
