//! Shared helpers.

use std::path::{Path, PathBuf};

/// A fixture file of this crate.
pub fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// A JSON fixture.
pub fn read_json(name: &str) -> serde_json::Value {
    let path = fixture(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `|a − b| ≤ tol`, with both values in the message.
pub fn assert_close(a: f64, b: f64, tol: f64, what: &str) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tolerance {tol})");
}

/// A model's row with per-scene PDMS `pdms` and EPDMS `epdms` (their means in the tables),
/// every scene parsed, half with a focus span, greedy training PDMS `train_pdms`, no EC and no
/// displacement figures.
pub fn model_row(
    name: &str,
    pdms: Vec<f64>,
    epdms: Vec<f64>,
    train_pdms: Option<f64>,
) -> focusdrive_experiment::PlanScores {
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    focusdrive_experiment::PlanScores {
        row: name.into(),
        pdms: vec![("pdms".into(), mean(&pdms))],
        epdms: vec![("epdms".into(), mean(&epdms))],
        per_scene_pdms: pdms,
        per_scene_epdms: epdms,
        parse_rate: Some(1.0),
        focus_rate: Some(0.5),
        train_pdms,
        ec_scenes: 0,
        displacement: focusdrive_train::plan::Displacement {
            scenes: 0,
            ade: None,
            fde: None,
            distinct: 0,
            final_x_corr: None,
        },
    }
}
