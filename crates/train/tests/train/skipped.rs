//! A step whose items are all left out of the update (GRPO: every group's rewards too flat)
//! takes no optimiser update: parameters, AdamW's moments and its step count stay as they were,
//! the log says `skipped_update = 1`, and the run goes on with the next step.

use crate::common::{GazeWith, ItemHook};
use crate::gaze::{book, description, load, run_config, settings, setup, source};
use candle_core::{Device, Tensor};
use focusdrive_model::FocusDriveModel;
use focusdrive_train::gaze::GazeTask;
use focusdrive_train::{
    fit, read_state, Bookkeeping, Contribution, Item, RunConfig, TrainError, Warmup, MODEL_FILE,
    OPTIMIZER_FILE, STEP_COUNT_KEY,
};
use std::collections::HashMap;
use std::path::Path;

/// Every item of one step left out (its loss dropped, its logged values kept), as GRPO leaves
/// out a group whose rewards do not vary.
struct SkipStep(u64);

impl ItemHook for SkipStep {
    fn contribution(
        &self,
        inner: &GazeTask,
        model: &FocusDriveModel,
        item: Item,
    ) -> Result<Contribution, TrainError> {
        let c = inner.contribution(model, item)?;
        Ok(if item.step == self.0 {
            Contribution {
                loss: None,
                logged: c.logged,
            }
        } else {
            c
        })
    }
}

fn tensors(path: &Path) -> HashMap<String, Tensor> {
    candle_core::safetensors::load(path, &Device::Cpu).unwrap()
}

/// The bit patterns of every tensor of a safetensors file, by name (any dtype).
fn bits(path: &Path) -> Vec<(String, Vec<u8>)> {
    let mut all: Vec<(String, Vec<u8>)> = tensors(path)
        .into_iter()
        .map(|(name, t)| {
            let bytes = t
                .flatten_all()
                .and_then(|t| t.to_dtype(candle_core::DType::F64))
                .and_then(|t| t.to_vec1::<f64>())
                .unwrap()
                .iter()
                .flat_map(|v| v.to_bits().to_le_bytes())
                .collect();
            (name, bytes)
        })
        .collect();
    all.sort();
    all
}

fn step_count(checkpoint: &Path) -> i64 {
    tensors(&checkpoint.join(OPTIMIZER_FILE))[STEP_COUNT_KEY]
        .to_scalar::<i64>()
        .unwrap()
}

/// Three steps of two frames with every item of the second left out, a checkpoint after each:
/// checkpoint-2 holds checkpoint-1's parameters, moments and step count bit for bit (one
/// update), the second log entry has `skipped_update = 1`, no loss or gradient norm but its
/// items' logged values; the third step updates again (AdamW's second step) at the schedule's
/// third learning rate.
#[test]
fn a_step_whose_items_are_all_skipped_changes_no_parameter_moment_or_step_count() {
    let s = setup(4);
    let out = s.base.parent().unwrap().join("run");
    let model = load(&s.model_dir, Some(description()), 0);
    let task = GazeWith {
        inner: GazeTask::new(&model, settings(), source(&s.root, "training"), None).unwrap(),
        hook: SkipStep(1),
    };
    let run = RunConfig {
        batch_size: 2,
        warmup: Warmup::Steps(0),
        ..run_config(3)
    };
    let book = Bookkeeping {
        save_every: 1,
        ..book(&out)
    };
    let summary = fit(&model, &task, &run, &book, |_| {}).unwrap();
    let h = &summary.history;
    assert_eq!(h.len(), 3);
    assert_eq!(h[1].extra.get("skipped_update"), Some(&1.0), "{h:?}");
    assert!(h[1].loss.is_nan() && h[1].grad_norm.is_nan(), "{:?}", h[1]);
    for key in ["lm", "bce", "kl"] {
        assert!(h[1].extra[key] > 0.0, "{key} logged: {:?}", h[1]);
    }
    for e in [&h[0], &h[2]] {
        assert!(!e.extra.contains_key("skipped_update"), "{e:?}");
        assert!(e.loss.is_finite() && e.grad_norm > 0.0, "{e:?}");
    }
    // The schedule advanced through the skipped step: three cosine rates, falling.
    assert!(h[0].lr > h[1].lr && h[1].lr > h[2].lr, "{h:?}");
    let ckpt = |step: u64| out.join(format!("checkpoint-{step}"));
    for file in [MODEL_FILE, OPTIMIZER_FILE] {
        assert!(
            bits(&ckpt(1).join(file)) == bits(&ckpt(2).join(file)),
            "{file} changed in the skipped step"
        );
    }
    assert!(
        bits(&ckpt(2).join(MODEL_FILE)) != bits(&ckpt(3).join(MODEL_FILE)),
        "the step after the skipped one updates"
    );
    let moments = tensors(&ckpt(1).join(OPTIMIZER_FILE));
    assert!(
        moments.keys().any(|k| k.ends_with(".exp_avg")),
        "checkpoint-1 holds the moments of its update"
    );
    assert_eq!(
        [1, 2, 3].map(|s| step_count(&ckpt(s))),
        [1, 1, 2],
        "AdamW's step count"
    );
    assert_eq!(
        read_state(&ckpt(2)).unwrap().step,
        2,
        "the run's step count"
    );
}
