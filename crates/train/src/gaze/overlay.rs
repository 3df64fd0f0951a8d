//! Gaze maps as pictures: the 8-bit map itself and the map blended over its camera frame with
//! a colour bar.
//!
//! What it is: [`gaze_levels`] (level = round(255·Ĝ), the PNG `gaze predict` writes and the
//! metrics read back) and [`gaze_overlay`]: the map resized to the frame (Pillow's bilinear
//! filter, as [`crate::frame::resize_rgb`]), coloured by `focusdrive-draw`'s blue → green → red
//! ramp whose opacity grows with the value (0 transparent, the top of the scale at 70 %), and
//! its colour bar at the right edge printing the values the ends stand for. [`OverlayScale`]
//! says what the ends are: the map's own minimum and maximum (every map looks equally
//! confident; the bar says how strong it really is) or the absolute range 0–1 of Ĝ (maps
//! compare with each other).
//! What it is not: a heatmap renderer for other value ranges.

use crate::frame::resize_rgb;
use focusdrive_draw::colour::{blend, colour_bar, level, ramp};
use image::{GrayImage, Luma, Rgb, RgbImage};

/// What the ends of an overlay's colour scale stand for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OverlayScale {
    /// The map's own minimum and maximum.
    #[default]
    Stretch,
    /// Ĝ = 0 and Ĝ = 1.
    Absolute,
}

impl OverlayScale {
    /// The value range `(low, high)` the scale spans for `values` (a flat map: a range of 1
    /// from its value, so that it shows as the bottom of the scale).
    fn range(self, values: &[f32]) -> (f32, f32) {
        match self {
            Self::Absolute => (0.0, 1.0),
            Self::Stretch => {
                let (lo, hi) = values
                    .iter()
                    .filter(|v| v.is_finite())
                    .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
                if lo > hi {
                    (0.0, 1.0)
                } else if hi > lo {
                    (lo, hi)
                } else {
                    (lo, lo + 1.0)
                }
            }
        }
    }
}

/// The map as an 8-bit gray image: level = round(255·clamp(Ĝ, 0, 1)).
pub fn gaze_levels(values: &[f32], (w, h): (usize, usize)) -> GrayImage {
    assert_eq!(values.len(), w * h, "a {w}×{h} map");
    GrayImage::from_fn(w as u32, h as u32, |x, y| {
        Luma([level(values[y as usize * w + x as usize])])
    })
}

/// The `w`×`h` map `values` over `frame` (module doc), the same size as `frame`.
pub fn gaze_overlay(
    frame: &RgbImage,
    values: &[f32],
    (w, h): (usize, usize),
    scale: OverlayScale,
) -> RgbImage {
    assert_eq!(values.len(), w * h, "a {w}×{h} map");
    let (lo, hi) = scale.range(values);
    // The position on the scale, as a one-channel image resized to the frame.
    let positions = RgbImage::from_fn(w as u32, h as u32, |x, y| {
        let t = (values[y as usize * w + x as usize] - lo) / (hi - lo);
        Rgb([level(t), 0, 0])
    });
    let positions = resize_rgb(&positions, frame.dimensions());
    let mut out = frame.clone();
    for (p, q) in out.pixels_mut().zip(positions.pixels()) {
        let t = q.0[0] as f32 / 255.0;
        blend(p, ramp(t), 0.7 * t);
    }
    colour_bar(&mut out, lo, hi);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 16×16 map, zero but for a 4×4 block of `peak` around its centre.
    fn map_with_peak(peak: f32) -> Vec<f32> {
        let mut v = vec![0.0; 16 * 16];
        for y in 6..10 {
            for x in 6..10 {
                v[y * 16 + x] = peak;
            }
        }
        v
    }

    #[test]
    fn levels_round_and_clamp() {
        let img = gaze_levels(&[0.0, 0.5, 1.2, -0.1], (2, 2));
        assert_eq!(img.as_raw(), &vec![0, 128, 255, 0]);
    }

    #[test]
    fn a_weak_map_looks_weak_on_the_absolute_scale_only() {
        let frame = RgbImage::from_pixel(320, 180, Rgb([0, 0, 0]));
        let weak = map_with_peak(0.1);
        let centre = |img: &RgbImage| img.get_pixel(160, 90).0[0];
        let stretched = gaze_overlay(&frame, &weak, (16, 16), OverlayScale::Stretch);
        let absolute = gaze_overlay(&frame, &weak, (16, 16), OverlayScale::Absolute);
        assert!(centre(&stretched) > 100, "{}", centre(&stretched));
        assert!(centre(&absolute) < 10, "{}", centre(&absolute));
        assert_eq!(stretched.dimensions(), frame.dimensions());
    }

    #[test]
    fn the_colour_bar_runs_from_red_at_the_top_to_blue_at_the_bottom() {
        let frame = RgbImage::from_pixel(320, 180, Rgb([0, 0, 0]));
        let img = gaze_overlay(&frame, &[0.0; 256], (16, 16), OverlayScale::Absolute);
        // The bar's column: the right edge's panel, centred.
        let x = (0..320)
            .rev()
            .find(|&x| img.get_pixel(x, 90).0[1] > 0)
            .expect("bar");
        let column: Vec<[u8; 3]> = (0..180).map(|y| img.get_pixel(x, y).0).collect();
        let top = column
            .iter()
            .position(|c| c[0] == 255 && c[2] == 0)
            .expect("red top");
        let bottom = column
            .iter()
            .rposition(|c| c[2] == 255 && c[0] == 0)
            .expect("blue end");
        assert!(top < 90 && bottom > 90, "{top} {bottom}");
    }

    #[test]
    fn a_frame_too_small_for_the_bar_gets_none() {
        let frame = RgbImage::from_pixel(20, 20, Rgb([10, 10, 10]));
        let img = gaze_overlay(&frame, &[0.0; 4], (2, 2), OverlayScale::Absolute);
        assert!(img.pixels().all(|p| p.0 == [10, 10, 10]));
    }
}
