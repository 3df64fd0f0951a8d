//! The dataset table as `eval gaze`, `gaze eval` and the demo print it, and its JSON: snapshots
//! of the text (insta), including groups whose means have no value (issue #12: they printed
//! `0.0000`).

use focusdrive_metrics::table::{render_table, rows_json};
use focusdrive_metrics::{DatasetMeans, MeanReport, Scores};

fn scores(kld: f64, cc: f64, sim: f64, nss: f64, auc_j: f64, auc_b: f64) -> Scores {
    Scores {
        kld,
        cc,
        sim,
        nss,
        auc_j,
        auc_b,
    }
}

fn report(pairs: &[Scores]) -> MeanReport {
    let mut m = DatasetMeans::new();
    for s in pairs {
        m.add(s);
    }
    m.report()
}

fn rows() -> Vec<(String, MeanReport)> {
    let nan = f64::NAN;
    let normal = report(&[
        scores(1.25, 0.5, 0.4, 1.5, 0.875, 0.75),
        scores(0.75, 0.25, nan, 0.5, 0.625, nan),
    ]);
    // A constant prediction against an all-zero map: SIM, NSS, AUC-B undefined.
    let flat = report(&[scores(0.0, 0.0, nan, nan, 0.5, nan)]);
    let empty = report(&[]);
    vec![
        ("Normal".into(), normal),
        ("Flat".into(), flat),
        ("Empty".into(), empty),
    ]
}

#[test]
fn table_with_skipped_and_undefined_means() {
    insta::assert_snapshot!(render_table(&rows()));
}

#[test]
fn undefined_means_are_null_with_a_reason_in_json() {
    let v = rows_json(&rows());
    assert!(v["Flat"]["sim"].is_null() && v["Flat"]["nss"].is_null());
    assert_eq!(v["Flat"]["auc_j"], serde_json::json!(0.5 / (1.0 + 1e-5)));
    assert_eq!(
        v["Flat"]["undefined"]["sim"],
        "its 1 value was NaN (a constant prediction or an all-zero ground truth)"
    );
    assert_eq!(v["Empty"]["count"], 0);
    assert_eq!(v["Empty"]["undefined"]["kld"], "no pairs to average");
    assert!(v["Normal"].get("undefined").is_none());
    assert_eq!(v["Normal"]["skipped"]["sim"], 1);
}
