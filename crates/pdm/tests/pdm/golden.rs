//! Golden tests against the upstream NAVSIM scorers (`../shared/golden/pdm/`), plus the small
//! subset kept in `tests/fixtures/pdm/` that always runs.

use focusdrive_pdm::geometry::Se2;
use focusdrive_pdm::interpolate::agent_reference;
use focusdrive_pdm::scene::Scene;
use focusdrive_pdm::simulate::simulate;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The one helper that locates golden data: `../shared/golden/pdm/<name>` relative to the
/// workspace, or `None` (with a printed note) when the shared folder is absent.
fn golden_file(name: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/golden/pdm")
        .join(name);
    if p.exists() {
        Some(p)
    } else {
        println!(
            "SKIP: {} not found (shared golden folder absent)",
            p.display()
        );
        None
    }
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/pdm")
        .join(name)
}

fn lines(path: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(path).expect("readable golden file");
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect()
}

fn scene_of(v: &Value) -> Scene {
    serde_json::from_value(v.clone()).expect("scene")
}

fn poses_of(v: &Value) -> Vec<Se2> {
    serde_json::from_value(v["poses"].clone()).expect("poses")
}

fn check_states(cases: &[Value]) -> usize {
    let mut n = 0;
    let (mut max_ref, mut max_state) = (0.0f64, 0.0f64);
    for c in cases {
        let Some(states) = c.get("states_v2") else {
            continue;
        };
        let scene = scene_of(&c["scene"]);
        let reference = agent_reference(&scene, &poses_of(&c["trajectory"]), 0.5);
        let want_ref: Vec<[f64; 3]> = serde_json::from_value(c["ref_v2"].clone()).expect("ref");
        for (k, (got, want)) in reference.iter().zip(&want_ref).enumerate() {
            let g = [got.x, got.y, got.heading];
            for i in 0..3 {
                let tol = 1e-9;
                max_ref = max_ref.max((g[i] - want[i]).abs());
                assert!(
                    (g[i] - want[i]).abs() <= tol,
                    "{} ref[{k}][{i}]: {} vs {}",
                    c["id"],
                    g[i],
                    want[i]
                );
            }
        }
        let want: Vec<[f64; 11]> = serde_json::from_value(states.clone()).expect("states");
        let got = simulate(&scene.ego, &reference);
        for (k, (g, w)) in got.iter().zip(&want).enumerate() {
            for i in 0..11 {
                let tol = 1e-9;
                max_state = max_state.max((g[i] - w[i]).abs());
                assert!(
                    (g[i] - w[i]).abs() <= tol,
                    "{} state[{k}][{i}]: {} vs {}",
                    c["id"],
                    g[i],
                    w[i]
                );
            }
        }
        n += 1;
    }
    println!("{n} traces: max |Δ| reference {max_ref:e} m, states {max_state:e}");
    n
}

#[test]
fn simulated_states_match_golden() {
    let Some(p) = golden_file("public.jsonl") else {
        return;
    };
    let n = check_states(&lines(&p));
    assert_eq!(n, 20);
}

use focusdrive_pdm::metrics::Version;
use focusdrive_pdm::prepare::PreparedScene;
use focusdrive_pdm::sampling::Sampling;
use focusdrive_pdm::score::{ScoreOptions, Scorer, SubScores};

/// The harness scores a trajectory of any length as `TrajectorySampling(num_poses=len(poses),
/// interval_length=0.5)`: the golden cases' sampling.
fn golden_opts(version: Version) -> ScoreOptions {
    ScoreOptions::new(version).with_sampling(Sampling::new(0.5, None).expect("sampling"))
}

/// `|got − want| ≤ tol`, false for NaN.
fn near(got: f64, want: f64, tol: f64) -> bool {
    (got - want).abs() <= tol
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn v2_value(s: &SubScores, name: &str) -> f64 {
    s.get(name).unwrap_or(f64::NAN)
}

/// Compares every single-frame case; returns the list of mismatches.
fn check_single(cases: &[Value]) -> Vec<String> {
    let mut bad = Vec::new();
    let mut max_dev = [0.0f64; 4]; // v1 ep, v1 pdms, v2 ep, v2 epdms
    for c in cases {
        let id = c["id"].as_str().unwrap_or("?").to_string();
        let scene = scene_of(&c["scene"]);
        let poses = poses_of(&c["trajectory"]);
        let scorer = Scorer::new(PreparedScene::new(scene).expect("valid"));
        let exp = &c["expected"];
        // v1
        match scorer.score(&poses, golden_opts(Version::V1)) {
            Ok(r) => {
                for m in ["nc", "dac", "ddc", "ttc", "comfort", "ep"] {
                    let want = num(&exp["v1"][m]);
                    let got = v2_value(&r.scores, m);
                    let tol = if m == "ep" { 1e-9 } else { 0.0 };
                    if !near(got, want, tol) {
                        bad.push(format!("{id} v1 {m}: got {got} want {want}"));
                    }
                }
                let pdm1 = scorer.pdm_closed_metrics(Version::V1).expect("baseline");
                for (m, g) in [("nc", pdm1.nc), ("dac", pdm1.dac)] {
                    if g != num(&exp["debug"]["v1"]["pdm_closed"][m]) {
                        bad.push(format!("{id} v1 pdm_closed {m}: got {g}"));
                    }
                }
                let want = num(&exp["v1"]["pdms"]);
                max_dev[0] = max_dev[0].max((r.scores.ep - num(&exp["v1"]["ep"])).abs());
                max_dev[1] = max_dev[1].max((r.score - want).abs());
                if !near(r.score, want, 1e-9) {
                    bad.push(format!("{id} v1 pdms: got {} want {want}", r.score));
                }
            }
            Err(e) => bad.push(format!("{id} v1 error {e}")),
        }
        // v2
        for pre in [false, true] {
            match scorer.score(
                &poses,
                ScoreOptions {
                    pre_151: pre,
                    ..golden_opts(Version::V2)
                },
            ) {
                Ok(r) => {
                    if !pre {
                        for m in ["nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc"] {
                            let want = num(&exp["v2"][m]);
                            let got = v2_value(&r.scores, m);
                            let tol = if m == "ep" { 1e-9 } else { 0.0 };
                            if !near(got, want, tol) {
                                bad.push(format!(
                                    "{id} v2 {m}: got {got} want {want} (unfiltered {})",
                                    v2_value(&r.unfiltered, m)
                                ));
                            }
                        }
                        let want = num(&exp["v2"]["epdms"]);
                        max_dev[2] = max_dev[2].max((r.scores.ep - num(&exp["v2"]["ep"])).abs());
                        max_dev[3] = max_dev[3].max((r.score - want).abs());
                        if !near(r.score, want, 1e-9) {
                            bad.push(format!("{id} v2 epdms: got {} want {want}", r.score));
                        }
                        let dbg = &exp["debug"]["v2"];
                        let want_raw = num(&dbg["agent_raw_progress"]);
                        if !near(r.agent_raw_progress, want_raw, 1e-9) {
                            bad.push(format!(
                                "{id} v2 agent raw progress {} vs {want_raw}",
                                r.agent_raw_progress
                            ));
                        }
                        let want_pdm = num(&dbg["pdm_raw_progress"]);
                        if !near(r.pdm_raw_progress, want_pdm, 1e-9) {
                            bad.push(format!(
                                "{id} v2 pdm raw progress {} vs {want_pdm}",
                                r.pdm_raw_progress
                            ));
                        }
                        let removed: Vec<String> =
                            serde_json::from_value(dbg["removed_t0_tracks"].clone())
                                .unwrap_or_default();
                        let mut got_removed: Vec<String> = scorer
                            .scene()
                            .removed_t0_tracks()
                            .iter()
                            .map(|s| s.to_string())
                            .collect();
                        let mut want_removed = removed.clone();
                        got_removed.sort();
                        want_removed.sort();
                        if got_removed != want_removed {
                            bad.push(format!("{id} removed {got_removed:?} vs {want_removed:?}"));
                        }
                        let pdm = scorer.pdm_closed_metrics(Version::V2).expect("baseline");
                        let got_pdm = [
                            ("nc", pdm.nc),
                            ("dac", pdm.dac),
                            ("ddc", pdm.ddc),
                            ("tlc", pdm.tlc),
                            ("ttc", pdm.ttc),
                            ("lk", pdm.lk),
                            ("hc", pdm.comfort),
                        ];
                        for (m, g) in got_pdm {
                            if g != num(&dbg["pdm_closed"][m]) {
                                bad.push(format!(
                                    "{id} pdm_closed {m}: got {g} want {}",
                                    dbg["pdm_closed"][m]
                                ));
                            }
                        }
                        let want_changed: Vec<String> =
                            serde_json::from_value(dbg["filter_changed"].clone())
                                .unwrap_or_default();
                        let mut got_changed: Vec<String> =
                            r.filter_changed.iter().map(|s| s.to_string()).collect();
                        let mut want_sorted = want_changed.clone();
                        got_changed.sort();
                        want_sorted.sort();
                        if got_changed != want_sorted {
                            bad.push(format!(
                                "{id} filter changed {got_changed:?} vs {want_sorted:?}"
                            ));
                        }
                        let nh = dbg["n_history_states"].as_u64().unwrap_or(0) as usize;
                        if scorer.scene().history.len() != nh {
                            bad.push(format!(
                                "{id} history {} vs {nh}",
                                scorer.scene().history.len()
                            ));
                        }
                        if let (Some(h), Some(wh)) = (&r.human, dbg.get("human")) {
                            for m in ["nc", "dac", "ddc", "tlc", "ttc", "lk"] {
                                if v2_value(h, m) != num(&wh[m]) {
                                    bad.push(format!(
                                        "{id} human {m}: got {} want {}",
                                        v2_value(h, m),
                                        num(&wh[m])
                                    ));
                                }
                            }
                        }
                    } else {
                        let want = num(&exp["debug"]["v2"]["unfiltered"]["epdms"]);
                        if !near(r.score, want, 1e-9) {
                            bad.push(format!(
                                "{id} v2 pre-151 epdms: got {} want {want}",
                                r.score
                            ));
                        }
                    }
                }
                Err(e) => bad.push(format!("{id} v2 error {e}")),
            }
        }
    }
    println!(
        "{} cases: max |Δ| v1 EP {:e}, PDMS {:e}; v2 EP {:e}, EPDMS {:e}",
        cases.len(),
        max_dev[0],
        max_dev[1],
        max_dev[2],
        max_dev[3]
    );
    bad
}

#[test]
fn single_frame_scores_match_golden() {
    let Some(p) = golden_file("public.jsonl") else {
        return;
    };
    let bad = check_single(&lines(&p));
    for b in &bad {
        println!("{b}");
    }
    assert!(bad.is_empty(), "{} mismatches", bad.len());
}

fn check_pairs(cases: &[Value]) -> Vec<String> {
    use focusdrive_pdm::dataset::{score_all, Row};
    let mut bad = Vec::new();
    for c in cases {
        let id = c["id"].as_str().unwrap_or("?").to_string();
        let scorers = vec![
            Scorer::new(PreparedScene::new(scene_of(&c["prev"]["scene"])).expect("valid")),
            Scorer::new(PreparedScene::new(scene_of(&c["cur"]["scene"])).expect("valid")),
        ];
        let tp = poses_of(&c["prev"]["trajectory"]);
        let tc = poses_of(&c["cur"]["trajectory"]);
        let rows = score_all(&scorers, &[Some(&tp), Some(&tc)], golden_opts(Version::V2));
        let exp = &c["expected"];
        for (row, key) in rows.iter().zip(["v2_prev", "v2_cur"]) {
            let Row::Scored(r) = row else {
                bad.push(format!("{id} {key} failed"));
                continue;
            };
            let e = &exp[key];
            for m in ["nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc"] {
                let tol = if m == "ep" { 1e-9 } else { 0.0 };
                let (got, want) = (v2_value(&r.scores, m), num(&e[m]));
                if !near(got, want, tol) {
                    bad.push(format!("{id} {key} {m}: got {got} want {want}"));
                }
            }
            let want_ec = e["ec"].as_f64();
            if r.ec != want_ec {
                bad.push(format!("{id} {key} ec: got {:?} want {want_ec:?}", r.ec));
            }
            let want = num(&e["epdms"]);
            if !near(r.score, want, 1e-9) {
                bad.push(format!("{id} {key} epdms: got {} want {want}", r.score));
            }
        }
        if let Row::Scored(r) = &rows[1] {
            if r.ec != exp["ec"].as_f64() {
                bad.push(format!("{id} ec {:?} vs {}", r.ec, exp["ec"]));
            }
        }
    }
    bad
}

#[test]
fn extended_comfort_pairs_match_golden() {
    let Some(p) = golden_file("ec_public.jsonl") else {
        return;
    };
    let bad = check_pairs(&lines(&p));
    for b in &bad {
        println!("{b}");
    }
    assert!(bad.is_empty(), "{} mismatches", bad.len());
}

#[test]
fn fixture_subset_matches_golden() {
    let cases = lines(&fixture("public_subset.jsonl"));
    assert_eq!(cases.len(), 7);
    assert_eq!(check_states(&cases), 6);
    let bad = check_single(&cases);
    assert!(bad.is_empty(), "{bad:#?}");
}

#[test]
fn fixture_pairs_match_golden() {
    let cases = lines(&fixture("ec_subset.jsonl"));
    assert_eq!(cases.len(), 3);
    let bad = check_pairs(&cases);
    assert!(bad.is_empty(), "{bad:#?}");
}

/// `ScoreResult::disable_human_filter` reports what upstream computes before its human filter
/// (`debug.v2.unfiltered`: every sub-score and the EPDMS of them).
fn check_unfiltered(cases: &[Value]) -> (usize, Vec<String>) {
    let mut bad = Vec::new();
    let mut changed = 0;
    for c in cases {
        let id = c["id"].as_str().unwrap_or("?");
        let scorer = Scorer::new(PreparedScene::new(scene_of(&c["scene"])).expect("valid"));
        let mut r = scorer
            .score(&poses_of(&c["trajectory"]), golden_opts(Version::V2))
            .expect("scored");
        changed += usize::from(!r.filter_changed.is_empty());
        r.disable_human_filter();
        let want = &c["expected"]["debug"]["v2"]["unfiltered"];
        for m in ["nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc"] {
            let tol = if m == "ep" { 1e-9 } else { 0.0 };
            let got = v2_value(&r.scores, m);
            if !near(got, num(&want[m]), tol) {
                bad.push(format!("{id} unfiltered {m}: got {got} want {}", want[m]));
            }
        }
        if !near(r.score, num(&want["epdms"]), 1e-9) || !r.filter_changed.is_empty() {
            bad.push(format!(
                "{id} unfiltered epdms: got {} want {}",
                r.score, want["epdms"]
            ));
        }
    }
    (changed, bad)
}

#[test]
fn unfiltered_scores_match_golden() {
    let Some(p) = golden_file("public.jsonl") else {
        return;
    };
    let (changed, bad) = check_unfiltered(&lines(&p));
    assert!(bad.is_empty(), "{bad:#?}");
    assert_eq!(changed, 34, "cases whose sub-scores the filter changes");
}

#[test]
fn fixture_unfiltered_scores_match_golden() {
    let (changed, bad) = check_unfiltered(&lines(&fixture("public_subset.jsonl")));
    assert!(bad.is_empty(), "{bad:#?}");
    assert_eq!(changed, 1);
}
