//! `focusdrive eval gaze` end to end: values against the reference's golden cases,
//! the table and JSON, and every error path.

use crate::common::{focusdrive, read_json, text};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn golden_fixtures() -> PathBuf {
    repo().join("crates/metrics/tests/fixtures/gaze")
}

/// Lays the committed golden pairs out as `pred/<group>/<id>.png`, `gt/<group>/<id>.png`.
fn golden_layout(dir: &Path, sixteen_bit: bool) -> Vec<Value> {
    let cases = read_json(&golden_fixtures().join("cases.json"));
    let mut used = Vec::new();
    for (i, case) in cases["cases"].as_array().unwrap().iter().enumerate() {
        let pred_field = if sixteen_bit { "pred_16bit" } else { "pred" };
        let Some(pred) = case[pred_field].as_str() else {
            continue;
        };
        let group = if i % 2 == 0 { "DADA" } else { "BDDA" };
        for (side, file) in [("pred", pred), ("gt", case["gt"].as_str().unwrap())] {
            let d = dir.join(side).join(group);
            std::fs::create_dir_all(&d).unwrap();
            std::fs::copy(
                golden_fixtures().join(file),
                d.join(format!("{}.png", case["id"].as_str().unwrap())),
            )
            .unwrap();
        }
        used.push(case.clone());
    }
    used
}

fn check_per_map_against_reference(sixteen_bit: bool) {
    let tmp = tempfile::tempdir().unwrap();
    let cases = golden_layout(tmp.path(), sixteen_bit);
    let per_map = tmp.path().join("rows.jsonl");
    let out = focusdrive(&[
        "eval",
        "gaze",
        "--pred",
        tmp.path().join("pred").to_str().unwrap(),
        "--gt",
        tmp.path().join("gt").to_str().unwrap(),
        "--per-map",
        per_map.to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "stderr: {stderr}");
    assert!(stdout.contains("All"), "{stdout}");
    let rows: Vec<Value> = std::fs::read_to_string(&per_map)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows.len(), cases.len());
    let suffix = if sixteen_bit { "_16bit" } else { "" };
    for case in &cases {
        let id = case["id"].as_str().unwrap();
        let row = rows
            .iter()
            .find(|r| r["key"].as_str().unwrap().ends_with(id))
            .unwrap();
        let mut exp = case[format!("expected{suffix}")].clone();
        if let Some(port) = case[format!("port_expected{suffix}")].as_object() {
            for (k, v) in port {
                exp[k] = v.clone();
            }
        }
        for (m, tol) in [
            ("kld", 1e-5),
            ("cc", 1e-5),
            ("sim", 1e-5),
            ("nss", 1e-4),
            ("auc_j", 1e-9),
        ] {
            match (row[m].as_f64(), exp[m].as_f64()) {
                (Some(g), Some(w)) => assert!(
                    (g - w).abs() <= tol,
                    "{id}{suffix} {m}: {g} vs reference {w}"
                ),
                (None, None) => {}
                (g, w) => panic!("{id}{suffix} {m}: {g:?} vs reference {w:?} (null = skipped)"),
            }
        }
        // AUC-B is random; with ≥ 20 fixations it lies within 6σ of its exact expectation.
        if let (Some(g), Some(w)) = (row["auc_b"].as_f64(), exp["auc_b_expected"].as_f64()) {
            let sd = exp["auc_b_std100"]
                .as_f64()
                .unwrap()
                .max(exp["auc_b_std100_analytic"].as_f64().unwrap());
            let extra = if case["nfix_auc"].as_u64().unwrap() < 20 {
                0.005
            } else {
                1e-4
            };
            assert!(
                (g - w).abs() <= 6.0 * sd + extra,
                "{id}{suffix} auc_b {g} vs expectation {w}"
            );
        }
    }
}

#[test]
fn per_map_values_are_the_reference_values() {
    check_per_map_against_reference(false);
}

#[test]
fn sixteen_bit_maps_keep_their_precision() {
    check_per_map_against_reference(true);
}

#[test]
fn example_maps_give_the_grouped_table_and_json() {
    let tmp = tempfile::tempdir().unwrap();
    let json_path = tmp.path().join("out/gaze.json");
    let ex = repo().join("examples/gaze");
    let out = focusdrive(&[
        "eval",
        "gaze",
        "--pred",
        ex.join("pred").to_str().unwrap(),
        "--gt",
        ex.join("gt").to_str().unwrap(),
        "--groups",
        ex.join("groups.txt").to_str().unwrap(),
        "--json",
        json_path.to_str().unwrap(),
        "--seed",
        "5",
    ]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "stderr: {stderr}");
    let rows: Vec<&str> = stdout
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert_eq!(
        rows.iter()
            .filter(|r| ["Normal", "Safety", "Accident", "All"].contains(r))
            .count(),
        4,
        "{stdout}"
    );
    let doc = read_json(&json_path);
    let names: Vec<&String> = doc["groups"].as_object().unwrap().keys().collect();
    assert_eq!(names, ["Normal", "Safety", "Accident", "All"]);
    let all = &doc["groups"]["All"];
    assert_eq!(all["count"], 12);
    // The example set holds one all-zero ground truth: SIM and AUC-B skip it.
    assert_eq!(all["skipped"]["sim"], 1);
    assert_eq!(all["skipped"]["auc_b"], 1);
    assert_eq!(all["skipped"]["auc_j"], 0);
    for m in ["kld", "cc", "sim", "auc_j", "auc_b", "nss"] {
        assert!(all[m].is_f64(), "{m} missing");
    }
    assert_eq!(doc["seed"], 5);
    // Same seed, same numbers; the file is complete (written atomically).
    let again = focusdrive(&[
        "eval",
        "gaze",
        "--pred",
        ex.join("pred").to_str().unwrap(),
        "--gt",
        ex.join("gt").to_str().unwrap(),
        "--groups",
        ex.join("groups.txt").to_str().unwrap(),
        "--seed",
        "5",
    ]);
    assert_eq!(text(&again).0, stdout);
}

fn two_pair_layout(dir: &Path) {
    for side in ["pred", "gt"] {
        std::fs::create_dir_all(dir.join(side)).unwrap();
        for id in ["000", "003"] {
            let src = if side == "pred" {
                format!("pred_{id}.png")
            } else {
                format!("gt_{id}.png")
            };
            std::fs::copy(
                golden_fixtures().join(src),
                dir.join(side).join(format!("{id}.png")),
            )
            .unwrap();
        }
    }
}

fn run_in(dir: &Path, extra: &[&str]) -> (bool, String, String) {
    let mut args = vec!["eval", "gaze", "--pred"];
    let pred = dir.join("pred");
    let gt = dir.join("gt");
    args.push(pred.to_str().unwrap());
    args.push("--gt");
    args.push(gt.to_str().unwrap());
    args.extend_from_slice(extra);
    let out = focusdrive(&args);
    let (o, e) = text(&out);
    (out.status.success(), o, e)
}

#[test]
fn files_without_counterpart_are_listed_or_skipped() {
    let tmp = tempfile::tempdir().unwrap();
    two_pair_layout(tmp.path());
    std::fs::copy(
        golden_fixtures().join("pred_005.png"),
        tmp.path().join("pred/lonely.png"),
    )
    .unwrap();
    let (ok, _, err) = run_in(tmp.path(), &[]);
    assert!(!ok);
    assert!(
        err.contains("1 prediction(s) with no ground truth") && err.contains("lonely.png"),
        "{err}"
    );
    assert!(err.contains("--allow-missing"), "{err}");
    let (ok, out, err) = run_in(tmp.path(), &["--allow-missing"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("skipped: 1 prediction without ground truth"),
        "{out}"
    );
}

#[test]
fn unreadable_images_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    two_pair_layout(tmp.path());
    std::fs::write(tmp.path().join("pred/003.png"), b"not a png").unwrap();
    let (ok, _, err) = run_in(tmp.path(), &[]);
    assert!(!ok);
    assert!(
        err.contains("003.png") && err.contains("cannot decode image"),
        "{err}"
    );
    let (ok, out, _) = run_in(tmp.path(), &["--allow-missing"]);
    assert!(ok);
    assert!(out.contains("1 pair unreadable or unpairable"), "{out}");
}

#[test]
fn native_size_mismatch_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    two_pair_layout(tmp.path());
    let small = image::GrayImage::from_pixel(64, 32, image::Luma([9u8]));
    small.save(tmp.path().join("gt/003.png")).unwrap();
    let (ok, _, err) = run_in(tmp.path(), &["--size", "native"]);
    assert!(!ok);
    assert!(
        err.contains("prediction is 256×256 but ground truth is 64×32"),
        "{err}"
    );
    // Resized to the evaluation size, the same pair scores.
    assert!(run_in(tmp.path(), &[]).0);
    let (ok, _, err) = run_in(tmp.path(), &["--size", "256by256"]);
    assert!(!ok && err.contains("--size: expected WxH"), "{err}");
}

#[test]
fn groups_file_errors_name_the_line_and_the_maps() {
    let tmp = tempfile::tempdir().unwrap();
    two_pair_layout(tmp.path());
    let groups = tmp.path().join("groups.txt");
    std::fs::write(&groups, "# comment\n00 Normal\nbad line here\n").unwrap();
    let (ok, _, err) = run_in(tmp.path(), &["--groups", groups.to_str().unwrap()]);
    assert!(!ok);
    assert!(
        err.contains("groups.txt line 3") && err.contains("PREFIX GROUP"),
        "{err}"
    );
    std::fs::write(&groups, "000 Normal\n").unwrap();
    let (ok, _, err) = run_in(tmp.path(), &["--groups", groups.to_str().unwrap()]);
    assert!(!ok);
    assert!(
        err.contains("1 map(s) match no prefix") && err.contains("003.png"),
        "{err}"
    );
    std::fs::write(&groups, "{\"000\": \"Normal\", \"*\": \"Accident\"}").unwrap();
    let (ok, out, err) = run_in(tmp.path(), &["--groups", groups.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(
        out.contains("Normal") && out.contains("Accident") && out.contains("All"),
        "{out}"
    );
}

#[test]
fn a_missing_folder_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let (ok, _, err) = run_in(tmp.path(), &[]);
    assert!(!ok);
    assert!(
        err.contains("cannot list folder") && err.contains("pred"),
        "{err}"
    );
}

#[test]
fn w3da_camera_frames_are_not_taken_for_maps() {
    let tmp = tempfile::tempdir().unwrap();
    let vid = tmp.path().join("gt/DADA/test/001");
    std::fs::create_dir_all(vid.join("gazemap_frames")).unwrap();
    std::fs::create_dir_all(vid.join("raw_frames")).unwrap();
    std::fs::create_dir_all(tmp.path().join("pred/DADA/test/001/gazemap_frames")).unwrap();
    for (file, dest) in [
        ("gt_000.png", "gt/DADA/test/001/gazemap_frames/000001.png"),
        ("pred_000.png", "gt/DADA/test/001/raw_frames/000001.png"),
        (
            "pred_000.png",
            "pred/DADA/test/001/gazemap_frames/000001.png",
        ),
    ] {
        std::fs::copy(golden_fixtures().join(file), tmp.path().join(dest)).unwrap();
    }
    let (ok, out, err) = run_in(tmp.path(), &[]);
    assert!(ok, "{err}");
    assert!(
        out.lines()
            .any(|l| l.starts_with("All") && l.split_whitespace().nth(1) == Some("1")),
        "{out}"
    );
}
