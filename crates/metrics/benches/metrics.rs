//! `cargo bench -p focusdrive-metrics`: one 256×256 pair through all six metrics on
//! one core, per metric, and a dataset on all cores. The pairs are the golden pairs
//! (`../shared/golden/gaze`, or the committed subset), as in
//! `tools/bench/gaze_metrics.py`, the NumPy port of the same reference logic.

use criterion::{criterion_group, criterion_main, Criterion};
use focusdrive_metrics::{
    auc_borji, auc_judd, evaluate_all, evaluate_pair, read_map, AucInputs, BorjiFlavour, GazeMap,
    MetricOptions, NumpyLegacyRng,
};
use std::path::PathBuf;

fn golden_pairs() -> Vec<(GazeMap, GazeMap)> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let shared = root.join("../../../shared/golden/gaze");
    let dir = if shared.join("cases.json").is_file() {
        shared
    } else {
        root.join("tests/fixtures/gaze")
    };
    let cases: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("cases.json")).unwrap()).unwrap();
    cases["cases"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["degenerate"].is_null())
        .map(|c| {
            let read = |f: &str| read_map(&dir.join(c[f].as_str().unwrap()), None).unwrap().0;
            (read("pred"), read("gt"))
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let pairs = golden_pairs();
    let options = MetricOptions::default();
    let one_core = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    c.bench_function(
        &format!(
            "all six metrics, mean over {} pairs (per pair = time / {0})",
            pairs.len()
        ),
        |b| {
            b.iter(|| {
                for (p, g) in &pairs {
                    evaluate_pair(p, g, &options, &mut NumpyLegacyRng::new(0)).unwrap();
                }
            })
        },
    );
    let prepared: Vec<AucInputs> = pairs.iter().map(|(p, g)| AucInputs::new(p, g)).collect();
    c.bench_function("auc_judd only, all pairs", |b| {
        b.iter(|| {
            for inputs in &prepared {
                auc_judd(inputs);
            }
        })
    });
    c.bench_function("auc_borji only, all pairs", |b| {
        b.iter(|| {
            for inputs in &prepared {
                auc_borji(
                    inputs,
                    BorjiFlavour::Benchmark,
                    100,
                    &mut NumpyLegacyRng::new(0),
                );
            }
        })
    });
    c.bench_function("dataset of all pairs, one thread (evaluate_all)", |b| {
        b.iter(|| one_core.install(|| evaluate_all(&pairs, &options, 0)))
    });
    c.bench_function("dataset of all pairs, all cores (evaluate_all)", |b| {
        b.iter(|| evaluate_all(&pairs, &options, 0))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
