//! Padded micro-batches (`RunConfig::padded_batches`): a micro-batch of 2 samples of different
//! lengths run as one right-padded forward and one backward takes the steps that running them
//! one by one takes, within float rounding — for planning SFT and for the gaze task — and the
//! setting enters a run's identity only when on.

use crate::common::max_abs_diff;
use crate::gaze::{book, description, load, run_config, settings, setup, source};
use crate::world::{planner, tiny_world};
use candle_core::{Device, Tensor};
use focusdrive_format::Variant;
use focusdrive_train::gaze::GazeTask;
use focusdrive_train::plan::{LmKind, LmSettings, PlanSet, PlanTask};
use focusdrive_train::{fit, Bookkeeping, LogEntry, RunConfig, Warmup};
use std::collections::HashMap;
use std::path::Path;

fn weights(dir: &Path) -> HashMap<String, Tensor> {
    candle_core::safetensors::load(dir.join("model/model.safetensors"), &Device::Cpu).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

/// The two runs took the same steps: each step's loss, gradient norm and logged values within
/// `tol` (relative), and every weight within `weight_tol`.
fn same_steps(
    a: &[LogEntry],
    b: &[LogEntry],
    wa: &HashMap<String, Tensor>,
    wb: &HashMap<String, Tensor>,
    tol: f64,
    weight_tol: f32,
) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert!(
            rel(x.loss, y.loss) < tol,
            "step {}: loss {} vs {}",
            x.step,
            x.loss,
            y.loss
        );
        assert!(
            rel(x.grad_norm, y.grad_norm) < tol,
            "step {}: grad norm {} vs {}",
            x.step,
            x.grad_norm,
            y.grad_norm
        );
        for (k, v) in &x.extra {
            assert!(
                rel(*v, y.extra[k]) < tol,
                "step {}: {k} {v} vs {}",
                x.step,
                y.extra[k]
            );
        }
    }
    assert_eq!(wa.len(), wb.len());
    let mut largest = 0f32;
    for (name, t) in wa {
        let d = max_abs_diff(t, &wb[name]);
        assert!(d < weight_tol, "{name}: weights differ by {d}");
        largest = largest.max(d);
    }
    let loss_off = a
        .iter()
        .zip(b)
        .map(|(x, y)| rel(x.loss, y.loss))
        .fold(0.0, f64::max);
    eprintln!("largest relative loss difference {loss_off:e}, weight difference {largest:e}");
}

#[test]
fn padded_sft_micro_batches_take_the_steps_of_one_by_one() {
    let r = tiny_world(4);
    let set = PlanSet::read(&r.root, "navtrain").unwrap();
    let settings = LmSettings {
        lr: 1e-3,
        ..LmSettings::default()
    };
    // The micro-batches pair samples of different lengths (the padding is real).
    let model = planner(&r.base, Variant::FocusDrive);
    let task = PlanTask::new(&model, LmKind::Sft, settings.clone(), set.clone(), None).unwrap();
    let lens: Vec<usize> = (0..set.len())
        .map(|i| task.encode(&model, &set, i).unwrap().unwrap().ids.len())
        .collect();
    assert!(
        lens.iter().any(|&l| l != lens[0]),
        "every sample has {} tokens: nothing would be padded",
        lens[0]
    );
    let dir = r.root.parent().unwrap().to_path_buf();
    let run = |name: &str, padded_batches: bool| {
        let model = planner(&r.base, Variant::FocusDrive);
        let task = PlanTask::new(&model, LmKind::Sft, settings.clone(), set.clone(), None).unwrap();
        let cfg = RunConfig {
            epochs: None,
            steps: Some(4),
            batch_size: 2,
            grad_accum: 1,
            warmup: Warmup::Steps(1),
            seed: 3,
            padded_batches,
            ..PlanTask::preset(LmKind::Sft)
        };
        let out = dir.join(name);
        let summary = fit(&model, &task, &cfg, &Bookkeeping::new(&out), |_| {}).unwrap();
        (summary.history, weights(&out))
    };
    let (one_by_one, w1) = run("items", false);
    let (padded, w2) = run("padded", true);
    same_steps(&one_by_one, &padded, &w1, &w2, 1e-5, 1e-4);
}

#[test]
fn padded_gaze_micro_batches_take_the_steps_of_one_by_one() {
    let s = setup(4);
    let dir = s.base.parent().unwrap().to_path_buf();
    let run = |name: &str, padded_batches: bool| {
        let model = load(&s.model_dir, Some(description()), 0);
        let task = GazeTask::new(&model, settings(), source(&s.root, "training"), None).unwrap();
        let cfg = RunConfig {
            batch_size: 2,
            padded_batches,
            ..run_config(4)
        };
        let out = dir.join(name);
        let summary = fit(&model, &task, &cfg, &book(&out), |_| {}).unwrap();
        (summary.history, weights(&out))
    };
    let (one_by_one, w1) = run("items", false);
    let (padded, w2) = run("padded", true);
    same_steps(&one_by_one, &padded, &w1, &w2, 1e-5, 1e-4);
}

#[test]
fn padded_batches_enter_the_identity_only_when_on() {
    let off = serde_json::to_value(RunConfig::default()).unwrap();
    assert!(off.get("padded_batches").is_none(), "{off}");
    let on = serde_json::to_value(RunConfig {
        padded_batches: true,
        ..RunConfig::default()
    })
    .unwrap();
    assert_eq!(on["padded_batches"], serde_json::json!(true));
    // A run.json written before the setting existed still reads.
    let back: RunConfig = serde_json::from_value(off).unwrap();
    assert!(!back.padded_batches);
}
