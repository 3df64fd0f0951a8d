//! Raster kernels: filled polygons and rectangles, thick line segments and polylines,
//! rectangle outlines.
//!
//! What it is: scanline filling of polygons (even-odd rule, a pixel is inside when its
//! centre is), thick segments as filled quads, on an `image::RgbImage`, with coordinates in
//! pixels (x right, y down); pixels off the image are skipped. Text is [`crate::font`]'s.
//! What it is not: anti-aliased drawing, clipping paths or blending (see [`crate::colour`]).

use image::{Rgb, RgbImage};

/// Fills a polygon given in pixel coordinates.
pub fn fill_polygon(img: &mut RgbImage, pts: &[(f64, f64)], colour: [u8; 3]) {
    if pts.len() < 3 {
        return;
    }
    let (w, h) = (img.width() as i64, img.height() as i64);
    let y_min = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let y_max = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    if !y_min.is_finite() || !y_max.is_finite() {
        return;
    }
    let r0 = ((y_min - 0.5).ceil() as i64).max(0);
    let r1 = ((y_max - 0.5).floor() as i64).min(h - 1);
    let mut xs: Vec<f64> = Vec::new();
    for row in r0..=r1 {
        let yc = row as f64 + 0.5;
        xs.clear();
        for i in 0..pts.len() {
            let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
            if (a.1 <= yc) != (b.1 <= yc) {
                xs.push(a.0 + (yc - a.1) / (b.1 - a.1) * (b.0 - a.0));
            }
        }
        xs.sort_by(f64::total_cmp);
        for pair in xs.chunks_exact(2) {
            let c0 = ((pair[0] - 0.5).ceil() as i64).max(0);
            let c1 = ((pair[1] - 0.5).ceil() as i64).min(w);
            for col in c0..c1 {
                img.put_pixel(col as u32, row as u32, Rgb(colour));
            }
        }
    }
}

/// Fills the axis-aligned rectangle `[x0, x1] × [y0, y1]` (the pixels whose centres are
/// inside: with whole-number corners, columns `x0..x1` of rows `y0..y1`).
pub fn fill_rect(img: &mut RgbImage, x0: f64, y0: f64, x1: f64, y1: f64, colour: [u8; 3]) {
    fill_polygon(img, &[(x0, y0), (x1, y0), (x1, y1), (x0, y1)], colour);
}

/// Draws a segment of `width` pixels as a filled quad.
pub fn draw_segment(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), width: f64, colour: [u8; 3]) {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len = dx.hypot(dy);
    if len < 1e-9 {
        return;
    }
    let (nx, ny) = (-dy / len * width / 2.0, dx / len * width / 2.0);
    fill_polygon(
        img,
        &[
            (a.0 + nx, a.1 + ny),
            (b.0 + nx, b.1 + ny),
            (b.0 - nx, b.1 - ny),
            (a.0 - nx, a.1 - ny),
        ],
        colour,
    );
}

/// Draws a polyline of `width` pixels.
pub fn draw_polyline(img: &mut RgbImage, pts: &[(f64, f64)], width: f64, colour: [u8; 3]) {
    for w in pts.windows(2) {
        draw_segment(img, w[0], w[1], width, colour);
    }
}

/// Draws the outline of the axis-aligned rectangle `[x0, x1] × [y0, y1]`.
pub fn draw_rect(
    img: &mut RgbImage,
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
    thickness: f64,
    colour: [u8; 3],
) {
    let ring = [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)];
    draw_polyline(img, &ring, thickness, colour);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fill_counts_pixel_centres() {
        let mut img = RgbImage::new(10, 10);
        fill_polygon(
            &mut img,
            &[(2.0, 2.0), (6.0, 2.0), (6.0, 5.0), (2.0, 5.0)],
            [255, 0, 0],
        );
        let n = img.pixels().filter(|p| p.0 == [255, 0, 0]).count();
        assert_eq!(n, 12);
        assert_eq!(img.get_pixel(2, 2).0, [255, 0, 0]);
        assert_eq!(img.get_pixel(6, 2).0, [0, 0, 0]);
    }

    #[test]
    fn a_rectangle_with_whole_corners_fills_its_columns_and_rows_and_clips() {
        let mut img = RgbImage::new(10, 10);
        fill_rect(&mut img, 7.0, 1.0, 12.0, 3.0, [0, 255, 0]);
        let inked: Vec<(u32, u32)> = img
            .enumerate_pixels()
            .filter(|p| p.2 .0 == [0, 255, 0])
            .map(|p| (p.0, p.1))
            .collect();
        assert_eq!(inked, vec![(7, 1), (8, 1), (9, 1), (7, 2), (8, 2), (9, 2)]);
        // Zero width: nothing.
        fill_rect(&mut img, 3.0, 5.0, 3.0, 8.0, [0, 0, 255]);
        assert!(img.pixels().all(|p| p.0 != [0, 0, 255]));
    }
}
