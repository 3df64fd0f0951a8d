//! How the loop combines a step's logged values over its items ([`Logged`]): a mean is the
//! mean over the items, a pooled ratio is `Σ num / Σ den` over the items (and the ranks of a
//! data parallel run), null only when no item has a denominator — GRPO's `parsed_reward` at
//! several scenes per step, where one group may parse no row.

use crate::common::{GazeWith, ItemHook};
use crate::dist::{on_ranks, TIMEOUT};
use crate::gaze::{book, description, load, run_config, settings, setup, source};
use focusdrive_model::FocusDriveModel;
use focusdrive_train::gaze::GazeTask;
use focusdrive_train::{
    fit, fit_distributed, Contribution, Item, LogEntry, Logged, RunConfig, TrainError,
};
use std::path::Path;

/// Each item of the gaze task logs, besides its own values, a GRPO-like group of its own
/// (`parsed_reward` as a pooled ratio of parsed rows, `parse_rate` pooled over rows,
/// `skipped` a mean over groups): item 0 a group of 4 rows, two parsed with rewards 0.5 and
/// 0.9, at step 1 and none parsed after; item 1 a group of 2 rows, none parsed.
struct Groups;

impl ItemHook for Groups {
    fn contribution(
        &self,
        inner: &GazeTask,
        model: &FocusDriveModel,
        item: Item,
    ) -> Result<Contribution, TrainError> {
        let mut c = inner.contribution(model, item)?;
        let (rows, parsed, parsed_sum, skipped) = match (item.index, item.step) {
            (0, 0) => (4.0, 2.0, 0.5 + 0.9, 0.0),
            (0, _) => (4.0, 0.0, 0.0, 0.0),
            _ => (2.0, 0.0, 0.0, 1.0),
        };
        c.logged.extend([
            (
                "parsed_reward",
                Logged::Pooled {
                    num: parsed_sum,
                    den: parsed,
                },
            ),
            (
                "parse_rate",
                Logged::Pooled {
                    num: parsed,
                    den: rows,
                },
            ),
            ("skipped", Logged::Mean(skipped)),
        ]);
        Ok(c)
    }
}

fn task(root: &Path, model: &FocusDriveModel) -> GazeWith<Groups> {
    GazeWith {
        inner: GazeTask::new(model, settings(), source(root, "training"), None).unwrap(),
        hook: Groups,
    }
}

/// Step 1: the pooled means (0.7 over the 2 parsed rows, 2 of 6 rows parsed), not the means
/// over the groups (NaN, 0.25); step 2: no row parsed, so `parsed_reward` is null in
/// `log.jsonl` and NaN in the history, the other values as before.
fn assert_pooled(history: &[LogEntry], log: &Path) {
    assert_eq!(history.len(), 2);
    let first = &history[0].extra;
    assert!(
        (first["parsed_reward"] - 0.7).abs() < 1e-12,
        "{:?}",
        history[0]
    );
    assert!(
        (first["parse_rate"] - 1.0 / 3.0).abs() < 1e-12,
        "{:?}",
        history[0]
    );
    assert_eq!(first["skipped"], 0.5, "{:?}", history[0]);
    for key in ["lm", "bce", "kl"] {
        assert!(first[key].is_finite(), "{key}: {:?}", history[0]);
    }
    let second = &history[1].extra;
    assert!(second["parsed_reward"].is_nan(), "{:?}", history[1]);
    assert_eq!(second["parse_rate"], 0.0, "{:?}", history[1]);
    let text = std::fs::read_to_string(log).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2, "{text}");
    assert!(
        (lines[0]["extra"]["parsed_reward"].as_f64().unwrap() - 0.7).abs() < 1e-12,
        "{text}"
    );
    assert!(lines[1]["extra"]["parsed_reward"].is_null(), "{text}");
}

/// A step of two groups, one of which parsed no row, logs the mean reward of the other's
/// parsed rows; a step where no row parsed logs null.
#[test]
fn a_pooled_value_is_the_ratio_of_the_step_sums_and_null_only_without_a_denominator() {
    let s = setup(2);
    let out = s.base.parent().unwrap().join("run");
    let model = load(&s.model_dir, Some(description()), 0);
    let run = RunConfig {
        batch_size: 2,
        ..run_config(2)
    };
    let summary = fit(&model, &task(&s.root, &model), &run, &book(&out), |_| {}).unwrap();
    assert_pooled(&summary.history, &out.join("log.jsonl"));
}

/// The same two groups on two ranks of batch 1 (each rank one group): the ranks' numerators
/// and denominators are summed before the ratio, so the log is the one-process log.
#[test]
fn pooled_values_are_summed_over_ranks_before_the_ratio() {
    let s = setup(2);
    let out = s.base.parent().unwrap().join("dp");
    let histories = on_ranks(2, TIMEOUT, |rank, group| {
        let model = load(&s.model_dir, Some(description()), rank as u64);
        let summary = fit_distributed(
            &model,
            &task(&s.root, &model),
            &run_config(2),
            &book(&out),
            &group,
            |_| {},
        )
        .unwrap();
        summary.history
    });
    for history in &histories {
        assert_pooled(history, &out.join("log.jsonl"));
    }
}

/// One name logged as a mean by one item and as a pooled ratio by another is refused, naming
/// the task, the step and the name.
struct Mixed;

impl ItemHook for Mixed {
    fn contribution(
        &self,
        inner: &GazeTask,
        model: &FocusDriveModel,
        item: Item,
    ) -> Result<Contribution, TrainError> {
        let mut c = inner.contribution(model, item)?;
        c.logged.push(("lm", Logged::Pooled { num: 1.0, den: 1.0 }));
        Ok(c)
    }
}

#[test]
fn a_name_logged_both_as_a_mean_and_as_a_ratio_is_refused() {
    let s = setup(2);
    let out = s.base.parent().unwrap().join("mixed");
    let model = load(&s.model_dir, Some(description()), 0);
    let task = GazeWith {
        inner: GazeTask::new(&model, settings(), source(&s.root, "training"), None).unwrap(),
        hook: Mixed,
    };
    let err = fit(&model, &task, &run_config(1), &book(&out), |_| {}).unwrap_err();
    match &err {
        TrainError::LoggedKinds { task, step, key } => {
            assert_eq!((*task, *step, key.as_str()), ("gaze", 1, "lm"), "{err}");
        }
        other => panic!("expected LoggedKinds, got {other}"),
    }
    assert!(!out.join("checkpoint-1").exists());
}
