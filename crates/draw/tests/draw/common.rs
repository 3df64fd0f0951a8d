//! Shared by the tests: a picture against its fixture.

use image::RgbImage;
use std::path::Path;

/// Asserts that `img` equals `tests/fixtures/{name}.png` pixel for pixel (the decoded pixels,
/// not the PNG bytes, so that an encoder change does not matter).
pub fn assert_matches_fixture(name: &str, img: &RgbImage) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(format!("{name}.png"));
    let want = image::open(&path)
        .unwrap_or_else(|e| panic!("fixture {}: {e}", path.display()))
        .to_rgb8();
    assert_eq!(img.dimensions(), want.dimensions(), "{name}: size");
    let differing: Vec<(u32, u32, [u8; 3], [u8; 3])> = img
        .enumerate_pixels()
        .zip(want.pixels())
        .filter(|((_, _, a), b)| a != b)
        .map(|((x, y, a), b)| (x, y, a.0, b.0))
        .collect();
    assert!(
        differing.is_empty(),
        "{name}: {} pixels differ from the fixture; the first (x, y, drawn, fixture): {:?}",
        differing.len(),
        differing.first()
    );
}
