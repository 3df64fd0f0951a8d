//! A small recipe end to end (two seeds, tiny budgets): every table, claim and file of the
//! report, then a resume after a lost stage reuses every finished run and evaluation and ends
//! with the same report.

use focusdrive_experiment::claims::rows;
use focusdrive_experiment::{run, write_report, Quiet, Recipe, Report};
use std::path::Path;

/// The demo's recipe at tiny budgets on two seeds.
fn small_recipe() -> Recipe {
    let mut r = Recipe::demo();
    r.name = "test".into();
    r.seeds = vec![3, 4];
    r.world.scenes = 10;
    r.overlays = 1;
    r.bootstrap_replicates = 200;
    if let Some(g) = &mut r.gaze {
        g.epochs = 1;
    }
    if let Some(p) = &mut r.plan {
        p.warmup_epochs = 1;
        p.sft_epochs = 1;
        p.grpo_steps = 2;
        p.grpo_scenes_per_step = 1;
        p.grpo_group = 2;
        p.grpo_eval_scenes = 2;
        p.max_new_tokens = 40;
        // Narrower and shallower than the demo's planner: the recipe's size reaches the base.
        p.planner_hidden = 48;
        p.planner_layers = 1;
    }
    r
}

/// The report without its timings (which no two runs share).
fn without_timings(mut v: serde_json::Value) -> serde_json::Value {
    match &mut v {
        serde_json::Value::Object(map) => {
            map.remove("seconds");
            for x in map.values_mut() {
                *x = without_timings(x.take());
            }
        }
        serde_json::Value::Array(items) => {
            for x in items.iter_mut() {
                *x = without_timings(x.take());
            }
        }
        _ => {}
    }
    v
}

fn modified(path: &Path) -> std::time::SystemTime {
    std::fs::metadata(path)
        .and_then(|m| m.modified())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_small_recipe_runs_end_to_end_and_resumes_to_the_same_report() {
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("exp");
    let recipe = small_recipe();
    let first = Report::new(&recipe, run(&recipe, &out, &Quiet).expect("runs"), 0.0);
    let files = write_report(&first, &out).expect("report files");
    for name in ["report.md", "report.json", "deltas.png", "grpo.png"] {
        assert!(files.contains(&out.join(name)), "{name} in {files:?}");
    }
    // Every seed's planners start from a base of the recipe's size.
    for seed in &recipe.seeds {
        let config = out.join(format!("seed-{seed}/plan/base/config.json"));
        let config: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&config).expect("base config"))
                .expect("json");
        assert_eq!(config["text_config"]["hidden_size"], 48, "seed {seed}");
        assert_eq!(config["text_config"]["num_hidden_layers"], 1, "seed {seed}");
    }
    assert!(
        first.markdown().contains("(48-wide, 1-layer planners)"),
        "the report names the planners' size"
    );
    // Every seed scored every navtest sample (2 scenes per seed; a log scene gives 4 samples).
    assert_eq!(first.test_scenes.len(), 2);
    for (seed, &n) in first.seeds.iter().zip(&first.test_scenes) {
        assert!(n >= 2, "{n} navtest samples");
        for row in seed.plans.iter().filter(|p| p.parse_rate.is_some()) {
            assert_eq!(row.per_scene_epdms.len(), n, "{}", row.row);
        }
    }
    let names: Vec<&str> = first.pdms.iter().map(|r| r.row.as_str()).collect();
    for row in [
        "Human",
        "Constant velocity",
        "PDM-Closed",
        rows::TEXT_COT_SFT,
        rows::TEXT_COT_RFT,
        rows::FOCUSDRIVE_SFT,
        rows::FOCUSDRIVE_RFT,
    ] {
        assert!(names.contains(&row), "row {row} in {names:?}");
    }
    // Means over two seeds have intervals; the claims of this recipe are all there.
    let fd = first
        .epdms
        .iter()
        .find(|r| r.row == rows::FOCUSDRIVE_SFT)
        .expect("FocusDrive row");
    let epdms = fd.columns.iter().find(|c| c.0 == "epdms").expect("EPDMS").1;
    assert!(epdms.has_interval() && epdms.n == 2, "{epdms:?}");
    assert_eq!(first.claims.len(), 9, "{:?}", first.claims);
    assert_eq!(first.gaze.len(), 2);
    assert_eq!(first.grpo.len(), 2);
    assert!(out.join("seed-3/overlays/centre_bias.png").is_file());
    // A stage lost (seed 4's FocusDrive GRPO run and its evaluation, as after a kill during
    // it): the next run redoes only that, reusing every other run.
    // A finished run's checkpoint (written once, at its last step) is not written again.
    let sft = out.join("seed-3/plan/sft-focusdrive-warmup");
    let keep = std::fs::read_dir(&sft)
        .expect("the SFT run")
        .map(|e| e.expect("entry").path())
        .find(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("checkpoint-"))
        })
        .expect("a checkpoint")
        .join(focusdrive_train::STATE_FILE);
    let kept = modified(&keep);
    // A finished evaluation is not scored again either (its EC column is empty: single frames).
    let scored = out.join("seed-3/plan/eval-sft-focusdrive-warmup/result.json");
    let scored_at = modified(&scored);
    let lost = out.join("seed-4/plan/grpo-focusdrive-warmup");
    std::fs::remove_dir_all(&lost).expect("remove");
    std::fs::remove_dir_all(out.join("seed-4/plan/eval-rft-focusdrive-warmup")).expect("remove");
    let again = Report::new(&recipe, run(&recipe, &out, &Quiet).expect("resumes"), 0.0);
    assert_eq!(modified(&keep), kept, "a finished run was trained again");
    assert_eq!(
        modified(&scored),
        scored_at,
        "a finished evaluation was redone"
    );
    assert!(lost.join("model").is_dir());
    assert_eq!(without_timings(first.json()), without_timings(again.json()));
    // Another recipe in the same folder is refused before any work.
    let mut other = recipe.clone();
    other.world.scenes = 11;
    let err = run(&other, &out, &Quiet).expect_err("another recipe");
    assert!(err.to_string().contains("world"), "{err}");
}

/// A GRPO trace stores a step without a value (a log line that lacks the key) as JSON null and
/// reads it back as NaN, at the same step: the stored result of a stage stays readable.
#[test]
fn a_grpo_trace_stores_missing_values_as_null_and_reads_them_back_as_nan() {
    let trace = focusdrive_experiment::GrpoTrace {
        row: rows::FOCUSDRIVE_RFT.into(),
        steps: 3,
        reward: vec![0.25, f64::NAN, 0.5],
        parse_rate: vec![f64::NAN, 1.0, 0.5],
        focus_rate: vec![0.0, 0.0, f64::NAN],
        skipped: vec![0.0, 0.5, 0.0],
        kl: vec![f64::NAN, f64::NAN, 0.01],
    };
    let text = serde_json::to_string(&trace).expect("serialises");
    let json: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    assert_eq!(json["reward"], serde_json::json!([0.25, null, 0.5]));
    assert_eq!(json["kl"], serde_json::json!([null, null, 0.01]));
    let back: focusdrive_experiment::GrpoTrace = serde_json::from_str(&text).expect("reads back");
    let same = |a: &[f64], b: &[f64]| {
        a.len() == b.len()
            && a.iter()
                .zip(b)
                .all(|(x, y)| x == y || (x.is_nan() && y.is_nan()))
    };
    assert_eq!(back.row, trace.row);
    assert_eq!(back.steps, 3);
    for (a, b) in [
        (&back.reward, &trace.reward),
        (&back.parse_rate, &trace.parse_rate),
        (&back.focus_rate, &trace.focus_rate),
        (&back.skipped, &trace.skipped),
        (&back.kl, &trace.kl),
    ] {
        assert!(same(a, b), "{b:?} read back as {a:?}");
    }
}
