//! The raster kernels and the font against their fixture.

use crate::cases::primitives;
use crate::common::assert_matches_fixture;

#[test]
fn polygons_segments_polylines_rectangles_and_text_are_drawn_as_before() {
    assert_matches_fixture("primitives", &primitives());
}
