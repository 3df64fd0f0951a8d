//! The pictures' inputs, apart from the assertions: the fixtures were drawn by exactly these
//! functions, run against the drawing code before it moved into this crate.

use focusdrive_draw::chart::{Bar, LinePlot, Panel, PanelKind, Series, PALETTE};
use focusdrive_draw::font::draw_text;
use focusdrive_draw::raster::{draw_polyline, draw_rect, draw_segment, fill_polygon};
use image::{Rgb, RgbImage};

/// A frame with structure in every channel, so that a blend over it is visible everywhere.
pub fn frame(w: u32, h: u32) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        Rgb([
            (x * 255 / w) as u8,
            (y * 255 / h) as u8,
            ((x + y) % 97) as u8 + 60,
        ])
    })
}

/// Every raster kernel and the font (scale 1 and 2, a character outside Basic Latin, text
/// running off the image).
pub fn primitives() -> RgbImage {
    let mut img = RgbImage::from_pixel(200, 120, Rgb([250, 250, 247]));
    fill_polygon(
        &mut img,
        &[(10.3, 12.7), (80.2, 20.1), (60.5, 90.9), (15.0, 70.0)],
        [200, 40, 40],
    );
    // A self-intersecting polygon: the even-odd rule leaves its middle empty.
    fill_polygon(
        &mut img,
        &[(120.0, 30.0), (180.0, 80.0), (180.0, 30.0), (120.0, 80.0)],
        [60, 145, 85],
    );
    draw_segment(&mut img, (100.0, 10.0), (190.0, 100.0), 3.5, [40, 40, 200]);
    draw_polyline(
        &mut img,
        &[(100.0, 110.0), (130.0, 60.0), (160.0, 105.0), (195.0, 65.0)],
        1.0,
        [40, 160, 60],
    );
    draw_rect(&mut img, 5.5, 5.5, 195.5, 115.5, 2.0, [20, 20, 20]);
    draw_text(&mut img, 12, 98, "FocusDrive 0.1 κ", 1, [30, 30, 34]);
    draw_text(&mut img, 110, 20, "Ab?", 2, [150, 65, 130]);
    draw_text(&mut img, 180, 108, "WW", 2, [255, 0, 0]);
    img
}

fn series(label: &str, colour: usize, f: impl Fn(f64) -> f64, n: usize) -> Series {
    Series {
        label: label.into(),
        points: (0..n).map(|i| (i as f64 + 1.0, f(i as f64))).collect(),
        colour: PALETTE[colour],
    }
}

/// Two smoothed step lines (one with a gap and a lone point) under a dashed reference.
pub fn steps_panel() -> Panel {
    let mut gappy = series("seed 2", 1, |x| 0.6 - 0.2 * (x * 0.7).cos(), 40);
    gappy.points[10].1 = f64::NAN;
    gappy.points[12].1 = f64::NAN;
    gappy.points[20].1 = f64::INFINITY;
    Panel {
        title: "GRPO: sampled mean reward per step".into(),
        kind: PanelKind::Lines(LinePlot {
            reference: Some(("SFT greedy PDMS".into(), 0.55)),
            ..LinePlot::steps(
                vec![
                    series("seed 1", 0, |x| 0.4 + 0.01 * x + 0.05 * (x * 1.3).sin(), 40),
                    gappy,
                ],
                "sampled mean reward",
            )
        }),
    }
}

/// An unsmoothed line over a real-valued x with small values (exponent labels).
pub fn line_plot() -> Panel {
    Panel {
        title: "KL to the reference".into(),
        kind: PanelKind::Lines(LinePlot {
            series: vec![
                Series {
                    label: "kl".into(),
                    points: (0..25)
                        .map(|i| (0.25 * i as f64, 1e-3 * (1.0 + (i as f64 * 0.4).sin())))
                        .collect(),
                    colour: PALETTE[3],
                },
                series("flat", 5, |_| 1.5e-3, 3),
            ],
            x_label: "epoch".into(),
            y_label: "KL".into(),
            integer_x: false,
            smooth: 0,
            reference: None,
        }),
    }
}

/// Differences with intervals: positive, negative, no interval, no value, a long label.
pub fn bars_panel() -> Panel {
    let bar = |label: &str, value: f64, lo: f64, hi: f64, c: usize| Bar {
        label: label.into(),
        value,
        lo,
        hi,
        colour: PALETTE[c],
    };
    Panel {
        title: "Table 4: RFT - SFT, PDMS points".into(),
        kind: PanelKind::Bars(vec![
            bar("GRPO", 3.2, 1.1, 5.4, 0),
            bar("EPDMS reward", -1.4, -2.9, 0.3, 1),
            bar("no CI", 2.0, f64::NAN, f64::NAN, 2),
            bar("none", f64::NAN, -0.5, 0.5, 3),
            bar("a label far too long for its bar", 0.7, 0.2, 1.2, 4),
        ]),
    }
}

/// A histogram with values outside its range and a NaN.
pub fn histogram_panel() -> Panel {
    Panel {
        title: "per-scene EP".into(),
        kind: PanelKind::Histogram {
            values: (0..60)
                .map(|i| ((i * 37) % 101) as f64 / 90.0 - 0.05)
                .chain([f64::NAN, 2.0, -1.0])
                .collect(),
            bins: 12,
            range: (0.0, 1.0),
            colour: PALETTE[2],
        },
    }
}

/// Every kind of panel in a grid two wide, with an empty panel (frame and title only).
pub fn grid() -> Vec<Panel> {
    vec![
        steps_panel(),
        bars_panel(),
        histogram_panel(),
        Panel {
            title: "empty".into(),
            kind: PanelKind::Lines(LinePlot::steps(Vec::new(), "nothing")),
        },
        line_plot(),
    ]
}
