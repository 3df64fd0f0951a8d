//! `focusdrive plan warmup|sft|grpo|predict|eval` run as a user runs them, on a small synthetic world:
//! the commands chain (the warm-up in padded micro-batches of 2, GRPO in bf16 compute, eval and
//! predict with bf16 weights), resume and refuse another run in the same folder.

use crate::common::{focusdrive, ok, read_json, s};
use std::path::Path;

#[test]
fn warmup_sft_grpo_screen_predict_eval_chain() {
    let tmp = tempfile::tempdir().expect("tmp");
    let world = tmp.path().join("world");
    ok(&focusdrive(&[
        "world",
        "generate",
        "--scenes",
        "15",
        "--seed",
        "40",
        "--out",
        s(&world),
        "--width",
        "256",
        "--height",
        "144",
    ]));
    let warm = tmp.path().join("warm");
    let out = ok(&focusdrive(&[
        "plan",
        "warmup",
        "--data",
        s(&world),
        "--model",
        "tiny",
        "--out",
        s(&warm),
        "--steps",
        "3",
        "--batch-size",
        "2",
        "--padded-batches",
        "--grad-accum",
        "1",
        "--warmup-steps",
        "1",
        "--lr",
        "1e-3",
        "--eval-split",
        "none",
    ]));
    assert!(out.contains("trained 3 steps"), "{out}");
    assert!(warm.join("model/focusdrive.json").is_file());
    // The micro-batches of 2 ran padded, and the run's identity says so.
    let run = read_json(&warm.join("run.json"));
    assert_eq!(
        run["run"]["padded_batches"],
        serde_json::json!(true),
        "{run}"
    );
    let sft = tmp.path().join("sft");
    let out = ok(&focusdrive(&[
        "plan",
        "sft",
        "--data",
        s(&world),
        "--model",
        s(&warm.join("model")),
        "--out",
        s(&sft),
        "--steps",
        "4",
        "--batch-size",
        "1",
        "--grad-accum",
        "1",
        "--warmup-steps",
        "1",
        "--lr",
        "1e-3",
        "--max-new-tokens",
        "24",
    ]));
    assert!(
        out.contains("trained 4 steps") && out.contains("EPDMS"),
        "{out}"
    );
    assert!(sft.join("log.jsonl").is_file() && sft.join("run.json").is_file());
    // Resuming a finished run does not train again; another variant in the same folder is refused.
    let again = ok(&focusdrive(&[
        "plan",
        "sft",
        "--data",
        s(&world),
        "--model",
        s(&warm.join("model")),
        "--out",
        s(&sft),
        "--steps",
        "4",
        "--batch-size",
        "1",
        "--grad-accum",
        "1",
        "--warmup-steps",
        "1",
        "--lr",
        "1e-3",
        "--max-new-tokens",
        "24",
    ]));
    assert!(again.contains("resumed from step 4"), "{again}");
    let refused = focusdrive(&[
        "plan",
        "sft",
        "--data",
        s(&world),
        "--model",
        s(&warm.join("model")),
        "--out",
        s(&sft),
        "--steps",
        "4",
        "--batch-size",
        "1",
        "--grad-accum",
        "1",
        "--warmup-steps",
        "1",
        "--lr",
        "1e-3",
        "--variant",
        "text-cot",
    ]);
    assert_eq!(refused.status.code(), Some(1));
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        err.contains("another run") && err.contains("variant"),
        "{err}"
    );

    let model = sft.join("model");
    // GRPO on the SFT planner in bf16 compute (policy and reference): two steps of G = 4, greedy
    // decoding of 2 training scenes before and after, the log and the curves.
    let grpo = tmp.path().join("grpo");
    let out = ok(&focusdrive(&[
        "plan",
        "grpo",
        "--data",
        s(&world),
        "--model",
        s(&model),
        "--out",
        s(&grpo),
        "--steps",
        "2",
        "--group",
        "4",
        "--max-new-tokens",
        "24",
        "--train-eval-scenes",
        "2",
        "--eval-split",
        "none",
        "--bf16",
    ]));
    assert!(
        out.contains("trained 2 steps") && out.contains("greedy PDMS on 2 training scenes"),
        "{out}"
    );
    assert_eq!(read_json(&grpo.join("run.json"))["compute_dtype"], "bf16");
    assert!(grpo.join("curves.png").is_file() && grpo.join("model/focusdrive.json").is_file());
    let log = std::fs::read_to_string(grpo.join("log.jsonl")).expect("GRPO log");
    assert_eq!(log.lines().count(), 2);
    assert!(log.lines().all(|l| l.contains("\"reward\"")), "{log}");
    // The planner as the annotation tool's model source: screening runs it on every sample.
    let db = tmp.path().join("ann.sqlite");
    let screened = ok(&focusdrive(&[
        "annotate",
        "screen",
        "--data",
        s(&world),
        "--split",
        "navtest",
        "--db",
        s(&db),
        "--model",
        s(&model),
        "--max-new-tokens",
        "24",
    ]));
    assert!(screened.contains("samples screened"), "{screened}");
    let samples = std::fs::read_to_string(world.join("navtest/samples.jsonl")).expect("samples");
    let token = serde_json::from_str::<serde_json::Value>(samples.lines().next().unwrap()).unwrap()
        ["token"]
        .as_str()
        .unwrap()
        .to_string();
    let overlay = tmp.path().join("pred.png");
    let predict = |extra: &[&str]| {
        let mut args = vec![
            "plan",
            "predict",
            "--model",
            s(&model),
            "--data",
            s(&world),
            "--token",
            &token,
            "--max-new-tokens",
            "24",
        ];
        args.extend_from_slice(extra);
        ok(&focusdrive(&args))
    };
    let json = predict(&["--overlay", s(&overlay)]);
    let p: serde_json::Value = serde_json::from_str(&json).expect("prediction JSON");
    assert_eq!(p["token"], token.as_str());
    assert!(
        p["outcome"]["status"].is_string() && p["completion"].is_string(),
        "{p}"
    );
    let img = image::open(&overlay).expect("overlay PNG");
    assert_eq!(
        img.height(),
        256,
        "front image beside a 256-px bird's-eye view"
    );

    let plan_eval = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "plan",
            "eval",
            "--model",
            s(&model),
            "--data",
            s(&world),
            "--out",
            s(out),
            "--max-new-tokens",
            "24",
        ];
        args.extend_from_slice(extra);
        ok(&focusdrive(&args))
    };
    let eval = tmp.path().join("eval");
    let out = plan_eval(&eval, &["--baselines"]);
    assert!(
        out.contains("Constant velocity") && out.contains("PDM-Closed"),
        "{out}"
    );
    for f in [
        "pdms.txt",
        "epdms.txt",
        "eval.json",
        "rows.jsonl",
        "trajectories.jsonl",
        "subscores.png",
    ] {
        assert!(eval.join(f).is_file(), "{f}");
    }
    let scenes = samples.lines().filter(|l| !l.trim().is_empty()).count();
    let rows = std::fs::read_to_string(eval.join("rows.jsonl")).unwrap();
    assert_eq!(
        rows.lines().count(),
        scenes,
        "every navtest scene has a row"
    );
    let table = std::fs::read_to_string(eval.join("epdms.txt")).unwrap();
    assert!(
        table.contains(&format!("{scenes} scenes:")) && table.contains("unparseable"),
        "{table}"
    );

    // The same planner held in bf16 (`--bf16`: weights and compute), on two scenes.
    let eval16 = tmp.path().join("eval-bf16");
    plan_eval(&eval16, &["--limit", "2", "--bf16"]);
    let rows = std::fs::read_to_string(eval16.join("rows.jsonl")).unwrap();
    assert_eq!(rows.lines().count(), 2, "{rows}");
    let json = predict(&["--bf16"]);
    let p: serde_json::Value = serde_json::from_str(&json).expect("bf16 prediction JSON");
    assert!(p["completion"].is_string(), "{p}");
}

/// The demo's planning settings (`demo --planner-sft-only`: the demo's world, warm-up and SFT,
/// unchanged): the FocusDrive SFT planner parses at least 95 % of navtest and beats constant
/// velocity on EPDMS.
#[test]
fn demo_planner_parses_and_beats_constant_velocity_on_epdms() {
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("demo");
    let stdout = ok(&focusdrive(&[
        "demo",
        "--out",
        s(&out),
        "--planner-sft-only",
    ]));
    assert!(stdout.contains("## Table 3"), "{stdout}");
    let v = read_json(&out.join("report.json"));
    assert!(
        v["gaze"].as_array().expect("gaze rows").is_empty(),
        "no gaze stage: {v}"
    );
    let plans = v["seeds"][0]["plans"].as_array().expect("plans");
    let row = |name: &str| {
        plans
            .iter()
            .find(|p| p["row"] == name)
            .unwrap_or_else(|| panic!("no row {name}: {plans:?}"))
    };
    let epdms = |name: &str| {
        row(name)["epdms"]
            .as_array()
            .expect("EPDMS columns")
            .iter()
            .find(|c| c[0] == "epdms")
            .and_then(|c| c[1].as_f64())
            .expect("EPDMS")
    };
    let parse = row("FocusDrive SFT")["parse_rate"]
        .as_f64()
        .expect("parse rate");
    assert!(parse >= 0.95, "parse rate {parse}");
    let (model, cv) = (epdms("FocusDrive SFT"), epdms("Constant velocity"));
    assert!(model > cv, "EPDMS {model} vs constant velocity {cv}");
    assert!(plans.iter().all(|p| p["row"] != "Text CoT SFT"));
    let report = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    assert!(report.contains("Constant velocity") && report.contains("FocusDrive SFT"));
    assert_eval_equals_pdm_score(
        &out.join("seed-0/world"),
        &out.join("seed-0/plan/eval-sft-focusdrive-warmup"),
    );
    assert!(
        std::fs::read_dir(out.join("seed-0/overlays"))
            .expect("overlays")
            .count()
            >= 4
    );
}

/// `plan eval`'s model row equals `pdm score` of the trajectories it wrote (unparseable
/// completions have none: missing, counted as 0), column by column, for both versions.
fn assert_eval_equals_pdm_score(world: &Path, eval: &Path) {
    let doc = read_json(&eval.join("eval.json"));
    for (version, key) in [("v1", "pdms"), ("v2", "epdms")] {
        let scored = ok(&focusdrive(&[
            "pdm",
            "score",
            "--scenes",
            s(&world.join("navtest/pdm_scenes.jsonl")),
            "--trajectories",
            s(&eval.join("trajectories.jsonl")),
            "--version",
            version,
            "--allow-missing",
            "--failed-as-zero",
        ]));
        let means = doc["methods"][0][key]["means"]
            .as_object()
            .unwrap_or_else(|| panic!("{key} means in {doc}"));
        let mut compared = 0;
        for line in scored.lines() {
            let cells: Vec<&str> = line.split_whitespace().collect();
            let [col, mean, _n] = cells[..] else { continue };
            let Some(theirs) = means.get(col).map(|m| &m["mean"]) else {
                continue;
            };
            match (mean.parse::<f64>(), theirs.as_f64()) {
                (Ok(m), Some(t)) if m.is_finite() => {
                    assert!(
                        (m - t).abs() < 5e-5,
                        "{version} {col}: pdm score {m}, plan eval {t}"
                    )
                }
                (Ok(m), None) => assert!(m.is_nan(), "{version} {col}: {m} vs null"),
                (Ok(_), Some(t)) => panic!("{version} {col}: pdm score NaN, plan eval {t}"),
                (Err(_), _) => continue,
            }
            compared += 1;
        }
        assert!(
            compared >= 7,
            "{version}: {compared} columns compared in\n{scored}"
        );
    }
}
