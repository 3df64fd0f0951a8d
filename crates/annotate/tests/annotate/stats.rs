//! Statistics: κ and medians against scikit-learn / NumPy, the Table-6 text table, and
//! agreement over double-reviewed scenes end to end.

use crate::common::{items, reviewed, Reviewed};
use focusdrive_annotate::stats::{cohen_kappa, median, Statistics};
use focusdrive_annotate::store::{Decision, DEFAULT_MAX_FOCI};
use focusdrive_annotate::ScreenConfig;
use focusdrive_data::sample::FocusCategory;
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// `tools/golden/agreement.py`: sklearn's `cohen_kappa_score` and NumPy's `median`.
#[test]
fn kappa_and_median_match_sklearn_and_numpy() {
    let text = std::fs::read_to_string(fixture("agreement/cases.json")).expect("fixture");
    let doc: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    let cases = doc["kappa"].as_array().expect("kappa cases");
    assert!(cases.len() >= 10);
    for (i, case) in cases.iter().enumerate() {
        let labels = |k: &str| -> Vec<String> {
            case[k]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_str().unwrap().to_string())
                .collect()
        };
        let pairs: Vec<(String, String)> =
            labels("first").into_iter().zip(labels("second")).collect();
        let ours = cohen_kappa(&pairs).expect("pairs");
        match case["kappa"].as_f64() {
            Some(k) => assert!((ours - k).abs() < 1e-12, "case {i}: {ours} vs sklearn {k}"),
            None => assert!(ours.is_nan(), "case {i}: sklearn gives NaN, we {ours}"),
        }
    }
    for case in doc["median"].as_array().unwrap() {
        let values: Vec<f64> = case["values"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(median(&values), case["median"].as_f64());
    }
}

fn accept(category: FocusCategory, cell: u32) -> Decision {
    Decision::Accept {
        candidate_id: None,
        cell,
        category,
        description: format!("a {}", category.name()),
        extra_foci: Vec::new(),
    }
}

#[test]
fn table_6_layout_and_agreement() {
    let config = ScreenConfig {
        double_review_every: 1,
        ..ScreenConfig::default()
    };
    let Reviewed {
        dir: _dir,
        db,
        mut store,
        annotators,
    } = reviewed(&config, &["alice", "bob"]);
    let (alice, bob) = (&annotators[0], &annotators[1]);
    let mut tokens: Vec<String> = items(&db)
        .into_iter()
        .filter(|(_, p)| *p == 1)
        .map(|(t, _)| t)
        .collect();
    tokens.sort();
    assert!(tokens.len() >= 6, "{}", tokens.len());
    // Pass 1 (alice): 3 vehicles, 1 traffic light, 1 rejection; taking the scenes' top
    // candidates for the first two so that the source rows fill.
    let plan = [
        Some((FocusCategory::Vehicle, 0)),
        Some((FocusCategory::Vehicle, 1)),
        Some((FocusCategory::Vehicle, 2)),
        Some((FocusCategory::TrafficLight, 3)),
        None,
    ];
    for (i, (t, p)) in tokens.iter().zip(plan).enumerate() {
        let d = match p {
            Some((category, cell)) => Decision::Accept {
                candidate_id: (i < 2).then(|| store.item(t, 1).unwrap().candidates[0].id),
                cell,
                category,
                description: format!("a {}", category.name()),
                extra_foci: Vec::new(),
            },
            None => Decision::Reject,
        };
        store.decide(alice, t, 1, 0, d, DEFAULT_MAX_FOCI).unwrap();
    }
    // Pass 2 (bob) on the first four: agrees on scene 0 (same cell), scene 1 (3 cells
    // right, 4 down: distance 5), rejects scene 2, calls scene 3 a stop sign.
    let cols = store.item(&tokens[0], 1).unwrap().scene.grid_cols;
    let second = [
        accept(FocusCategory::Vehicle, 0),
        accept(FocusCategory::Vehicle, 1 + 4 * cols + 3),
        Decision::Reject,
        accept(FocusCategory::StopSign, 3),
    ];
    for (t, d) in tokens.iter().zip(second) {
        store.decide(bob, t, 2, 0, d, DEFAULT_MAX_FOCI).unwrap();
    }
    let stats = Statistics::compute(&store, "navtrain").unwrap();
    assert_eq!(stats.annotated.count, 4);
    let shares: Vec<(String, Option<f64>)> = stats
        .categories
        .iter()
        .map(|c| (c.label.clone(), c.percent))
        .collect();
    assert_eq!(shares[0], ("Vehicle".into(), Some(75.0)));
    assert_eq!(shares[1], ("Traffic light".into(), Some(25.0)));
    assert_eq!(shares[5], ("Other".into(), Some(0.0)));
    // Four pairs: decisions (A,A) (A,A) (A,R) (A,A) → p_o = 3/4, p_e = 3/4·... by hand:
    // first annotator 4 A; second 3 A 1 R → p_e = (4·3 + 0·1)/16 = 0.75 → κ = 0.
    let a = &stats.agreement;
    assert_eq!((a.pairs, a.both_accepted), (4, 3));
    assert_eq!(a.decision_kappa, Some(0.0));
    // Categories over the three both-accepted: (V,V) (V,V) (TL,SS) → p_o = 2/3,
    // p_e = (3·2 … ) by hand: first V 2 TL 1, second V 2 SS 1 → p_e = 4/9 → κ = 0.4.
    assert!(
        (a.category_kappa.unwrap() - 0.4).abs() < 1e-12,
        "{:?}",
        a.category_kappa
    );
    // Distances 0, 5, 0 → median 0.
    assert_eq!(a.median_cell_distance, Some(0.0));
    let from_candidates: usize = stats.sources[..3].iter().map(|s| s.count).sum();
    assert_eq!((from_candidates, stats.sources[3].count), (2, 2));
    insta::assert_snapshot!("table_6", stats.to_text());
}
