//! Scoring speed over the golden scenes (`../shared/golden/pdm/public.jsonl`): one proposal per
//! scene on one core, the same over all cores, the first score of a scene from scratch (which
//! also validates and prepares the scene and simulates PDM-Closed and the human; the reference
//! side is upstream `pdm_score` on the same cases, interleaved by
//! `tools/bench/pdm_vs_upstream.py`), and a GRPO group of 16 proposals per scene through
//! `score_many` (the Rust side of `tools/bench/python_pdm.py`, which times the same groups from
//! Python). Skips with a note when the shared folder is absent.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use focusdrive_pdm::geometry::Se2;
use focusdrive_pdm::metrics::Version;
use focusdrive_pdm::prepare::PreparedScene;
use focusdrive_pdm::sampling::Sampling;
use focusdrive_pdm::scene::Scene;
use focusdrive_pdm::score::{ScoreOptions, Scorer};
use rayon::prelude::*;
use std::path::Path;

fn load() -> Option<Vec<(Scene, Vec<Se2>)>> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/golden/pdm/public.jsonl");
    let Ok(text) = std::fs::read_to_string(&p) else {
        println!(
            "SKIP: {} not found (shared golden folder absent)",
            p.display()
        );
        return None;
    };
    let mut out = Vec::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let v: serde_json::Value = serde_json::from_str(line).ok()?;
        let scene: Scene = serde_json::from_value(v["scene"].clone()).ok()?;
        let poses: Vec<Se2> = serde_json::from_value(v["trajectory"]["poses"].clone()).ok()?;
        out.push((scene, poses));
    }
    Some(out)
}

fn bench(c: &mut Criterion) {
    let Some(cases) = load() else { return };
    let n = cases.len() as u64;
    // As the golden cases were scored: 0.5 s poses, any length.
    let opts =
        ScoreOptions::new(Version::V2).with_sampling(Sampling::new(0.5, None).expect("sampling"));
    let scorers: Vec<Scorer> = cases
        .iter()
        .map(|(s, _)| Scorer::new(PreparedScene::new(s.clone()).expect("valid")))
        .collect();
    // Warm the per-scene caches (PDM-Closed and human baselines).
    for (s, (_, p)) in scorers.iter().zip(&cases) {
        let _ = s.score(p, opts);
    }
    let mut g = c.benchmark_group("pdm_v2");
    g.throughput(Throughput::Elements(n));
    g.sample_size(20);
    g.bench_function("proposal_single_core", |b| {
        b.iter(|| {
            for (s, (_, p)) in scorers.iter().zip(&cases) {
                criterion::black_box(s.score(p, opts).ok());
            }
        })
    });
    g.bench_function("proposal_all_cores", |b| {
        b.iter(|| {
            scorers
                .par_iter()
                .zip(cases.par_iter())
                .for_each(|(s, (_, p))| {
                    criterion::black_box(s.score(p, opts).ok());
                })
        })
    });
    // From scratch: validate and prepare the scene, simulate and score PDM-Closed, the human and
    // the proposal. Copying the parsed scenes (the owned input) is setup, not timed.
    g.bench_function("cold_scene_single_core", |b| {
        b.iter_batched(
            || cases.clone(),
            |owned| {
                for (scene, p) in owned {
                    let s = Scorer::new(PreparedScene::new(scene).expect("valid"));
                    criterion::black_box(s.score(&p, opts).ok());
                }
            },
            BatchSize::LargeInput,
        )
    });
    g.bench_function("cold_scene_all_cores", |b| {
        b.iter_batched(
            || cases.clone(),
            |owned| {
                owned.into_par_iter().for_each(|(scene, p)| {
                    let s = Scorer::new(PreparedScene::new(scene).expect("valid"));
                    criterion::black_box(s.score(&p, opts).ok());
                })
            },
            BatchSize::LargeInput,
        )
    });
    // Proposal k of 16: the case's trajectory with x scaled by 1 + (k − 8)/40, as
    // tools/bench/python_pdm.py builds them.
    let groups: Vec<Vec<Vec<Se2>>> = cases
        .iter()
        .map(|(_, p)| {
            (0..16)
                .map(|k| {
                    let f = 1.0 + (k as f64 - 8.0) / 40.0;
                    p.iter()
                        .map(|q| Se2::new(q.x * f, q.y, q.heading))
                        .collect()
                })
                .collect()
        })
        .collect();
    g.throughput(Throughput::Elements(n));
    g.bench_function("group16_score_many", |b| {
        b.iter(|| {
            for (s, group) in scorers.iter().zip(&groups) {
                let refs: Vec<&[Se2]> = group.iter().map(Vec::as_slice).collect();
                criterion::black_box(s.score_many(&refs, opts));
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
