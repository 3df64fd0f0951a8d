//! `stats` against `tools/golden/intervals.py` (SciPy's t interval, NumPy's percentile
//! bootstrap on the legacy MT19937 stream).

use crate::common::{assert_close, read_json};
use focusdrive_experiment::stats::{mean_interval, paired_bootstrap, t_quantile};

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().expect("a number")
}

#[test]
fn t_quantiles_equal_scipy() {
    let doc = read_json("intervals.json");
    for row in doc["t_quantiles"].as_array().expect("rows") {
        let df = f(&row["df"]);
        assert_close(
            t_quantile(0.975, df),
            f(&row["q"]),
            1e-10,
            &format!("df {df}"),
        );
    }
}

#[test]
fn mean_intervals_equal_scipy_t_interval() {
    let doc = read_json("intervals.json");
    for case in doc["mean_intervals"].as_array().expect("cases") {
        let values: Vec<f64> = case["values"]
            .as_array()
            .expect("values")
            .iter()
            .map(f)
            .collect();
        let i = mean_interval(&values);
        assert_close(i.mean, f(&case["mean"]), 1e-12, "mean");
        assert_close(i.lo, f(&case["lo"]), 1e-10, "lo");
        assert_close(i.hi, f(&case["hi"]), 1e-10, "hi");
    }
}

#[test]
fn paired_bootstrap_equals_numpy_draws_and_percentiles() {
    let doc = read_json("intervals.json");
    for case in doc["bootstraps"].as_array().expect("cases") {
        let pairs: Vec<Vec<(f64, f64)>> = case["pairs"]
            .as_array()
            .expect("seeds")
            .iter()
            .map(|seed| {
                seed.as_array()
                    .expect("pairs")
                    .iter()
                    .map(|p| (f(&p[0]), f(&p[1])))
                    .collect()
            })
            .collect();
        let reps = case["replicates"].as_u64().expect("replicates") as usize;
        let seed = case["seed"].as_u64().expect("seed") as u32;
        let i = paired_bootstrap(&pairs, reps, seed);
        assert_close(i.mean, f(&case["mean"]), 1e-12, "mean");
        assert_close(i.lo, f(&case["lo"]), 1e-12, "lo");
        assert_close(i.hi, f(&case["hi"]), 1e-12, "hi");
    }
}

#[test]
fn one_value_has_a_mean_but_no_interval() {
    let i = mean_interval(&[0.7]);
    assert_eq!(i.mean, 0.7);
    assert!(!i.has_interval());
    let b = paired_bootstrap(&[vec![(0.9, 0.5)]], 100, 0);
    assert!((b.mean - 0.4).abs() < 1e-15 && !b.has_interval());
}
