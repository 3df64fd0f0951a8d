//! Resizing against Pillow's `Image.resize(…, BILINEAR)` (fixtures made by
//! `tools/golden/gaze_resize.py`): 8-bit maps must be bit-identical, 16-bit maps
//! (Pillow mode "I") too.

use focusdrive_metrics::read_map;
use serde_json::Value;
use std::path::PathBuf;

#[test]
fn resize_matches_pillow_bilinear() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/resize");
    let cases: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("cases.json")).unwrap()).unwrap();
    let cases = cases["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 6);
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let size = (
            case["output"][0].as_u64().unwrap() as usize,
            case["output"][1].as_u64().unwrap() as usize,
        );
        let (resized, original) =
            read_map(&dir.join(format!("{name}.in.png")), Some(size)).unwrap();
        assert_eq!(original.0 as u64, case["input"][0].as_u64().unwrap());
        let (expected, _) = read_map(&dir.join(format!("{name}.out.png")), None).unwrap();
        assert_eq!((resized.width(), resized.height()), size, "{name}");
        let differing = resized
            .values()
            .iter()
            .zip(expected.values())
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(
            differing, 0,
            "{name}: {differing} pixels differ from Pillow"
        );
    }
}
