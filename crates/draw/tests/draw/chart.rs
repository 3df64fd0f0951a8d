//! Chart panels against their fixtures.

use crate::cases::{bars_panel, grid, line_plot};
use crate::common::assert_matches_fixture;
use focusdrive_draw::chart::{
    pixels_per_row, plot_area, raw_shade, render, LinePlot, Panel, PanelKind, Series, INK, PALETTE,
};

#[test]
fn a_grid_of_line_bar_histogram_and_empty_panels_is_drawn_as_before() {
    assert_matches_fixture("chart_grid", &render(&grid(), 2));
}

#[test]
fn an_unsmoothed_line_plot_over_real_x_is_drawn_as_before() {
    assert_matches_fixture("line_plot", &render(&[line_plot()], 1));
}

#[test]
fn bars_with_and_without_intervals_are_drawn_as_before() {
    assert_matches_fixture("bars", &render(&[bars_panel()], 1));
}

/// The first and last row (of the plot area, from its top) holding any of `counts`' pixels.
fn extent(counts: &[usize]) -> (usize, usize) {
    let first = counts.iter().position(|&n| n > 0).expect("some pixels");
    let last = counts.iter().rposition(|&n| n > 0).expect("some pixels");
    (first, last)
}

/// A series from 0 to 1 under a reference level at 0.25: the dashed line is the one row a
/// quarter of the way up the plot area (the value range is the data's, 0 … 1) inked over at
/// least half its width (dashes 6 of every 10 pixels); rows 6 pixels off it are not.
#[test]
fn the_reference_level_is_a_dashed_line_at_its_value_row() {
    let panel = Panel {
        title: "reward".into(),
        kind: PanelKind::Lines(LinePlot {
            reference: Some(("SFT".into(), 0.25)),
            smooth: 0,
            ..LinePlot::steps(
                vec![Series {
                    label: "mean".into(),
                    points: vec![(1.0, 0.0), (2.0, 1.0), (3.0, 0.5)],
                    colour: PALETTE[0],
                }],
                "reward",
            )
        }),
    };
    let img = render(&[panel], 1);
    let area = plot_area(1, 1, 0);
    let (x0, y0, x1, y1) = area;
    let want = y1 - 0.25 * (y1 - y0);
    let ink = pixels_per_row(&img, area, INK);
    let width = (x1 - x0) as usize;
    // Row index into the counts, which start at the row under the frame's top.
    let row = |y: f64| (y as usize) - (y0 as usize + 1);
    let best = (row(want) - 1..=row(want) + 1)
        .max_by_key(|&r| ink[r])
        .unwrap();
    assert!(
        ink[best] * 2 >= width,
        "row {}: {} of {width} pixels inked",
        best,
        ink[best]
    );
    for r in [row(want) - 6, row(want) + 6] {
        assert!(ink[r] * 8 < width, "row {r}: {} pixels inked", ink[r]);
    }
}

/// A zig-zag between 0 and 1 over 40 steps, smoothed: its raw line (the raw shade) spans the
/// plot area's height, its moving mean (thick, the series colour) stays in the middle third.
#[test]
fn the_moving_mean_is_drawn_over_the_raw_line_and_differs_from_it() {
    let panel = Panel {
        title: "reward".into(),
        kind: PanelKind::Lines(LinePlot::steps(
            vec![Series {
                label: "mean".into(),
                points: (1..=40).map(|i| (f64::from(i), f64::from(i % 2))).collect(),
                colour: PALETTE[0],
            }],
            "reward",
        )),
    };
    let img = render(&[panel], 1);
    let area = plot_area(1, 1, 0);
    let height = (area.3 - area.1) as usize;
    let (raw_top, raw_bottom) = extent(&pixels_per_row(&img, area, raw_shade(PALETTE[0])));
    let (mean_top, mean_bottom) = extent(&pixels_per_row(&img, area, PALETTE[0]));
    assert!(
        raw_bottom - raw_top > height * 9 / 10,
        "raw rows {raw_top}..{raw_bottom} of {height}"
    );
    assert!(
        mean_top > height / 4 && mean_bottom < height * 3 / 4,
        "mean rows {mean_top}..{mean_bottom} of {height}"
    );
}
