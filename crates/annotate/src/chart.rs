//! The statistics as a PNG bar chart.
//!
//! What it is: horizontal bars (percent of the whole, 0–100) for the share of scenes
//! annotated, the categories of Table 6, the candidate sources and the decelerating plans,
//! each labelled with its name, percentage and count, drawn with `focusdrive-draw`'s
//! rectangles and 8×8 bitmap font at twice its size (with Greek and Latin-1 glyphs, for
//! labels such as κ). Our own small raster code rather than a plotting library: a plotting
//! crate needs system fonts to print a label.
//! What it is not: an interactive chart (the stats page shows the tables beside it).

use crate::stats::{Share, Statistics};
use focusdrive_draw::font::{draw_text_in, Charset, GLYPH};
use focusdrive_draw::raster;
use image::{Rgb, RgbImage};

const SCALE: u32 = 2;
/// Side of one character, px.
const CHAR: u32 = GLYPH * SCALE;
const WIDTH: u32 = 960;
const MARGIN: u32 = 24;
const LABEL_W: u32 = 27 * CHAR;
const BAR_W: u32 = WIDTH - LABEL_W - 2 * MARGIN - 16 * CHAR;
const ROW_H: u32 = 28;
const BACKGROUND: [u8; 3] = [250, 250, 247];
const INK: [u8; 3] = [30, 30, 34];
const TRACK: [u8; 3] = [225, 225, 220];
const SECTION_COLOURS: [[u8; 3]; 4] = [
    [60, 110, 170],
    [200, 120, 40],
    [70, 150, 90],
    [150, 70, 130],
];

/// Fills the `w`×`h` rectangle with its top-left corner at `(x, y)`.
fn fill_rect(img: &mut RgbImage, x: u32, y: u32, w: u32, h: u32, colour: [u8; 3]) {
    let (x0, y0) = (f64::from(x), f64::from(y));
    raster::fill_rect(img, x0, y0, x0 + f64::from(w), y0 + f64::from(h), colour);
}

/// Draws `text` with its top-left corner at `(x, y)`.
fn draw_text(img: &mut RgbImage, x: u32, y: u32, text: &str, colour: [u8; 3]) {
    draw_text_in(img, x, y, text, SCALE, colour, Charset::WithGreekAndLatin1);
}

fn rows(stats: &Statistics) -> Vec<(String, Vec<&Share>)> {
    vec![
        (
            format!("Focus annotations ({} scenes screened)", stats.scenes),
            vec![&stats.annotated],
        ),
        (
            format!("Object category ({} labels)", stats.annotated.count),
            stats.categories.iter().collect(),
        ),
        ("Candidate source".into(), stats.sources.iter().collect()),
        ("Recorded plan".into(), vec![&stats.decelerating]),
    ]
}

/// The chart of `stats` as an image.
pub fn render(stats: &Statistics) -> RgbImage {
    let sections = rows(stats);
    let n_rows: u32 = sections.iter().map(|(_, r)| r.len() as u32).sum();
    let height = 2 * MARGIN + CHAR + 8 + sections.len() as u32 * (CHAR + 12) + n_rows * ROW_H;
    let mut img = RgbImage::from_pixel(WIDTH, height, Rgb(BACKGROUND));
    let mut y = MARGIN;
    draw_text(
        &mut img,
        MARGIN,
        y,
        &format!("Driving-focus annotations: {}", stats.split),
        INK,
    );
    y += CHAR + 8;
    for (k, (title, shares)) in sections.iter().enumerate() {
        y += 6;
        draw_text(&mut img, MARGIN, y, title, SECTION_COLOURS[k]);
        y += CHAR + 6;
        for s in shares {
            let label: String = s.label.chars().take(26).collect();
            draw_text(&mut img, MARGIN, y + 4, &label, INK);
            let x = MARGIN + LABEL_W;
            fill_rect(&mut img, x, y + 2, BAR_W, ROW_H - 8, TRACK);
            let p = s.percent.unwrap_or(0.0).clamp(0.0, 100.0);
            let w = (p / 100.0 * BAR_W as f64).round() as u32;
            fill_rect(&mut img, x, y + 2, w, ROW_H - 8, SECTION_COLOURS[k]);
            let value = match s.percent {
                Some(p) => format!("{p:6.2}% ({})", s.count),
                None => format!("   -   ({})", s.count),
            };
            draw_text(&mut img, x + BAR_W + CHAR, y + 4, &value, INK);
            y += ROW_H;
        }
    }
    img
}

/// The chart as PNG bytes.
pub fn render_png(stats: &Statistics) -> Vec<u8> {
    let mut bytes = std::io::Cursor::new(Vec::new());
    // Encoding an in-memory RGB image into a Vec cannot fail.
    let _ =
        image::DynamicImage::ImageRgb8(render(stats)).write_to(&mut bytes, image::ImageFormat::Png);
    bytes.into_inner()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::Agreement;

    /// Statistics with every kind of row: a missing percentage, labels with Greek and
    /// Latin-1 letters, a label longer than its column.
    fn statistics() -> Statistics {
        let share = |label: &str, count: usize, percent: Option<f64>| Share {
            key: label.to_lowercase(),
            label: label.into(),
            count,
            percent,
        };
        Statistics {
            split: "navtest (κ review)".into(),
            scenes: 240,
            queued: 180,
            decided: 150,
            annotated: share("annotated", 132, Some(55.0)),
            categories: vec![
                share("traffic light", 40, Some(30.303)),
                share("vulnerable road user (piéton)", 21, Some(15.909)),
                share("lead vehicle", 71, Some(53.788)),
                share("other", 0, Some(0.0)),
            ],
            sources: vec![
                share("risk", 90, Some(68.18)),
                share("traffic control", 42, Some(31.82)),
            ],
            decelerating: share("decelerating", 0, None),
            speed_actions: Vec::new(),
            agreement: Agreement {
                pairs: 0,
                decision_kappa: None,
                both_accepted: 0,
                category_kappa: None,
                median_cell_distance: None,
            },
        }
    }

    /// The chart equals, pixel for pixel, the one its own glyph and rectangle code drew
    /// before it used `focusdrive-draw` (`tests/fixtures/stats_chart.png`, commit 6e91d9b).
    #[test]
    fn the_chart_is_drawn_as_before() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/stats_chart.png"
        );
        let want = image::open(path).expect("fixture").to_rgb8();
        let img = render(&statistics());
        assert_eq!(img.dimensions(), want.dimensions());
        let differing = img
            .pixels()
            .zip(want.pixels())
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(differing, 0, "pixels differing from the fixture");
    }
}
