//! Trajectory sampling against upstream NAVSIM: trajectories at 10, 4 and 2 Hz on the fixture
//! scenes (`tests/fixtures/pdm/sampling.jsonl`, made by `tools/golden/pdm_sampling.py` through
//! the upstream harness, each `Trajectory` with its own `TrajectorySampling`): the 41 reference
//! poses within 1e-9 m, every v2 sub-score exact (EP within 1e-9) and EPDMS within 1e-9.

use focusdrive_pdm::geometry::Se2;
use focusdrive_pdm::interpolate::agent_reference;
use focusdrive_pdm::metrics::Version;
use focusdrive_pdm::prepare::PreparedScene;
use focusdrive_pdm::sampling::Sampling;
use focusdrive_pdm::scene::Scene;
use focusdrive_pdm::score::{ScoreError, ScoreOptions, Scorer};
use serde_json::Value;
use std::collections::HashMap;
use std::path::Path;

fn lines(name: &str) -> Vec<Value> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/pdm")
        .join(name);
    std::fs::read_to_string(p)
        .expect("fixture")
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect()
}

fn scorers() -> HashMap<String, Scorer> {
    lines("public_subset.jsonl")
        .into_iter()
        .map(|c| {
            let scene: Scene = serde_json::from_value(c["scene"].clone()).expect("scene");
            (
                scene.token.clone(),
                Scorer::new(PreparedScene::new(scene).expect("valid")),
            )
        })
        .collect()
}

#[test]
fn ten_four_and_two_hz_trajectories_match_upstream() {
    let scorers = scorers();
    let cases = lines("sampling.jsonl");
    assert_eq!(cases.len(), 43);
    let mut by_interval: HashMap<String, usize> = HashMap::new();
    let mut bad = Vec::new();
    for c in &cases {
        let id = c["id"].as_str().expect("id");
        let scorer = &scorers[c["token"].as_str().expect("token")];
        let interval = c["interval"].as_f64().expect("interval");
        *by_interval.entry(interval.to_string()).or_default() += 1;
        let poses: Vec<Se2> = serde_json::from_value(c["poses"].clone()).expect("poses");
        let horizon = poses.len() as f64 * interval;
        let sampling = Sampling::new(interval, Some(horizon)).expect("sampling");
        let reference = agent_reference(&scorer.scene().scene, &poses, interval);
        let want: Vec<[f64; 3]> = serde_json::from_value(c["ref"].clone()).expect("ref");
        for (k, (g, w)) in reference.iter().zip(&want).enumerate() {
            for (i, (a, b)) in [g.x, g.y, g.heading].iter().zip(w).enumerate() {
                if (a - b).abs() > 1e-9 {
                    bad.push(format!("{id} ref[{k}][{i}]: {a} vs {b}"));
                }
            }
        }
        let r = scorer
            .score(
                &poses,
                ScoreOptions::new(Version::V2).with_sampling(sampling),
            )
            .expect("scored");
        let exp = &c["expected"]["v2"];
        for m in ["nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc"] {
            let (got, want) = (
                r.scores.get(m).expect("column"),
                exp[m].as_f64().expect("value"),
            );
            let tol = if m == "ep" { 1e-9 } else { 0.0 };
            if (got - want).abs() > tol {
                bad.push(format!("{id} {m}: {got} vs {want}"));
            }
        }
        let want = exp["epdms"].as_f64().expect("epdms");
        if (r.score - want).abs() > 1e-9 {
            bad.push(format!("{id} epdms: {} vs {want}", r.score));
        }
    }
    assert!(bad.is_empty(), "{bad:#?}");
    assert_eq!(by_interval["0.1"], 19, "{by_interval:?}");
    assert_eq!(by_interval["0.25"], 12, "{by_interval:?}");
    assert_eq!(by_interval["0.5"], 12, "{by_interval:?}");
}

#[test]
fn ten_hz_poses_read_as_two_hz_are_refused_naming_both() {
    let scorers = scorers();
    let c = lines("sampling.jsonl")
        .into_iter()
        .find(|c| c["interval"].as_f64() == Some(0.1))
        .expect("a 10 Hz case");
    let scorer = &scorers[c["token"].as_str().expect("token")];
    let poses: Vec<Se2> = serde_json::from_value(c["poses"].clone()).expect("poses");
    let e = scorer
        .score(&poses, ScoreOptions::new(Version::V2))
        .expect_err("40 poses are not NAVSIM's 8");
    assert!(matches!(e, ScoreError::Sampling { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("40 poses (20 s at 0.5 s)") && msg.contains("says 8 poses"),
        "{msg}"
    );
    // Any length at 0.5 s, as upstream's `pdm_score` takes it: scored, over the first 4 s.
    let any = Sampling::new(0.5, None).expect("sampling");
    assert!(scorer
        .score(&poses, ScoreOptions::new(Version::V2).with_sampling(any))
        .is_ok());
}
