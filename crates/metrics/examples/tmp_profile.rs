use focusdrive_metrics::*;
fn main() {
    let dir = std::path::PathBuf::from("/work/shared/golden/gaze");
    let cases: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("cases.json")).unwrap()).unwrap();
    let pairs: Vec<_> = cases["cases"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["degenerate"].is_null())
        .map(|c| {
            let r = |f: &str| read_map(&dir.join(c[f].as_str().unwrap()), None).unwrap().0;
            (r("pred"), r("gt"))
        })
        .collect();
    let reps = if std::env::var("ONCE").is_ok() { 1 } else { 20 };
    let time = |name: &str, f: &dyn Fn(&GazeMap, &GazeMap) -> f64| {
        let t = std::time::Instant::now();
        let mut acc = 0.0;
        for _ in 0..reps {
            for (p, g) in &pairs {
                acc += f(p, g);
            }
        }
        eprintln!(
            "{name:>10}: {:?} per pair ({acc:.3})",
            t.elapsed() / (reps * pairs.len()) as u32
        );
    };
    time("all", &|p, g| {
        evaluate_pair(p, g, &MetricOptions::default(), &mut NumpyLegacyRng::new(0))
            .unwrap()
            .auc_b
    });
    time("kld", &|p, g| kl_divergence(p.values(), g.values()));
    time("cc", &|p, g| correlation(p.values(), g.values()));
    time("sim", &|p, g| similarity(p.values(), g.values()));
    time("nss", &|p, g| nss(p.values(), g.values()));
    time("aucinputs", &|p, g| AucInputs::new(p, g).nfix as f64);
    let prepared: Vec<AucInputs> = pairs.iter().map(|(p, g)| AucInputs::new(p, g)).collect();
    let t = std::time::Instant::now();
    for _ in 0..reps {
        for i in &prepared {
            auc_judd(i);
        }
    }
    eprintln!(
        "{:>10}: {:?} per pair",
        "auc_j",
        t.elapsed() / (reps * pairs.len()) as u32
    );
    let t = std::time::Instant::now();
    for _ in 0..reps {
        for i in &prepared {
            auc_borji(i, BorjiFlavour::Benchmark, 100, &mut NumpyLegacyRng::new(0));
        }
    }
    eprintln!(
        "{:>10}: {:?} per pair",
        "auc_b",
        t.elapsed() / (reps * pairs.len()) as u32
    );
    let t = std::time::Instant::now();
    let mut r = NumpyLegacyRng::new(0);
    let mut x = 0u64;
    for _ in 0..7_000_000 {
        x += r.next_u32() as u64;
    }
    eprintln!("mt 7M draws: {:?} ({x})", t.elapsed());
}
