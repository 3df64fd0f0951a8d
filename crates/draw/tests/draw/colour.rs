//! The colour map and the colour bar.

use crate::cases::frame;
use crate::common::assert_matches_fixture;
use focusdrive_draw::colour::{colour_bar, ramp};

#[test]
fn the_colour_bar_of_0_to_1_is_drawn_as_before() {
    let mut img = frame(320, 180);
    colour_bar(&mut img, 0.0, 1.0);
    assert_matches_fixture("colour_bar_0_1", &img);
}

#[test]
fn a_colour_bar_with_other_labels_on_a_larger_frame_is_drawn_as_before() {
    let mut img = frame(512, 288);
    colour_bar(&mut img, 0.25, 1.25);
    assert_matches_fixture("colour_bar_stretched", &img);
}

#[test]
fn a_frame_too_small_for_the_bar_gets_none() {
    let mut img = frame(20, 20);
    colour_bar(&mut img, 0.0, 1.0);
    assert_eq!(img, frame(20, 20));
}

#[test]
fn the_ramp_runs_blue_green_red() {
    assert_eq!(ramp(0.0), [0, 0, 255]);
    assert_eq!(ramp(0.25), [64, 128, 191]);
    assert_eq!(ramp(0.5), [128, 255, 128]);
    assert_eq!(ramp(1.0), [255, 0, 0]);
    assert_eq!(ramp(1.5), [255, 0, 0], "clamped");
}
