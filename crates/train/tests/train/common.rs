//! What the tests share: a toy problem (a 2-layer MLP regression with deterministic data),
//! the GRPO tests' start (an SFT planner on a tiny world, the task over it) and
//! a task with its micro-batches passed through a test's hook ([`Hooked`]; the gaze task with
//! each item's contribution through one: [`GazeWith`]).

use super::world::{planner, tiny_world, Run};
use candle_core::{Device, Tensor, Var};
use focusdrive_format::Variant;
use focusdrive_model::model::ModelLoadOptions;
use focusdrive_model::FocusDriveModel;
use focusdrive_train::gaze::GazeTask;
use focusdrive_train::plan::{
    GrpoEval, GrpoSettings, GrpoTask, LmKind, LmSettings, PdmReward, PlanSet, PlanTask,
};
use focusdrive_train::{
    clip_grad_norm, fit, AdamW, AdamWConfig, Bookkeeping, Contribution, Evaluated, Grads, Item,
    MicroBatch, Param, ParamGroup, Result, RunConfig, Schedule, Sharding, StepContext, Task,
    Warmup,
};
use std::path::{Path, PathBuf};

/// Deterministic values in (−1, 1) (a fixed sine pattern, no RNG).
pub fn pattern(n: usize, phase: f32) -> Vec<f32> {
    (0..n).map(|i| (i as f32 * 0.7 + phase).sin()).collect()
}

/// The MLP `y = tanh(x·W1 + b1)·W2 + b2`, 3 → 8 → 2, as two groups (hidden, head).
pub struct Mlp {
    pub groups: Vec<ParamGroup>,
}

impl Mlp {
    pub fn new() -> Result<Self> {
        let dev = Device::Cpu;
        let var = |n: usize, shape: &[usize], phase: f32| -> Result<Var> {
            let t = Tensor::from_vec(pattern(n, phase), shape, &dev)?.affine(0.5, 0.0)?;
            Ok(Var::from_tensor(&t)?)
        };
        let hidden = vec![
            Param::new("hidden.w", var(24, &[3, 8], 0.1)?),
            Param::new("hidden.b", var(8, &[8], 0.2)?),
        ];
        let head = vec![
            Param::new("head.w", var(16, &[8, 2], 0.3)?),
            Param::new("head.b", var(2, &[2], 0.4)?),
        ];
        let mut g1 = ParamGroup::new("hidden", hidden, 1e-2);
        g1.weight_decay = 0.05;
        let g2 = ParamGroup::new("head", head, 3e-2);
        Ok(Self {
            groups: vec![g1, g2],
        })
    }

    pub fn params(&self) -> Vec<&Param> {
        self.groups.iter().flat_map(|g| g.params.iter()).collect()
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let p = self.params();
        let h = x
            .matmul(p[0].var.as_tensor())?
            .broadcast_add(p[1].var.as_tensor())?
            .tanh()?;
        Ok(h.matmul(p[2].var.as_tensor())?
            .broadcast_add(p[3].var.as_tensor())?)
    }

    /// Mean squared error over the batch.
    pub fn loss(&self, x: &Tensor, y: &Tensor) -> Result<Tensor> {
        Ok((self.forward(x)? - y)?.sqr()?.mean_all()?)
    }
}

/// Batch `i` of the toy data: 4 inputs (4, 3) and targets (4, 2).
pub fn batch(i: u64) -> Result<(Tensor, Tensor)> {
    let dev = Device::Cpu;
    let x = Tensor::from_vec(pattern(12, i as f32), (4, 3), &dev)?;
    let y = Tensor::from_vec(pattern(8, 2.0 * i as f32 + 0.5), (4, 2), &dev)?;
    Ok((x, y))
}

pub fn optimiser(mlp: &Mlp) -> Result<AdamW> {
    AdamW::new(mlp.groups.clone(), AdamWConfig::default())
}

pub const SCHEDULE: Schedule = Schedule::cosine(2, 10);

/// Steps `from..to` of the toy run: two micro-batches of half weight per step, clipping at 0.5.
pub fn train(mlp: &Mlp, opt: &mut AdamW, from: u64, to: u64) -> Result<Vec<f64>> {
    let mut losses = Vec::new();
    for step in from..to {
        let mut grads = Grads::new();
        let mut total = 0.0;
        for micro in 0..2 {
            let (x, y) = batch(2 * step + micro)?;
            let loss = mlp.loss(&x, &y)?;
            total += 0.5 * f64::from(loss.to_scalar::<f32>()?);
            grads.add(&loss.backward()?, &mlp.params(), 0.5)?;
        }
        clip_grad_norm(&mut grads, 0.5)?;
        opt.step(&grads, SCHEDULE.factor(opt.step_count()))?;
        losses.push(total);
    }
    Ok(losses)
}

/// The bit patterns of a tensor's values.
pub fn bits(t: &Tensor) -> Vec<u32> {
    let v = t.flatten_all().and_then(|t| t.to_vec1::<f32>());
    v.expect("an f32 tensor")
        .into_iter()
        .map(f32::to_bits)
        .collect()
}

/// The largest absolute difference of two same-shape f32 tensors.
pub fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .and_then(|d| d.abs()?.flatten_all()?.max(0)?.to_scalar::<f32>())
        .expect("same-shape f32 tensors")
}

/// What a test does to one item of the gaze task: drop its loss, record it, fail it, …
pub trait ItemHook: Sync {
    /// The item's contribution; `inner` computes the gaze task's own.
    fn contribution(
        &self,
        inner: &GazeTask,
        model: &FocusDriveModel,
        item: Item,
    ) -> Result<Contribution>;
}

/// What a test changes in a task: its micro-batches, given the inner task to delegate to.
pub trait Hook<T>: Sync {
    /// The micro-batch `items` of `inner`, as the test changes it.
    fn micro_batch(&self, inner: &T, ctx: &StepContext<'_>, items: &[Item]) -> Result<MicroBatch>;
}

/// `inner` with its micro-batches through `hook`; every other method is the inner task's.
pub struct Hooked<T, H> {
    pub inner: T,
    pub hook: H,
}

impl<T: Task, H: Hook<T>> Task for Hooked<T, H> {
    type Report = T::Report;
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn len(&self) -> usize {
        self.inner.len()
    }
    fn param_groups(&self, model: &FocusDriveModel) -> Vec<ParamGroup> {
        self.inner.param_groups(model)
    }
    fn sharding(&self) -> Sharding {
        self.inner.sharding()
    }
    fn micro_batch(&self, ctx: &StepContext<'_>, items: &[Item]) -> Result<MicroBatch> {
        self.hook.micro_batch(&self.inner, ctx, items)
    }
    fn evaluate(
        &self,
        model: &FocusDriveModel,
        limit: Option<usize>,
    ) -> Result<Option<Evaluated<T::Report>>> {
        self.inner.evaluate(model, limit)
    }
    fn identity(&self) -> Result<serde_json::Value> {
        self.inner.identity()
    }
}

/// An item hook runs the gaze task's micro-batches one by one, each item through it.
impl<H: ItemHook> Hook<GazeTask> for H {
    fn micro_batch(
        &self,
        inner: &GazeTask,
        ctx: &StepContext<'_>,
        items: &[Item],
    ) -> Result<MicroBatch> {
        ctx.one_by_one(items, |item| self.contribution(inner, ctx.model, item))
    }
}

/// The gaze task with every item's contribution through `hook` (micro-batches one by one);
/// everything else is the gaze task's.
pub type GazeWith<H> = Hooked<GazeTask, H>;

/// Where the GRPO tests start: a tiny world of one scene ([`tiny_world`]), its folder `dir`, and
/// a FocusDrive SFT planner of `steps` steps on its training scenes (one item each, lr 1e-3, 2
/// warm-up steps, seed 1), `dir/sft/model`.
pub fn sft_world(steps: u64) -> (Run, PathBuf, PathBuf) {
    sft_on(tiny_world(1), steps)
}

/// [`sft_world`] on `world`.
pub fn sft_on(world: Run, steps: u64) -> (Run, PathBuf, PathBuf) {
    let dir = world.root.parent().unwrap().to_path_buf();
    let set = PlanSet::read(&world.root, "navtrain").unwrap();
    let model = planner(&world.base, Variant::FocusDrive);
    let settings = LmSettings {
        lr: 1e-3,
        ..LmSettings::default()
    };
    let task = PlanTask::new(&model, LmKind::Sft, settings, set, None).unwrap();
    let run = RunConfig {
        epochs: None,
        steps: Some(steps),
        batch_size: 1,
        grad_accum: 1,
        warmup: Warmup::Steps(2),
        seed: 1,
        ..PlanTask::preset(LmKind::Sft)
    };
    let sft_dir = fit(
        &model,
        &task,
        &run,
        &Bookkeeping::new(dir.join("sft")),
        |_| {},
    )
    .unwrap()
    .model_dir;
    (world, dir, sft_dir)
}

/// GRPO settings under which [`sft_world`]'s 120-step planner's completions parse and rewards
/// vary: G = `group`, temperature 0.2, at most 192 new tokens, lr 1e-4.
pub fn parsing_grpo(group: usize) -> GrpoSettings {
    GrpoSettings {
        group,
        temperature: 0.2,
        max_new_tokens: 192,
        lr: 1e-4,
        ..GrpoSettings::default()
    }
}

/// [`parsing_grpo`] with every group taking part in the update, whatever its rewards' spread.
pub fn every_group(group: usize) -> GrpoSettings {
    GrpoSettings {
        min_reward_std: 0.0,
        ..parsing_grpo(group)
    }
}

/// A planner directory loaded as a trainable GRPO policy (its own description, seed 0, CPU).
pub fn grpo_policy(dir: &Path) -> FocusDriveModel {
    FocusDriveModel::load(
        dir,
        &ModelLoadOptions {
            description: None,
            seed: 0,
            device: Device::Cpu,
        },
    )
    .unwrap()
}

/// GRPO of `policy` on `set` with the PDMS reward and `dir`'s planner frozen as the KL
/// reference; `train_scenes` decoded greedily at every evaluation, no test split.
pub fn grpo_task(
    policy: &FocusDriveModel,
    dir: &Path,
    settings: GrpoSettings,
    set: PlanSet,
    train_scenes: usize,
) -> GrpoTask {
    let reference = FocusDriveModel::load_frozen(dir, &Device::Cpu).unwrap();
    GrpoTask::new(
        policy,
        reference,
        settings,
        PdmReward::pdms(&set).unwrap(),
        set,
        GrpoEval {
            train_scenes,
            test: None,
        },
    )
    .unwrap()
}
