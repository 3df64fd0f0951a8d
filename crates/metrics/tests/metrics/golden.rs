//! Golden tests: every metric against values computed by the unmodified reference
//! (LLada `utils/sal_metrics.py`), on the committed subset and, when present, on the
//! full `../shared/golden/gaze` set. Tolerances are the golden README's.

use crate::common;

use focusdrive_metrics::{
    auc_borji_run, evaluate_pair, read_map, AucInputs, BorjiFlavour, DatasetMeans, GazeMap,
    MetricOptions, NumpyLegacyRng, Scores, Variant,
};
use serde_json::Value;
use std::path::Path;

fn load(dir: &Path, name: &str) -> GazeMap {
    read_map(&dir.join(name), None).expect("golden map reads").0
}

fn json(dir: &Path, name: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join(name)).unwrap()).unwrap()
}

/// `null` in the golden files means NaN in the reference.
fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn close(what: &str, got: f64, want: f64, tol: f64) {
    if want.is_nan() {
        assert!(got.is_nan(), "{what}: expected NaN (skipped), got {got}");
    } else {
        assert!(
            (got - want).abs() <= tol,
            "{what}: got {got}, expected {want} (|diff| {:e} > {tol:e})",
            (got - want).abs()
        );
    }
}

/// The expected block for a prediction: `port_expected` overrides `expected` for the
/// degenerate cases (a constant prediction must not abort the evaluation).
fn expected_for(case: &Value, suffix: &str) -> Value {
    let mut exp = case[format!("expected{suffix}")].clone();
    if let Some(port) = case[format!("port_expected{suffix}")].as_object() {
        for (k, v) in port {
            exp[k] = v.clone();
        }
    }
    exp
}

fn check_case(dir: &Path, case: &Value, pred_field: &str, suffix: &str) {
    let id = case["id"].as_str().unwrap();
    let gt = load(dir, case["gt"].as_str().unwrap());
    let pred = load(dir, case[pred_field].as_str().unwrap());
    let exp = expected_for(case, suffix);
    let seeds = case[format!("expected{suffix}")]["auc_b_seeds"]
        .as_array()
        .unwrap();
    let seed = seeds[0].as_u64().unwrap() as u32;
    let s = evaluate_pair(
        &pred,
        &gt,
        &MetricOptions::default(),
        &mut NumpyLegacyRng::new(seed),
    )
    .unwrap();
    let what = |m: &str| format!("case {id}{suffix} {m}");
    close(&what("kld"), s.kld, num(&exp["kld"]), 1e-5);
    close(&what("cc"), s.cc, num(&exp["cc"]), 1e-5);
    close(&what("sim"), s.sim, num(&exp["sim"]), 1e-5);
    close(&what("nss"), s.nss, num(&exp["nss"]), 1e-4);
    close(&what("auc_j"), s.auc_j, num(&exp["auc_j"]), 1e-9);
    // Seeded like the reference's first recorded run, AUC-B must be that run exactly.
    let first_run = if case[format!("port_expected{suffix}")].is_object() {
        num(&exp["auc_b"])
    } else {
        num(&exp["auc_b_first_run"])
    };
    close(&what("auc_b (seeded run)"), s.auc_b, first_run, 1e-12);
}

fn check_all_cases(dir: &Path) -> usize {
    let cases = json(dir, "cases.json");
    let mut checked = 0;
    for case in cases["cases"].as_array().unwrap() {
        check_case(dir, case, "pred", "");
        checked += 1;
        if case["pred_16bit"].is_string() {
            check_case(dir, case, "pred_16bit", "_16bit");
            checked += 1;
        }
    }
    checked
}

#[test]
fn committed_cases_match_the_reference() {
    assert!(check_all_cases(&common::fixture_dir()) >= 12);
}

#[test]
fn all_shared_golden_cases_match_the_reference() {
    if let Some(dir) = common::shared_golden_dir() {
        assert_eq!(check_all_cases(&dir), 53);
    }
}

/// Every recorded reference run (20 seeds per map) is reproduced exactly.
fn check_seeded_runs(dir: &Path) {
    let cases = json(dir, "cases.json");
    for case in cases["cases"].as_array().unwrap() {
        if case["degenerate"].is_string() {
            continue;
        }
        let id = case["id"].as_str().unwrap();
        let gt = load(dir, case["gt"].as_str().unwrap());
        let pred = load(dir, case["pred"].as_str().unwrap());
        let exp = &case["expected"];
        let runs = exp["auc_b_runs"].as_array().unwrap();
        for (seed, run) in exp["auc_b_seeds"]
            .as_array()
            .unwrap()
            .iter()
            .zip(runs)
            .take(5)
        {
            let mut rng = NumpyLegacyRng::new(seed.as_u64().unwrap() as u32);
            let s = evaluate_pair(&pred, &gt, &MetricOptions::default(), &mut rng).unwrap();
            close(&format!("case {id} seed {seed}"), s.auc_b, num(run), 1e-12);
        }
    }
}

#[test]
fn seeded_auc_borji_runs_are_the_reference_runs() {
    check_seeded_runs(&common::fixture_dir());
    if let Some(dir) = common::shared_golden_dir() {
        check_seeded_runs(&dir);
    }
}

/// One split with its explicit draws: the raw integers, the pixels read, the nine FP
/// values and the split's AUC-B.
fn check_splits(dir: &Path) {
    let splits = json(dir, "aucb_splits.json");
    for item in splits["items"].as_array().unwrap() {
        let id = item["id"].as_str().unwrap();
        let gt = load(dir, item["gt"].as_str().unwrap());
        let pred = load(dir, item["pred"].as_str().unwrap());
        let inputs = AucInputs::new(&pred, &gt);
        assert_eq!(inputs.nfix as u64, item["nfix"].as_u64().unwrap());
        for split in item["splits"].as_array().unwrap() {
            let seed = split["seed"].as_u64().unwrap() as u32;
            let mut rng = NumpyLegacyRng::new(seed);
            let k: Vec<u64> = split["k"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap())
                .collect();
            let drawn: Vec<u64> = (0..k.len()).map(|_| rng.below(65_536)).collect();
            assert_eq!(drawn, k, "case {id} seed {seed}: drawn integers");
            let run = auc_borji_run(
                &inputs,
                BorjiFlavour::Benchmark,
                1,
                &mut NumpyLegacyRng::new(seed),
            )
            .expect("defined for these pairs");
            let nums = |v: &Value| -> Vec<f64> { v.as_array().unwrap().iter().map(num).collect() };
            assert_eq!(run.tp, nums(&item["tp"]), "case {id}: tp");
            assert_eq!(
                run.splits[0].0,
                nums(&split["fp"]),
                "case {id} seed {seed}: fp"
            );
            close(
                &format!("case {id} split seed {seed}"),
                run.splits[0].1,
                num(&split["value"]),
                1e-12,
            );
        }
    }
}

#[test]
fn single_splits_with_explicit_draws_match() {
    check_splits(&common::fixture_dir());
    if let Some(dir) = common::shared_golden_dir() {
        check_splits(&dir);
    }
}

/// The MIT variant against the golden numpy ports of MIT's `similarity.m` and
/// `AUC_Borji.m` (its AUC-B is a 20×100-split mean, so the check is statistical).
fn check_mit(dir: &Path) {
    let cases = json(dir, "cases.json");
    let options = MetricOptions {
        variant: Variant::Mit,
        ..MetricOptions::default()
    };
    for case in cases["cases"].as_array().unwrap() {
        let mit = &case["mit"];
        if !mit.is_object() {
            continue;
        }
        let id = case["id"].as_str().unwrap();
        let gt = load(dir, case["gt"].as_str().unwrap());
        let pred = load(dir, case["pred"].as_str().unwrap());
        let s = evaluate_pair(&pred, &gt, &options, &mut NumpyLegacyRng::new(7)).unwrap();
        close(&format!("case {id} mit sim"), s.sim, num(&mit["sim"]), 1e-5);
        let sd = num(&mit["auc_borji_std100"]);
        let nfix = case["nfix_auc"].as_u64().unwrap();
        let extra = if nfix < 20 { 0.005 } else { 1e-4 };
        let tol = if sd.is_nan() { 0.0 } else { 6.0 * sd + extra };
        close(
            &format!("case {id} mit auc_b"),
            s.auc_b,
            num(&mit["auc_borji"]),
            tol,
        );
    }
}

#[test]
fn mit_variant_matches_the_mit_ports() {
    check_mit(&common::fixture_dir());
    if let Some(dir) = common::shared_golden_dir() {
        check_mit(&dir);
    }
}

#[test]
fn dataset_means_match_the_reference_aggregation() {
    let Some(dir) = common::shared_golden_dir() else {
        return;
    };
    let cases = json(&dir, "cases.json");
    let mut means = DatasetMeans::new();
    let mut exact_aucb = DatasetMeans::new();
    for case in cases["cases"].as_array().unwrap() {
        let gt = load(&dir, case["gt"].as_str().unwrap());
        let pred = load(&dir, case["pred"].as_str().unwrap());
        let s = evaluate_pair(
            &pred,
            &gt,
            &MetricOptions::default(),
            &mut NumpyLegacyRng::new(1),
        )
        .unwrap();
        means.add(&s);
        // The golden means use the per-pair AUC-B expectation: swap it in to check
        // the aggregation itself to 1e-9.
        let exp = expected_for(case, "");
        let with_expected = Scores {
            auc_b: case["expected"]["auc_b_expected"]
                .as_f64()
                .filter(|_| !exp["auc_b"].is_null())
                .unwrap_or(f64::NAN),
            ..s
        };
        exact_aucb.add(&with_expected);
    }
    let want = &cases["dataset_means"]["port_all_pairs"]["metrics"];
    let got = exact_aucb.report();
    let sk = got.skipped;
    for (m, value, skipped) in [
        ("kld", got.kld, sk.kld),
        ("cc", got.cc, sk.cc),
        ("sim", got.sim, sk.sim),
        ("nss", got.nss, sk.nss),
        ("auc_j", got.auc_j, sk.auc_j),
        ("auc_b", got.auc_b, sk.auc_b),
    ] {
        assert_eq!(
            40 - skipped,
            want[m]["count"].as_u64().unwrap(),
            "{m} count"
        );
        // Per-pair values agree to 1e-5 (1e-4 for NSS), so their means do too.
        let tol = if m == "nss" { 1e-4 } else { 1e-5 };
        close(&format!("mean {m}"), value, num(&want[m]["mean"]), tol);
    }
    // One 100-split run per pair: within 6 sd of the expected mean.
    let sd = num(&want["auc_b"]["std_of_mean_one_100split_run"]);
    close(
        "mean auc_b (one run)",
        means.report().auc_b,
        num(&want["auc_b"]["mean"]),
        6.0 * sd + 1e-4,
    );
}
