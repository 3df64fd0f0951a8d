//! `focusdrive world generate` and `focusdrive world show`, run as a user runs them.

use crate::common::{focusdrive, read_json};
use std::path::Path;
use std::process::Command;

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
        "--log-share",
        "0",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("navtrain: 5 samples from 5 scenes (0 logs of 4 frames)")
            && stdout.contains("navtest: 1 sample from 1 scene (0 logs of 4 frames)"),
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
    let rec = read_json(&vid.join("000001.json"));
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
    let show = |picture: &Path| {
        let o = focusdrive(&[
            "world",
            "show",
            "--data",
            out.to_str().expect("utf-8"),
            "--token",
            &token,
            "--out",
            picture.to_str().expect("utf-8"),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let png = dir.path().join("scene.png");
    show(&png);
    let img = image::open(&png).expect("png");
    assert_eq!((img.width(), img.height()), (256 + 400, 400));
    // The legend sits in the plot's top-left corner: the human swatch, then PDM-Closed's.
    let sheet = img.to_rgb8();
    assert_eq!(sheet.get_pixel(256 + 6 + 14, 6 + 5 + 4).0, [30, 160, 60]);
    assert_eq!(
        sheet.get_pixel(256 + 6 + 14, 6 + 5 + 14 + 4).0,
        [200, 40, 200]
    );
    // `--out x.jpg` writes JPEG bytes.
    let jpg = dir.path().join("scene.jpg");
    show(&jpg);
    assert!(std::fs::read(&jpg)
        .expect("jpg")
        .starts_with(b"\xff\xd8\xff"));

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
        "--log-share",
        "0",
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

/// Regression: seeds near `u64::MAX` must not overflow the timestamp or the seed sum, and an
/// overflowing range is refused before anything is written.
#[test]
fn huge_seed() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("w");
    let o = focusdrive(&[
        "world",
        "generate",
        "--scenes",
        "1",
        "--seed",
        "18446744073709551614",
        "--out",
        out.to_str().expect("utf-8"),
        "--width",
        "64",
        "--height",
        "36",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let again = dir.path().join("again");
    let o = focusdrive(&[
        "world",
        "generate",
        "--scenes",
        "3",
        "--seed",
        "18446744073709551614",
        "--out",
        again.to_str().expect("utf-8"),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("would overflow u64 (from this seed the scene count may be at most 2)"),
        "{err}"
    );
    assert!(!again.exists());
}

/// Issue #10: a world of logs gives `pdm score` a measured EC, high for the logged human.
#[test]
fn logs_give_pdm_score_a_measured_ec() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("w");
    let s = |p: &Path| p.to_str().expect("utf-8").to_string();
    let o = focusdrive(&[
        "world",
        "generate",
        "--scenes",
        "3",
        "--seed",
        "40",
        "--out",
        &s(&out),
        "--width",
        "64",
        "--height",
        "36",
        "--test-every",
        "0",
        "--log-share",
        "1",
        "--log-frames",
        "3",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("navtrain: 9 samples from 3 scenes (3 logs of 3 frames)"),
        "{stdout}"
    );
    let scenes = out.join("navtrain/pdm_scenes.jsonl");
    let human = dir.path().join("human.jsonl");
    let o = focusdrive(&[
        "pdm",
        "baseline",
        "--scenes",
        &s(&scenes),
        "--agent",
        "human",
        "--out",
        &s(&human),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = focusdrive(&[
        "pdm",
        "score",
        "--scenes",
        &s(&scenes),
        "--trajectories",
        &s(&human),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout);
    let ec: Vec<&str> = table
        .lines()
        .find(|l| l.starts_with("ec "))
        .expect("an ec row")
        .split_whitespace()
        .collect();
    // ec, mean, n: two of each log's three frames have a previous frame.
    assert_eq!(ec[2], "6", "{table}");
    let mean: f64 = ec[1].parse().expect("a measured mean");
    // Measured, not null; one of these three logs brakes hard enough to fail EC (and HC).
    assert!(mean >= 0.6, "human EC {mean}\n{table}");
}

/// Issue #12: `--force` replaces a full folder whole; without it the folder is kept.
#[test]
fn force_replaces_a_full_folder() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("w");
    std::fs::create_dir(&out).expect("mkdir");
    std::fs::write(out.join("old.txt"), "old").expect("write");
    let args = |force: bool| {
        let mut v = vec![
            "world".to_string(),
            "generate".into(),
            "--scenes".into(),
            "2".into(),
            "--out".into(),
            out.to_str().expect("utf-8").into(),
            "--width".into(),
            "64".into(),
            "--height".into(),
            "36".into(),
        ];
        if force {
            v.push("--force".into());
        }
        v
    };
    let o = Command::new(env!("CARGO_BIN_EXE_focusdrive"))
        .args(args(false))
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("not empty (it holds old.txt)") && err.contains("--force"),
        "{err}"
    );
    assert!(out.join("old.txt").is_file());
    let o = Command::new(env!("CARGO_BIN_EXE_focusdrive"))
        .args(args(true))
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!out.join("old.txt").exists() && out.join("navtrain/samples.jsonl").is_file());
}
