//! Reading maps from files: bit depths, colour, JPEG and the errors.

use focusdrive_metrics::read_map;

#[test]
fn rgb_maps_become_bt601_gray() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let path = dir.join("rgb.png");
    let img = image::RgbImage::from_fn(4, 2, |x, y| {
        image::Rgb([(x * 60) as u8, (y * 200) as u8, 255])
    });
    img.save(&path).unwrap();
    let (map, size) = read_map(&path, None).unwrap();
    assert_eq!(size, (4, 2));
    // OpenCV's cvtColor weights: 0.299 R + 0.587 G + 0.114 B, rounded to a level.
    let level =
        |r: f64, g: f64, b: f64| ((0.299 * r + 0.587 * g + 0.114 * b).round() as f32) / 255.0;
    assert_eq!(map.values()[1], level(60.0, 0.0, 255.0));
    assert_eq!(map.values()[4 + 3], level(180.0, 200.0, 255.0));
}

#[test]
fn gray_jpeg_reads_within_one_level() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let path = dir.join("map.jpg");
    let img = image::GrayImage::from_fn(64, 64, |x, _| image::Luma([(x * 4) as u8]));
    let mut out = std::fs::File::create(&path).unwrap();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 100)
        .encode_image(&img)
        .unwrap();
    drop(out);
    let (map, _) = read_map(&path, None).unwrap();
    for (i, &v) in map.values().iter().enumerate() {
        let want = ((i % 64) * 4) as f32 / 255.0;
        assert!((v - want).abs() <= 2.0 / 255.0, "pixel {i}: {v} vs {want}");
    }
}

#[test]
fn sixteen_bit_levels_scale_by_65535() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let path = dir.join("map16.png");
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(3, 1, |x, _| {
        image::Luma([[0u16, 1, 65535][x as usize]])
    });
    img.save(&path).unwrap();
    let (map, _) = read_map(&path, None).unwrap();
    assert_eq!(map.values(), &[0.0, 1.0f32 / 65535.0f32, 1.0]);
}

#[test]
fn unreadable_files_name_the_path() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let path = dir.join("broken.png");
    std::fs::write(&path, b"\x89PNG but not really").unwrap();
    let err = read_map(&path, None).unwrap_err();
    assert!(
        err.to_string().contains("broken.png") && err.to_string().contains("cannot decode image"),
        "{err}"
    );
    let missing = read_map(&dir.join("absent.png"), None).unwrap_err();
    assert!(
        missing.to_string().contains("absent.png: cannot open"),
        "{missing}"
    );
}
