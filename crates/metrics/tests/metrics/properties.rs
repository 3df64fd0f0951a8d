//! Invariants of the metrics on random maps (proptest).

use focusdrive_metrics::{
    correlation, evaluate_pair, similarity, GazeMap, MetricOptions, NumpyLegacyRng, Variant,
};
use proptest::prelude::*;

const W: usize = 24;
const H: usize = 16;

/// Random non-constant maps with values in [0, 1] (8-bit levels, as image files hold).
fn map() -> impl Strategy<Value = Vec<f32>> {
    prop::collection::vec(0u8..=255, W * H)
        .prop_filter("non-constant", |v| v.iter().any(|&x| x != v[0]))
        .prop_map(|v| v.into_iter().map(|l| l as f32 / 255.0).collect())
}

fn scores(pred: &[f32], gt: &[f32], variant: Variant) -> focusdrive_metrics::Scores {
    let p = GazeMap::new(W, H, pred.to_vec()).unwrap();
    let g = GazeMap::new(W, H, gt.to_vec()).unwrap();
    let options = MetricOptions {
        variant,
        ..MetricOptions::default()
    };
    evaluate_pair(&p, &g, &options, &mut NumpyLegacyRng::new(3)).unwrap()
}

proptest! {
    #[test]
    fn identical_maps_score_perfectly(m in map()) {
        let s = scores(&m, &m, Variant::Benchmark);
        prop_assert!((s.cc - 1.0).abs() < 1e-9, "cc {}", s.cc);
        prop_assert!(s.kld.abs() < 1e-4, "kld {}", s.kld);
        // Benchmark SIM compares mm(P) with G/ΣG: equal only when min G = 0.
        let m0: Vec<f32> = {
            let lo = m.iter().cloned().fold(f32::INFINITY, f32::min);
            m.iter().map(|v| v - lo).collect()
        };
        let s0 = scores(&m0, &m0, Variant::Benchmark);
        prop_assert!((s0.sim - 1.0).abs() < 1e-6, "sim {}", s0.sim);
        let mit = scores(&m, &m, Variant::Mit);
        prop_assert!((mit.sim - 1.0).abs() < 1e-6, "mit sim {}", mit.sim);
    }

    #[test]
    fn correlation_is_symmetric(a in map(), b in map()) {
        prop_assert!((correlation(&a, &b) - correlation(&b, &a)).abs() < 1e-12);
    }

    #[test]
    fn similarity_is_in_unit_interval(a in map(), b in map()) {
        let s = similarity(&a, &b);
        prop_assert!((0.0..=1.0 + 1e-12).contains(&s), "sim {}", s);
        let all = scores(&a, &b, Variant::Benchmark);
        prop_assert!((0.0..=1.0).contains(&all.auc_j), "auc_j {}", all.auc_j);
        prop_assert!(all.kld >= -1e-6, "kld {}", all.kld);
    }

    #[test]
    fn arbitrary_floats_never_panic(
        a in prop::collection::vec(prop::num::f32::ANY, W * H),
        b in prop::collection::vec(prop::num::f32::ANY, W * H),
    ) {
        let _ = scores(&a, &b, Variant::Benchmark);
        let _ = scores(&a, &b, Variant::Mit);
    }
}

#[test]
fn degenerate_inputs_give_nan_not_a_panic() {
    let constant = vec![0.5f32; W * H];
    let zeros = vec![0.0f32; W * H];
    let mut blob = vec![0.0f32; W * H];
    blob[5 * W + 7] = 1.0;
    let s = scores(&constant, &blob, Variant::Benchmark);
    assert!(s.sim.is_nan() && s.nss.is_nan() && s.auc_j.is_nan() && s.auc_b.is_nan());
    assert_eq!(s.cc, 0.0);
    let e = scores(&blob, &zeros, Variant::Benchmark);
    assert_eq!((e.kld, e.cc, e.auc_j), (0.0, 0.0, 0.5));
    assert!(e.sim.is_nan() && e.nss.is_nan() && e.auc_b.is_nan());
    let mut with_nan = blob.clone();
    with_nan[0] = f32::NAN;
    let n = scores(&with_nan, &blob, Variant::Benchmark);
    assert!(n.auc_j.is_nan() && n.auc_b.is_nan() && n.sim.is_nan());
}

#[test]
fn size_mismatch_is_an_error() {
    let a = GazeMap::new(4, 4, vec![0.0; 16]).unwrap();
    let b = GazeMap::new(8, 2, vec![0.0; 16]).unwrap();
    let err = evaluate_pair(
        &a,
        &b,
        &MetricOptions::default(),
        &mut NumpyLegacyRng::new(0),
    )
    .unwrap_err();
    assert_eq!(err.to_string(), "prediction is 4×4 but ground truth is 8×2");
    assert!(GazeMap::new(3, 3, vec![0.0; 8]).is_err());
}
