//! Integration tests of `focusdrive pdm score` and `focusdrive pdm baseline`, run on the built
//! binary over the golden subset kept in `crates/pdm/tests/fixtures/pdm/`.

use crate::common::{read_jsonl, s, text};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_focusdrive"))
}

/// The JSON lines of the pdm crate's fixture `name` (`crates/pdm/tests/fixtures/pdm/`).
fn pdm_fixture(name: &str) -> Vec<Value> {
    read_jsonl(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../pdm/tests/fixtures/pdm")
            .join(name),
    )
}

fn fixture_cases() -> Vec<Value> {
    pdm_fixture("public_subset.jsonl")
}

/// Writes the fixture scenes and their golden trajectories; returns (scenes, trajectories).
fn write_inputs(dir: &Path, cases: &[Value]) -> (PathBuf, PathBuf) {
    let scenes = dir.join("scenes.jsonl");
    let trajs = dir.join("trajs.jsonl");
    let s: String = cases.iter().map(|c| format!("{}\n", c["scene"])).collect();
    let t: String = cases
        .iter()
        .map(|c| format!("{}\n", c["trajectory"]))
        .collect();
    std::fs::write(&scenes, s).expect("write");
    std::fs::write(&trajs, t).expect("write");
    (scenes, trajs)
}

fn run(cmd: &mut Command) -> Output {
    cmd.output().expect("run focusdrive")
}

/// `focusdrive pdm score --scenes SCENES --trajectories TRAJS FLAGS…`.
fn score(scenes: &Path, trajs: &Path, flags: &[&str]) -> Output {
    run(bin()
        .args(["pdm", "score", "--scenes"])
        .arg(scenes)
        .arg("--trajectories")
        .arg(trajs)
        .args(flags))
}

#[test]
fn score_reproduces_golden_values_for_both_versions() {
    let dir = tempfile::tempdir().expect("tmp");
    let cases = fixture_cases();
    let (scenes, trajs) = write_inputs(dir.path(), &cases);
    for (version, key, agg) in [("v2", "v2", "epdms"), ("v1", "v1", "pdms")] {
        let out = dir.path().join(format!("r_{version}.jsonl"));
        // The golden trajectories have 1–8 poses at 0.5 s, scored as upstream scores any length.
        let o = score(
            &scenes,
            &trajs,
            &["--horizon", "any", "--version", version, "--out", s(&out)],
        );
        let (stdout, stderr) = text(&o);
        assert!(o.status.success(), "{stderr}");
        assert!(
            stdout.contains(&format!(
                "{} tokens, {} scored, 0 failed",
                cases.len(),
                cases.len()
            )),
            "{stdout}"
        );
        let rows = read_jsonl(&out);
        assert_eq!(rows.len(), cases.len());
        for (row, c) in rows.iter().zip(&cases) {
            assert_eq!(row["token"], c["scene"]["token"]);
            let want = c["expected"][key][agg].as_f64().expect("expected");
            let got = row[agg].as_f64().expect("scored");
            assert!(
                (got - want).abs() < 1e-9,
                "{}: {got} vs {want}",
                row["token"]
            );
            assert_eq!(row["nc"], c["expected"][key]["nc"]);
        }
    }
}

#[test]
fn pre_151_reports_the_unfiltered_final_score() {
    let dir = tempfile::tempdir().expect("tmp");
    let cases = fixture_cases();
    let (scenes, trajs) = write_inputs(dir.path(), &cases);
    let out = dir.path().join("r.jsonl");
    let o = score(
        &scenes,
        &trajs,
        &["--pre-151", "--horizon", "any", "--out", s(&out)],
    );
    assert!(o.status.success(), "{}", text(&o).1);
    for (row, c) in read_jsonl(&out).iter().zip(&cases) {
        let want = c["expected"]["debug"]["v2"]["unfiltered"]["epdms"]
            .as_f64()
            .expect("expected");
        assert!((row["epdms"].as_f64().expect("scored") - want).abs() < 1e-9);
    }
}

#[test]
fn baseline_agents_write_scorable_trajectories() {
    let dir = tempfile::tempdir().expect("tmp");
    let cases = fixture_cases();
    let (scenes, _) = write_inputs(dir.path(), &cases);
    for agent in ["constant-velocity", "pdm-closed"] {
        let t = dir.path().join(format!("{agent}.jsonl"));
        let o = run(bin()
            .args(["pdm", "baseline", "--agent", agent, "--scenes"])
            .arg(&scenes)
            .arg("--out")
            .arg(&t));
        assert!(o.status.success(), "{}", text(&o).1);
        let lines = read_jsonl(&t);
        assert_eq!(lines.len(), cases.len());
        assert!(lines
            .iter()
            .all(|l| l["poses"].as_array().map(|a| a.len()) == Some(8)));
        let o = score(&scenes, &t, &[]);
        assert!(o.status.success(), "{}", text(&o).1);
    }
    // Constant velocity: x = 0.5·(k+1)·|v|, straight ahead.
    let cv = read_jsonl(&dir.path().join("constant-velocity.jsonl"));
    let vx = cases[0]["scene"]["ego"]["vx"].as_f64().expect("vx");
    let vy = cases[0]["scene"]["ego"]["vy"].as_f64().expect("vy");
    let x8 = cv[0]["poses"][7][0].as_f64().expect("x");
    assert!((x8 - 4.0 * vx.hypot(vy)).abs() < 1e-5);
    assert_eq!(cv[0]["poses"][7][1].as_f64(), Some(0.0));
}

#[test]
fn human_baseline_fails_on_a_synthetic_scene() {
    let dir = tempfile::tempdir().expect("tmp");
    let cases: Vec<Value> = fixture_cases()
        .into_iter()
        .filter(|c| c["scene"]["human"].is_null())
        .collect();
    assert!(!cases.is_empty(), "the subset holds a synthetic scene");
    let (scenes, _) = write_inputs(dir.path(), &cases);
    let o = run(bin()
        .args(["pdm", "baseline", "--agent", "human", "--scenes"])
        .arg(&scenes)
        .arg("--out")
        .arg(dir.path().join("h.jsonl")));
    assert_eq!(o.status.code(), Some(1));
    let err = text(&o).1;
    assert!(
        err.contains("line 1") && err.contains("field `human`"),
        "{err}"
    );
}

#[test]
fn missing_trajectory_is_an_error_unless_allowed() {
    let dir = tempfile::tempdir().expect("tmp");
    let cases = fixture_cases();
    let (scenes, trajs) = write_inputs(dir.path(), &cases);
    let all = std::fs::read_to_string(&trajs).expect("read");
    let kept: String = all.lines().skip(1).map(|l| format!("{l}\n")).collect();
    std::fs::write(&trajs, kept).expect("write");
    let o = score(&scenes, &trajs, &["--horizon", "any"]);
    assert_eq!(o.status.code(), Some(1));
    let err = text(&o).1;
    assert!(
        err.contains("line 1: field `token`") && err.contains("--allow-missing"),
        "{err}"
    );

    let out = dir.path().join("r.jsonl");
    let o = score(
        &scenes,
        &trajs,
        &["--allow-missing", "--horizon", "any", "--out", s(&out)],
    );
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stdout.contains("1 failed") && stdout.contains("1 token had no trajectory and was"),
        "{stdout}"
    );
    // The reasons, counted, on stderr.
    assert!(
        stderr.contains("1 token of") && stderr.contains("1 × no trajectory for this token"),
        "{stderr}"
    );
    let rows = read_jsonl(&out);
    assert_eq!(rows[0]["valid"], Value::Bool(false));
    assert!(rows[0]["epdms"].is_null());
    assert_eq!(rows[1]["valid"], Value::Bool(true));
}

/// The golden cases of `tests/fixtures/pdm/sampling.jsonl` (`tools/golden/pdm_sampling.py`):
/// upstream's scores of trajectories at 10, 4 and 2 Hz on the subset's scenes.
fn sampling_cases() -> Vec<Value> {
    pdm_fixture("sampling.jsonl")
}

#[test]
fn ten_hz_trajectories_score_as_upstream_with_their_interval() {
    let dir = tempfile::tempdir().expect("tmp");
    let (scenes, _) = write_inputs(dir.path(), &fixture_cases());
    let cases: Vec<Value> = sampling_cases()
        .into_iter()
        .filter(|c| c["interval"].as_f64() == Some(0.1))
        .collect();
    assert!(cases.len() >= 7, "a 10 Hz case per scene");
    // One trajectory per scene per run: the 10 Hz PDM-Closed cases first, then the others.
    for name in ["pdm_closed_10hz", "golden_10hz"] {
        let these: Vec<&Value> = cases
            .iter()
            .filter(|c| c["id"].as_str().is_some_and(|id| id.ends_with(name)))
            .collect();
        let trajs = dir.path().join(format!("{name}.jsonl"));
        let text_: String = these
            .iter()
            .map(|c| {
                format!(
                    "{}\n",
                    serde_json::json!({"token": c["token"], "poses": c["poses"]})
                )
            })
            .collect();
        std::fs::write(&trajs, text_).expect("write");
        let out = dir.path().join(format!("{name}.out.jsonl"));
        let o = score(
            &scenes,
            &trajs,
            &["--interval", "0.1", "--allow-missing", "--out", s(&out)],
        );
        assert!(o.status.success(), "{}", text(&o).1);
        let rows = read_jsonl(&out);
        for c in &these {
            let row = rows
                .iter()
                .find(|r| r["token"] == c["token"])
                .expect("scored row");
            let want = c["expected"]["v2"]["epdms"].as_f64().expect("expected");
            let got = row["epdms"].as_f64().expect("scored");
            assert!((got - want).abs() < 1e-9, "{}: {got} vs {want}", c["id"]);
        }
        // Read as NAVSIM's default 2 Hz, the same poses are refused, naming both.
        let o = score(&scenes, &trajs, &["--allow-missing"]);
        assert_eq!(o.status.code(), Some(1));
        let err = text(&o).1;
        assert!(
            err.contains("40 poses (20 s at 0.5 s)")
                && err.contains("says 8 poses")
                && err.contains("--interval 0.5 --horizon 4"),
            "{err}"
        );
    }
}

#[test]
fn a_trajectory_that_does_not_fit_the_sampling_is_refused_before_scoring() {
    let dir = tempfile::tempdir().expect("tmp");
    let cases = fixture_cases();
    let (scenes, trajs) = write_inputs(dir.path(), &cases[..2]);
    // pub-0000 has 2 poses: not NAVSIM's 8 at 0.5 s.
    let o = score(&scenes, &trajs, &[]);
    assert_eq!(o.status.code(), Some(1));
    let err = text(&o).1;
    assert!(
        err.contains(&format!(
            "token `{}`",
            cases[1]["scene"]["token"].as_str().expect("token")
        )) && err.contains("2 poses (1 s at 0.5 s)")
            && err.contains("says 8 poses"),
        "{err}"
    );
    for (args, needle) in [
        (
            ["--interval", "0"],
            "interval 0 s: expected a positive number",
        ),
        (
            ["--interval", "0.3"],
            "horizon 4 s: expected a positive whole multiple of the interval 0.3 s",
        ),
        (
            ["--horizon", "soon"],
            "expected seconds (NAVSIM's: 4) or `any`",
        ),
    ] {
        let o = score(&scenes, &trajs, &args);
        assert_ne!(o.status.code(), Some(0));
        assert!(text(&o).1.contains(needle), "{needle}: {}", text(&o).1);
    }
}

#[test]
fn bad_input_names_line_and_field() {
    let dir = tempfile::tempdir().expect("tmp");
    let cases = fixture_cases();
    let (scenes, trajs) = write_inputs(dir.path(), &cases[..2]);
    let good = std::fs::read_to_string(&scenes).expect("read");
    let first = good.lines().next().expect("line").to_string();
    let second = good.lines().nth(1).expect("line").to_string();
    let check = |bad_second: String, needle: &str| {
        std::fs::write(&scenes, format!("{first}\n{bad_second}\n")).expect("write");
        let o = score(&scenes, &trajs, &[]);
        assert_eq!(o.status.code(), Some(1));
        let err = text(&o).1;
        assert!(
            err.contains("line 2") && err.contains(needle),
            "wanted `{needle}` in: {err}"
        );
    };
    check("{not json".to_string(), "line 2");
    check(
        second.replacen("\"vehicle\"", "\"truck\"", 1),
        "unknown variant `truck`",
    );
    check(second.replacen("\"vx\":", "\"vx\":NaN,\"_\":", 1), "ego.vx");
    let mut v: Value = serde_json::from_str(&second).expect("json");
    v["pdm_closed"].as_array_mut().expect("array").pop();
    check(v.to_string(), "field `pdm_closed`: expected 41 poses");

    // A trajectory with a non-finite pose.
    std::fs::write(&scenes, good).expect("write");
    std::fs::write(&trajs, "{\"token\":\"x\",\"poses\":[[1e999,0,0]]}\n").expect("write");
    let o = score(&scenes, &trajs, &[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).1.contains("line 1"), "{}", text(&o).1);
}

#[test]
fn extended_comfort_pairs_consecutive_frames_of_a_log() {
    let pairs = pdm_fixture("ec_subset.jsonl");
    let dir = tempfile::tempdir().expect("tmp");
    let cases: Vec<Value> = pairs
        .iter()
        .flat_map(|p| [p["prev"].clone(), p["cur"].clone()])
        .collect();
    let (scenes, trajs) = write_inputs(dir.path(), &cases);
    let out = dir.path().join("r.jsonl");
    let o = score(&scenes, &trajs, &["--out", s(&out)]);
    assert!(o.status.success(), "{}", text(&o).1);
    let rows = read_jsonl(&out);
    for (k, p) in pairs.iter().enumerate() {
        let (prev, cur) = (&rows[2 * k], &rows[2 * k + 1]);
        assert!(
            prev["ec"].is_null(),
            "the first frame of a pair has no predecessor"
        );
        assert_eq!(cur["ec"], p["expected"]["ec"]);
        let want = p["expected"]["v2_cur"]["epdms"].as_f64().expect("epdms");
        assert!((cur["epdms"].as_f64().expect("scored") - want).abs() < 1e-9);
    }
    let table = text(&o).0;
    let ec_row = table
        .lines()
        .find(|l| l.starts_with("ec "))
        .expect("ec row");
    assert!(
        ec_row.trim_end().ends_with(&format!(" {}", pairs.len())),
        "{ec_row}"
    );
}
