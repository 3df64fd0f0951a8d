//! The colour map of gaze overlays, alpha blending and the colour bar that prints a scale's
//! ends.
//!
//! What it is: [`ramp`], blue → green → red over a position `t ∈ [0, 1]` on a scale (red and
//! blue linear in `t`, green a tent peaking at the middle), each channel an 8-bit [`level`];
//! [`blend`], a pixel mixed towards a colour with opacity `alpha` (in `f32`, rounded);
//! [`colour_bar`], a vertical bar of the ramp at an image's right edge on a dark backing,
//! the scale's top value printed above it and its bottom value below, left out of images too
//! small to hold it.
//! What it is not: a library of colour maps (one map, not perceptually uniform) or a
//! heat-map renderer: resizing a map to a frame and choosing its scale is the caller's
//! (`focusdrive-train`'s gaze overlay).

use crate::font::{draw_text, GLYPH};
use image::{Rgb, RgbImage};

/// The 8-bit level of `t ∈ [0, 1]`: round(255·clamp(t, 0, 1)).
pub fn level(t: f32) -> u8 {
    (255.0 * t.clamp(0.0, 1.0)).round() as u8
}

/// The colour of a position `t ∈ [0, 1]` on the scale: `[t, 1 − |2t − 1|, 1 − t]` as levels.
pub fn ramp(t: f32) -> [u8; 3] {
    [level(t), level(1.0 - (2.0 * t - 1.0).abs()), level(1.0 - t)]
}

/// Mixes `p` towards `colour`: round(p·(1 − alpha) + colour·alpha) per channel.
pub fn blend(p: &mut Rgb<u8>, colour: [u8; 3], alpha: f32) {
    for (v, c) in p.0.iter_mut().zip(colour) {
        *v = (*v as f32 * (1.0 - alpha) + c as f32 * alpha).round() as u8;
    }
}

/// Draws the colour bar of the scale `lo`..`hi` at the right edge of `img` (module doc): the
/// bar is a fortieth of the width (at least 6 px) wide and three fifths of the height tall,
/// centred vertically, its labels printed with two decimals.
pub fn colour_bar(img: &mut RgbImage, lo: f32, hi: f32) {
    let (width, height) = img.dimensions();
    let labels = [format!("{hi:.2}"), format!("{lo:.2}")];
    let text_w = labels.iter().map(|l| l.len() as u32).max().unwrap_or(0) * GLYPH;
    let bar_w = (width / 40).max(6);
    let bar_h = height * 3 / 5;
    let margin = 4;
    let panel_w = text_w.max(bar_w) + 2 * margin;
    let panel_h = bar_h + 2 * GLYPH + 4 * margin;
    if panel_w + margin > width || panel_h + margin > height {
        return;
    }
    let x0 = width - panel_w - margin;
    let y0 = (height - panel_h) / 2;
    for y in y0..y0 + panel_h {
        for x in x0..x0 + panel_w {
            blend(img.get_pixel_mut(x, y), [0, 0, 0], 0.6);
        }
    }
    let bar_x = x0 + (panel_w - bar_w) / 2;
    let bar_y = y0 + GLYPH + 2 * margin;
    for dy in 0..bar_h {
        // Top = the high end.
        let colour = ramp(1.0 - dy as f32 / (bar_h - 1).max(1) as f32);
        for x in bar_x..bar_x + bar_w {
            img.put_pixel(x, bar_y + dy, Rgb(colour));
        }
    }
    let white = [255, 255, 255];
    let text_x = |label: &str| x0 + (panel_w - label.len() as u32 * GLYPH) / 2;
    draw_text(img, text_x(&labels[0]), y0 + margin, &labels[0], 1, white);
    let below = bar_y + bar_h + margin;
    draw_text(img, text_x(&labels[1]), below, &labels[1], 1, white);
}
