//! Chart panels against their fixtures.

use crate::cases::{bars_panel, grid, line_plot};
use crate::common::assert_matches_fixture;
use focusdrive_draw::chart::render;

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
