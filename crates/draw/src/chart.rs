//! Small raster charts for training logs and evaluations: line panels (GRPO's reward and KL
//! curves) and histogram panels (`plan eval`'s per-scene sub-scores).
//!
//! What it is: panels stacked in a grid on one `RgbImage`, each with a title, its value range
//! printed at the axis ends, and (for lines) a legend, drawn with [`crate::raster`]'s kernels
//! and [`crate::font`]'s bitmap font. Non-finite values are left out (a line breaks there); an empty series
//! leaves its panel with only its frame and title.
//! Line panels label their axes (x under the axis, y above the plot area), put ticks at 1-2-5
//! steps (whole numbers for steps), can draw a centred moving average thick over the raw line
//! (and say so above the plot) and a dashed reference level; bar panels draw values with
//! interval whiskers from a zero line. [`plot_area`] says where a panel's plot area lies.
//! What it is not: a plotting library (no anti-aliasing, no log scales).

use crate::font::{draw_text, GLYPH};
use crate::raster::{draw_polyline, draw_rect, fill_rect};
use image::{Rgb, RgbImage};

/// A panel's width in pixels.
pub const PANEL_W: u32 = 480;
/// A panel's height in pixels.
pub const PANEL_H: u32 = 260;
const PAD: u32 = 14;
const LEFT: u32 = 64;
/// The background of every panel.
pub const BACKGROUND: [u8; 3] = [250, 250, 247];
/// Text, ticks, zero lines and reference levels.
pub const INK: [u8; 3] = [30, 30, 34];
const FRAME: [u8; 3] = [170, 170, 165];

/// Colours for successive series or panels.
pub const PALETTE: [[u8; 3]; 6] = [
    [50, 100, 170],
    [200, 110, 40],
    [60, 145, 85],
    [150, 65, 130],
    [120, 120, 40],
    [40, 140, 150],
];

/// One line of a line panel: `(x, y)` points in order of x.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// The points.
    pub points: Vec<(f64, f64)>,
    /// Line colour.
    pub colour: [u8; 3],
}

/// A line panel: series over a shared x axis, with axis labels, optionally each series'
/// centred moving average drawn thick over its raw line (the raw line then in
/// [`raw_shade`]; a note above the plot says `thick: moving mean of N steps`) and a dashed
/// horizontal reference level (e.g. the SFT model's score under a GRPO curve).
#[derive(Debug, Clone, Default)]
pub struct LinePlot {
    /// The lines.
    pub series: Vec<Series>,
    /// What x is (printed under the axis), e.g. `step`.
    pub x_label: String,
    /// What y is (printed above the plot area).
    pub y_label: String,
    /// Whether x takes whole numbers only (steps): the ticks are then integers.
    pub integer_x: bool,
    /// Window of the centred moving average drawn over each line ([`moving_average`]; ≤ 1:
    /// none).
    pub smooth: usize,
    /// A horizontal reference level `(label, y)`, dashed.
    pub reference: Option<(String, f64)>,
}

impl LinePlot {
    /// Lines over integer steps, smoothed over about a tenth of their length (at least 3
    /// points) when they are long enough to need it.
    pub fn steps(series: Vec<Series>, y_label: &str) -> Self {
        let n = series.iter().map(|s| s.points.len()).max().unwrap_or(0);
        Self {
            series,
            x_label: "step".into(),
            y_label: y_label.into(),
            integer_x: true,
            smooth: if n >= 10 { (n / 10).max(3) } else { 0 },
            reference: None,
        }
    }
}

/// The centred moving average of `points`' y over the `window / 2` points either side of each
/// (`2·(window / 2) + 1` points, fewer at the ends; NaNs left out of each window; a window
/// without a finite value gives NaN).
pub fn moving_average(points: &[(f64, f64)], window: usize) -> Vec<(f64, f64)> {
    let half = window / 2;
    (0..points.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(points.len()));
            let finite: Vec<f64> = points[a..b]
                .iter()
                .map(|p| p.1)
                .filter(|v| v.is_finite())
                .collect();
            let y = if finite.is_empty() {
                f64::NAN
            } else {
                finite.iter().sum::<f64>() / finite.len() as f64
            };
            (points[i].0, y)
        })
        .collect()
}

/// Tick positions over `[lo, hi]`: about five at a 1-2-5 step (whole numbers when `integer`).
fn ticks(lo: f64, hi: f64, integer: bool) -> Vec<f64> {
    let span = (hi - lo).max(1e-12);
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let mut step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    if integer {
        step = step.max(1.0).round();
    }
    let first = (lo / step).ceil() * step;
    (0..)
        .map(|k| first + k as f64 * step)
        .take_while(|t| *t <= hi + 1e-9 * span)
        .take(12)
        .collect()
}

/// The shade a raw line is drawn in under its moving average: `colour` mixed half-way with the
/// background.
pub fn raw_shade(colour: [u8; 3]) -> [u8; 3] {
    let mix = |c: u8, b: u8| ((u16::from(c) + u16::from(b)) / 2) as u8;
    [
        mix(colour[0], BACKGROUND[0]),
        mix(colour[1], BACKGROUND[1]),
        mix(colour[2], BACKGROUND[2]),
    ]
}

/// One bar of a bar panel: a value with its interval (NaN ends: no whisker).
#[derive(Debug, Clone)]
pub struct Bar {
    /// The label under the bar (short: it is printed at the bar's width).
    pub label: String,
    /// The bar's height.
    pub value: f64,
    /// The interval's lower end.
    pub lo: f64,
    /// The interval's upper end.
    pub hi: f64,
    /// Bar colour.
    pub colour: [u8; 3],
}

/// What a panel draws.
#[derive(Debug, Clone)]
pub enum PanelKind {
    /// Bars from a zero line, each with its interval as a whisker (differences with their
    /// 95 % intervals); the value range spans every bar, whisker and 0.
    Bars(Vec<Bar>),
    /// Lines over a shared x axis.
    Lines(LinePlot),
    /// A histogram of `values` in `bins` equal bins over `[lo, hi]` (values outside are clamped
    /// into the end bins).
    Histogram {
        /// The values.
        values: Vec<f64>,
        /// Number of bins (≥ 1).
        bins: usize,
        /// Range.
        range: (f64, f64),
        /// Bar colour.
        colour: [u8; 3],
    },
}

/// One titled panel.
#[derive(Debug, Clone)]
pub struct Panel {
    /// The title, printed above the plot area.
    pub title: String,
    /// What it draws.
    pub kind: PanelKind,
}

/// Draws `panels` in a grid `columns` wide (row-major).
pub fn render(panels: &[Panel], columns: usize) -> RgbImage {
    let columns = columns.clamp(1, panels.len().max(1)) as u32;
    let rows = (panels.len() as u32).div_ceil(columns).max(1);
    let mut img = RgbImage::from_pixel(columns * PANEL_W, rows * PANEL_H, Rgb(BACKGROUND));
    for (i, p) in panels.iter().enumerate() {
        let (cx, cy) = (i as u32 % columns, i as u32 / columns);
        draw_panel(&mut img, cx * PANEL_W, cy * PANEL_H, p);
    }
    img
}

/// The plot area `(x0, y0, x1, y1)` (pixels of the whole picture) of panel `index` of
/// `panels` drawn by [`render`] `columns` wide: a line panel maps its value range (the finite
/// values of its series and its reference level) onto `y1` (lowest) … `y0` (highest), its x
/// range onto `x0` … `x1`.
pub fn plot_area(panels: usize, columns: usize, index: usize) -> (f64, f64, f64, f64) {
    let columns = columns.clamp(1, panels.max(1));
    let (cx, cy) = ((index % columns) as u32, (index / columns) as u32);
    area(cx * PANEL_W, cy * PANEL_H)
}

/// How many pixels of `colour` each row of the plot area `area` (from [`plot_area`]) holds
/// inside its frame, from the top row down: what a check of a drawn picture counts.
pub fn pixels_per_row(img: &RgbImage, area: (f64, f64, f64, f64), colour: [u8; 3]) -> Vec<usize> {
    let (x0, y0, x1, y1) = area;
    let (x0, y0, x1, y1) = (x0 as u32 + 1, y0 as u32 + 1, x1 as u32, y1 as u32);
    (y0..y1.min(img.height()))
        .map(|y| {
            (x0..x1.min(img.width()))
                .filter(|&x| img.get_pixel(x, y).0 == colour)
                .count()
        })
        .collect()
}

/// The plot area of a panel whose top-left corner is `(x, y)`: `(x0, y0, x1, y1)` in pixels.
fn area(x: u32, y: u32) -> (f64, f64, f64, f64) {
    (
        f64::from(x + LEFT),
        f64::from(y + PAD + 2 * GLYPH),
        f64::from(x + PANEL_W - PAD),
        f64::from(y + PANEL_H - PAD - 2 * GLYPH),
    )
}

fn finite_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return None;
    }
    // A flat range still gets a drawable height.
    Some(if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, hi + 0.5)
    })
}

fn label(v: f64) -> String {
    if v != 0.0 && (v.abs() >= 1e4 || v.abs() < 1e-2) {
        format!("{v:.1e}")
    } else {
        format!("{v:.3}")
    }
}

fn draw_panel(img: &mut RgbImage, x: u32, y: u32, panel: &Panel) {
    draw_text(img, x + LEFT, y + PAD / 2, &panel.title, 1, INK);
    let (x0, y0, x1, y1) = area(x, y);
    draw_rect(img, x0, y0, x1, y1, 1.0, FRAME);
    let text_y = y1 as u32 + 4;
    match &panel.kind {
        PanelKind::Lines(plot) => draw_lines(img, x, (x0, y0, x1, y1), plot),
        PanelKind::Bars(bars) => draw_bars(img, x, (x0, y0, x1, y1), bars),
        PanelKind::Histogram {
            values,
            bins,
            range,
            colour,
        } => {
            let counts = histogram(values, *bins, *range);
            let top = counts.iter().copied().max().unwrap_or(0).max(1);
            let bw = (x1 - x0) / counts.len().max(1) as f64;
            for (b, &n) in counts.iter().enumerate() {
                if n == 0 {
                    continue;
                }
                let left = x0 + b as f64 * bw + 1.0;
                let h = (y1 - y0) * n as f64 / top as f64;
                fill_rect(img, left, y1 - h, left + bw - 2.0, y1, *colour);
            }
            draw_text(img, x + 4, y0 as u32, &top.to_string(), 1, INK);
            draw_text(img, x + 4, y1 as u32 - GLYPH, "0", 1, INK);
            draw_text(img, x0 as u32, text_y, &label(range.0), 1, INK);
            let right = label(range.1);
            draw_text(
                img,
                (x1 as u32).saturating_sub(right.len() as u32 * GLYPH),
                text_y,
                &right,
                1,
                INK,
            );
            let n = values.iter().filter(|v| v.is_finite()).count();
            draw_text(
                img,
                x0 as u32 + 10 * GLYPH,
                text_y,
                &format!("n = {n}"),
                1,
                INK,
            );
        }
    }
}

/// Draws a line panel's plot area, ticks, labels and legend (see [`LinePlot`]).
fn draw_lines(img: &mut RgbImage, x: u32, area: (f64, f64, f64, f64), plot: &LinePlot) {
    let (x0, y0, x1, y1) = area;
    let series = &plot.series;
    let xs = finite_range(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    let ys = finite_range(
        series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1))
            .chain(plot.reference.iter().map(|r| r.1)),
    );
    let (Some((xa, xb)), Some((ya, yb))) = (xs, ys) else {
        return;
    };
    let to_px = |(px, py): (f64, f64)| {
        (
            x0 + (px - xa) / (xb - xa) * (x1 - x0),
            y1 - (py - ya) / (yb - ya) * (y1 - y0),
        )
    };
    let draw_runs = |img: &mut RgbImage, points: &[(f64, f64)], colour: [u8; 3], width: f64| {
        // Lines break at non-finite values.
        for run in points
            .split(|p| !(p.0.is_finite() && p.1.is_finite()))
            .filter(|r| !r.is_empty())
        {
            let pts: Vec<(f64, f64)> = run.iter().copied().map(to_px).collect();
            if pts.len() == 1 {
                let (px, py) = pts[0];
                draw_rect(img, px - 1.0, py - 1.0, px + 1.0, py + 1.0, 1.0, colour);
            } else {
                draw_polyline(img, &pts, width, colour);
            }
        }
    };
    if let Some((label, level)) = &plot.reference {
        let (_, py) = to_px((xa, *level));
        let mut px = x0;
        while px < x1 {
            draw_polyline(img, &[(px, py), ((px + 6.0).min(x1), py)], 1.0, INK);
            px += 10.0;
        }
        draw_text(
            img,
            x1 as u32 - (label.len() as u32 + 1) * GLYPH,
            py as u32 - GLYPH - 2,
            label,
            1,
            INK,
        );
    }
    for s in series {
        if plot.smooth > 1 {
            draw_runs(img, &s.points, raw_shade(s.colour), 1.0);
            draw_runs(img, &moving_average(&s.points, plot.smooth), s.colour, 2.0);
        } else {
            draw_runs(img, &s.points, s.colour, 1.5);
        }
    }
    let text_y = y1 as u32 + 4;
    for t in ticks(xa, xb, plot.integer_x) {
        let (px, _) = to_px((t, ya));
        draw_polyline(img, &[(px, y1), (px, y1 + 3.0)], 1.0, INK);
        let l = if plot.integer_x {
            format!("{t:.0}")
        } else {
            label(t)
        };
        let w = l.len() as u32 * GLYPH;
        draw_text(img, (px as u32).saturating_sub(w / 2), text_y, &l, 1, INK);
    }
    for t in ticks(ya, yb, false) {
        let (_, py) = to_px((xa, t));
        draw_polyline(img, &[(x0 - 3.0, py), (x0, py)], 1.0, INK);
        draw_text(
            img,
            x + 4,
            (py as u32).saturating_sub(GLYPH / 2),
            &label(t),
            1,
            INK,
        );
    }
    if !plot.y_label.is_empty() {
        draw_text(img, x + 4, y0 as u32 - GLYPH - 5, &plot.y_label, 1, INK);
    }
    if plot.smooth > 1 && !series.is_empty() {
        // What the thick line is, right-aligned above the plot area.
        let span = 2 * (plot.smooth / 2) + 1;
        let note = format!("thick: moving mean of {span} {}s", plot.x_label);
        draw_text(
            img,
            (x1 as u32).saturating_sub(note.len() as u32 * GLYPH),
            y0 as u32 - GLYPH - 5,
            &note,
            1,
            INK,
        );
    }
    let legend_y = text_y + GLYPH + 4;
    draw_text(
        img,
        x1 as u32 - plot.x_label.len() as u32 * GLYPH,
        legend_y,
        &plot.x_label,
        1,
        INK,
    );
    let mut lx = x0 as u32;
    for s in series {
        fill_rect(
            img,
            f64::from(lx),
            f64::from(legend_y),
            f64::from(lx + GLYPH),
            f64::from(legend_y + GLYPH),
            s.colour,
        );
        draw_text(img, lx + GLYPH + 4, legend_y, &s.label, 1, INK);
        lx += (s.label.len() as u32 + 4) * GLYPH;
    }
}

/// Draws a bar panel's plot area (see [`PanelKind::Bars`]).
fn draw_bars(img: &mut RgbImage, x: u32, area: (f64, f64, f64, f64), bars: &[Bar]) {
    let (x0, y0, x1, y1) = area;
    let Some((lo, hi)) = finite_range(
        bars.iter()
            .flat_map(|b| [b.value, b.lo, b.hi])
            .chain(std::iter::once(0.0)),
    ) else {
        return;
    };
    let to_y = |v: f64| y1 - (v - lo) / (hi - lo) * (y1 - y0);
    let zero = to_y(0.0);
    draw_polyline(img, &[(x0, zero), (x1, zero)], 1.0, INK);
    let bw = (x1 - x0) / bars.len().max(1) as f64;
    for (i, b) in bars.iter().enumerate() {
        let left = x0 + i as f64 * bw + bw * 0.2;
        let right = left + bw * 0.6;
        if b.value.is_finite() {
            let top = to_y(b.value);
            fill_rect(img, left, top, right, zero, b.colour);
        }
        if b.lo.is_finite() && b.hi.is_finite() {
            let mid = 0.5 * (left + right);
            let (ya, yb) = (to_y(b.lo), to_y(b.hi));
            draw_polyline(img, &[(mid, ya), (mid, yb)], 1.5, INK);
            for yy in [ya, yb] {
                draw_polyline(img, &[(mid - 4.0, yy), (mid + 4.0, yy)], 1.5, INK);
            }
        }
        let chars = ((bw / f64::from(GLYPH)) as usize).max(1);
        let text: String = b.label.chars().take(chars).collect();
        draw_text(img, left as u32, y1 as u32 + 4, &text, 1, INK);
    }
    draw_text(img, x + 4, y0 as u32, &label(hi), 1, INK);
    draw_text(img, x + 4, y1 as u32 - GLYPH, &label(lo), 1, INK);
    if zero - y0 > f64::from(GLYPH) && y1 - zero > f64::from(GLYPH) {
        draw_text(img, x + 4, zero as u32 - GLYPH / 2, "0", 1, INK);
    }
}

/// Counts of the finite `values` in `bins` equal bins over `range`; values outside the range
/// fall into the end bins, the upper end belongs to the last bin.
pub fn histogram(values: &[f64], bins: usize, range: (f64, f64)) -> Vec<usize> {
    let bins = bins.max(1);
    let mut counts = vec![0; bins];
    let width = range.1 - range.0;
    for &v in values.iter().filter(|v| v.is_finite()) {
        let b = if width > 0.0 {
            ((v - range.0) / width * bins as f64).floor()
        } else {
            0.0
        };
        counts[(b.max(0.0) as usize).min(bins - 1)] += 1;
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_bins_ends_and_non_finite_values() {
        let v = [0.0, 0.05, 0.5, 0.99, 1.0, 1.5, -0.2, f64::NAN];
        assert_eq!(histogram(&v, 4, (0.0, 1.0)), vec![3, 0, 1, 3]);
    }

    #[test]
    fn ticks_fall_on_whole_steps_and_the_average_is_centred() {
        assert_eq!(ticks(1.0, 16.0, true), vec![5.0, 10.0, 15.0]);
        assert_eq!(ticks(0.0, 4.0, true), vec![0.0, 1.0, 2.0, 3.0, 4.0]);
        let avg = moving_average(&[(1.0, 0.0), (2.0, 3.0), (3.0, f64::NAN), (4.0, 6.0)], 3);
        assert_eq!(
            avg.iter().map(|p| p.1).collect::<Vec<_>>(),
            vec![1.5, 1.5, 4.5, 6.0]
        );
    }

    #[test]
    fn lines_are_drawn_in_their_colours() {
        let panel = Panel {
            title: "reward".into(),
            kind: PanelKind::Lines(LinePlot::steps(
                vec![Series {
                    label: "mean".into(),
                    points: vec![(0.0, 0.1), (1.0, f64::NAN), (2.0, 0.3), (3.0, 0.6)],
                    colour: PALETTE[1],
                }],
                "reward",
            )),
        };
        let img = render(&[panel], 1);
        assert_eq!((img.width(), img.height()), (PANEL_W, PANEL_H));
        let inked = img.pixels().filter(|p| p.0 == PALETTE[1]).count();
        assert!(inked > 100, "{inked} pixels of the line colour");
    }
}
