//! A NaN in the middle of a run stops every task (gaze, warm-up, SFT, GRPO) before the step's
//! update: [`TrainError::NonFiniteStep`] names the task and the step, the newest checkpoint is
//! the last good one byte for byte, and no later checkpoint, log line or model is written.
//! The NaN is injected by the test as step 3 begins: the real task is wrapped, and one trained
//! weight of the model is set to NaN before the step's first micro-batch (weights are refused at
//! load, so a run can only meet one through its updates or data).

use super::common::{grpo_policy, grpo_task, Hook, Hooked};
use super::gaze::{description, load, run_config, settings, setup, source};
use super::world::{planner, tiny_world};
use candle_core::{Device, Tensor};
use focusdrive_format::Variant;
use focusdrive_model::FocusDriveModel;
use focusdrive_train::gaze::GazeTask;
use focusdrive_train::plan::{GrpoSettings, GrpoTask, LmKind, LmSettings};
use focusdrive_train::plan::{PlanSet, PlanTask};
use focusdrive_train::{
    fit, Bookkeeping, Item, MicroBatch, Param, Result, RunConfig, StepContext, Task, TrainError,
    Warmup,
};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The step after which the weight turns NaN.
const GOOD_STEPS: u64 = 2;

/// Files by name with their bytes.
type Files = Vec<(String, Vec<u8>)>;

/// Every file under `dir` with its bytes, in path order.
fn snapshot(dir: &Path) -> Files {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect()
}

/// One trained weight set to NaN when step [`GOOD_STEPS`] + 1 begins (after
/// `checkpoint-GOOD_STEPS` was written, whose files it records first).
struct NanAt {
    weight: Param,
    checkpoint: PathBuf,
    good: Mutex<Option<Files>>,
}

impl<T: Task> Hook<T> for NanAt {
    fn micro_batch(&self, inner: &T, ctx: &StepContext<'_>, items: &[Item]) -> Result<MicroBatch> {
        if items.first().is_some_and(|i| i.step == GOOD_STEPS) {
            let mut good = self.good.lock().unwrap();
            if good.is_none() {
                *good = Some(snapshot(&self.checkpoint));
                let nan = Tensor::full(f32::NAN, self.weight.var.shape(), &Device::Cpu)?
                    .to_dtype(self.weight.var.dtype())?;
                self.weight.var.set(&nan)?;
            }
        }
        inner.micro_batch(ctx, items)
    }
}

/// Runs `task` for 6 steps of one item (a checkpoint every step) with a NaN weight from step
/// [`GOOD_STEPS`] + 1 on; checks the refusal and what the run folder holds.
fn stops_at_the_nan<T: Task>(name: &str, model: &FocusDriveModel, task: T, run: RunConfig) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let book = Bookkeeping {
        save_every: 1,
        keep: 10,
        ..Bookkeeping::new(&out)
    };
    let weight = task
        .param_groups(model)
        .iter()
        .flat_map(|g| &g.params)
        .find(|p| p.var.rank() >= 2)
        .expect("a trained matrix")
        .clone();
    let task = Hooked {
        inner: task,
        hook: NanAt {
            weight,
            checkpoint: out.join(format!("checkpoint-{GOOD_STEPS}")),
            good: Mutex::new(None),
        },
    };
    let run = RunConfig {
        epochs: None,
        steps: Some(6),
        batch_size: 1,
        grad_accum: 1,
        ..run
    };
    let Err(err) = fit(model, &task, &run, &book, |_| {}) else {
        panic!("{name}: a NaN weight did not stop the run");
    };
    let good = task.hook.good.lock().unwrap().take();
    assert!(good.is_some(), "{name}: the NaN was never set");
    let step = GOOD_STEPS + 1;
    match &err {
        TrainError::NonFiniteStep {
            task,
            step: s,
            what,
            ..
        } => {
            assert_eq!((*task, *s), (name, step), "{err}");
            assert!(["loss", "gradient norm"].contains(what), "{err}");
        }
        other => panic!("{name}: expected a non-finite step, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.starts_with(&format!("{name} step {step}: ")), "{msg}");
    // The checkpoint written before the NaN, as it was; nothing after it.
    let dir = out.join(format!("checkpoint-{GOOD_STEPS}"));
    assert_eq!(
        Some(snapshot(&dir)),
        good,
        "{name}: checkpoint-{GOOD_STEPS} changed"
    );
    assert!(!out.join(format!("checkpoint-{step}")).exists(), "{name}");
    assert!(!out.join("model").exists(), "{name}: a model was exported");
    let log = std::fs::read_to_string(out.join(focusdrive_train::fit::LOG_FILE)).unwrap();
    assert_eq!(log.lines().count() as u64, GOOD_STEPS, "{name}: {log}");
}

#[test]
fn a_nan_stops_gaze_training_at_its_step() {
    let s = setup(3);
    let model = load(&s.model_dir, Some(description()), 0);
    let task = GazeTask::new(&model, settings(), source(&s.root, "training"), None).unwrap();
    stops_at_the_nan("gaze", &model, task, run_config(6));
}

fn plan_task(kind: LmKind, variant: Variant) {
    let r = tiny_world(3);
    let model = planner(&r.base, variant);
    let set = PlanSet::read(&r.root, "navtrain").unwrap();
    let task = PlanTask::new(&model, kind, LmSettings::default(), set, None).unwrap();
    let run = RunConfig {
        warmup: Warmup::Steps(0),
        seed: 1,
        ..PlanTask::preset(kind)
    };
    stops_at_the_nan(
        match kind {
            LmKind::Warmup => "warmup",
            LmKind::Sft => "sft",
        },
        &model,
        task,
        run,
    );
}

#[test]
fn a_nan_stops_the_reference_warm_up_at_its_step() {
    plan_task(LmKind::Warmup, Variant::FocusDrive);
}

#[test]
fn a_nan_stops_planning_sft_at_its_step() {
    plan_task(LmKind::Sft, Variant::FocusDrive);
}

/// GRPO from a fresh planner: its completions never parse, so every reward is 0; with
/// `min_reward_std` 0 no group is left out, so every step has a loss (its KL term) to stop on.
#[test]
fn a_nan_stops_grpo_at_its_step() {
    let r = tiny_world(2);
    let tmp = tempfile::tempdir().unwrap();
    let sft = tmp.path().join("sft");
    planner(&r.base, Variant::FocusDrive)
        .export(&sft)
        .expect("the planner exported");
    let set = PlanSet::read(&r.root, "navtrain").unwrap();
    let policy = grpo_policy(&sft);
    let settings = GrpoSettings {
        group: 2,
        max_new_tokens: 8,
        min_reward_std: 0.0,
        ..GrpoSettings::default()
    };
    let task = grpo_task(&policy, &sft, settings, set, 0);
    let run = RunConfig {
        seed: 7,
        ..GrpoTask::preset()
    };
    stops_at_the_nan("grpo", &policy, task, run);
}
