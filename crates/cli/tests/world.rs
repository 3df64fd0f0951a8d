//! `focusdrive world generate` and `focusdrive world show`, run as a user runs them.

use std::path::Path;
use std::process::Command;

fn focusdrive(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_focusdrive"))
        .args(args)
        .output()
        .expect("runs")
}

fn first_token(split: &Path) -> String {
    let text = std::fs::read_to_string(split.join("samples.jsonl")).expect("samples");
    let v: serde_json::Value =
        serde_json::from_str(text.lines().next().expect("a line")).expect("json");
    v["token"].as_str().expect("token").to_string()
}

#[test]
fn generate_then_show() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("world");
    let o = focusdrive(&[
        "world",
        "generate",
        "--scenes",
        "6",
        "--seed",
        "3",
        "--out",
        out.to_str().expect("utf-8"),
        "--width",
        "256",
        "--height",
        "144",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("navtrain: 5 scenes") && stdout.contains("navtest: 1 scenes"),
        "{stdout}"
    );
    for split in ["navtrain", "navtest"] {
        let d = out.join(split);
        let samples = std::fs::read_to_string(d.join("samples.jsonl")).expect("samples");
        let scenes = std::fs::read_to_string(d.join("pdm_scenes.jsonl")).expect("scenes");
        assert_eq!(samples.lines().count(), scenes.lines().count());
        for line in samples.lines() {
            let v: serde_json::Value = serde_json::from_str(line).expect("json");
            let img = image::open(d.join(v["image"].as_str().expect("image"))).expect("png");
            assert_eq!((img.width(), img.height()), (256, 144));
        }
    }
    // The gaze split in W3DA layout: a JSON per frame whose paths exist, gray maps of the image size.
    let vid = out.join("w3da/SYNTH/training/0001");
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(vid.join("000001.json")).expect("json"))
            .expect("json");
    assert!(rec["answers"].as_str().expect("answers").contains("Reason"));
    let map = image::open(
        out.join("w3da")
            .join(rec["gazemap_frames"].as_str().expect("path")),
    )
    .expect("map");
    assert_eq!(map.color(), image::ColorType::L8);
    assert_eq!((map.width(), map.height()), (256, 144));
    assert!(out
        .join("w3da/SYNTH/test/0001/raw_frames/000001.png")
        .is_file());

    let token = first_token(&out.join("navtrain"));
    let png = dir.path().join("scene.png");
    let o = focusdrive(&[
        "world",
        "show",
        "--data",
        out.to_str().expect("utf-8"),
        "--token",
        &token,
        "--out",
        png.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(&png).expect("png");
    assert_eq!((img.width(), img.height()), (256 + 400, 400));

    // Same seed, same bytes.
    let again = dir.path().join("again");
    let o = focusdrive(&[
        "world",
        "generate",
        "--scenes",
        "6",
        "--seed",
        "3",
        "--out",
        again.to_str().expect("utf-8"),
        "--width",
        "256",
        "--height",
        "144",
    ]);
    assert!(o.status.success());
    for f in [
        "navtrain/samples.jsonl",
        "navtrain/pdm_scenes.jsonl",
        "navtest/samples.jsonl",
    ] {
        assert_eq!(
            std::fs::read(out.join(f)).expect("read"),
            std::fs::read(again.join(f)).expect("read"),
            "{f}"
        );
    }
}

#[test]
fn clear_errors() {
    let dir = tempfile::tempdir().expect("tmp");
    let o = focusdrive(&[
        "world",
        "generate",
        "--scenes",
        "1",
        "--out",
        dir.path().to_str().expect("utf-8"),
        "--width",
        "16",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--width 16") && err.contains("at least"),
        "{err}"
    );

    let o = focusdrive(&[
        "world",
        "show",
        "--data",
        dir.path().to_str().expect("utf-8"),
        "--token",
        "nope",
        "--out",
        "x.png",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no samples.jsonl"));
}

/// Regression: seeds near `u64::MAX` must not overflow the timestamp or the seed sum.
#[test]
fn huge_seed() {
    let dir = tempfile::tempdir().expect("tmp");
    let o = focusdrive(&[
        "world",
        "generate",
        "--scenes",
        "1",
        "--seed",
        "18446744073709551614",
        "--out",
        dir.path().to_str().expect("utf-8"),
        "--width",
        "64",
        "--height",
        "36",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = focusdrive(&[
        "world",
        "generate",
        "--scenes",
        "3",
        "--seed",
        "18446744073709551614",
        "--out",
        dir.path().to_str().expect("utf-8"),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("seed overflow"));
}
