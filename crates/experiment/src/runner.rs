//! Runs a [`Recipe`]: for every seed, the world, the gaze model, the planners' stages and their
//! evaluations, each through the library's one loop and one evaluation path.
//!
//! Layout of `OUT` (one folder per seed, one per run, as the CLI's commands write them):
//! `recipe.json`; `seed-<s>/world/` (planning layout and W3DA split), `seed-<s>/gaze/` (a `gaze
//! train` run), `seed-<s>/plan/{base, warmup-<variant>, sft-<planner>, grpo-<planner>}/` (the
//! `plan warmup | sft | grpo` runs) and `seed-<s>/plan/eval-{sft,rft}-<planner>/` (the `plan
//! eval` files plus `result.json`).
//!
//! Reuse: a training run's folder resumes (or, finished, returns at once) through the loop's
//! run identity; an evaluation's `result.json` is reused when the run it scored is the same
//! (its `run.json` and its log's length recorded beside the scores); the world is reused when
//! `world.json` records the same settings. So a killed experiment started again with the same
//! recipe continues at the stage it was in and ends with the same report; with another recipe
//! it is refused before any work ([`ExperimentError::OtherRecipe`]).
//! What it is not: parallel over runs (each run uses every core itself).

use crate::error::{in_run, ExperimentError, Result};
use crate::recipe::{PlanStages, PlannerSpec, Recipe};
use focusdrive_data::w3da::QUESTION_TEMPLATE;
use focusdrive_format::Variant;
use focusdrive_metrics::MeanReport;
use focusdrive_model::gaze::GazeAdapterConfig;
use focusdrive_model::model::ModelDescription;
use focusdrive_model::padt::PadtConfig;
use focusdrive_model::qwen3vl::{DType, Device, TinySpec};
use focusdrive_model::FocusDriveModel;
use focusdrive_pdm::metrics::Version;
use focusdrive_train::dist::Solo;
use focusdrive_train::fit::StepReport;
use focusdrive_train::gaze::{evaluate, scan_frames, GazeSettings, GazeSource, GazeTask};
use focusdrive_train::plan::{
    evaluate_plans, DecodeSettings, Displacement, GrpoSettings, GrpoTask, LmKind, LmSettings,
    PlanEval, PlanSet, PlanTask,
};
use focusdrive_train::runs::{
    gaze_run, grpo_references, grpo_run, lm_run, load_planner, tiny_base, write_atomic,
    write_curves_with, write_plan_eval, GazeRun, GrpoRun, LmRun, ModelSource, RunSetup,
    GRPO_CURVES,
};
use focusdrive_train::{Bookkeeping, LogEntry, Warmup};
use focusdrive_world::dataset::{write_world, Existing, WorldConfig};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What the runner tells its caller as it goes (the CLI draws bars and lines from it).
pub trait Observer: Sync {
    /// A stage begins: `index` of `total` (1-based), with an estimate of the time left.
    fn stage(&self, stage: &StageStart);
    /// A training step of the current stage finished (`fields`: loss and logged values).
    fn step(&self, done: u64, total: u64, fields: &str);
    /// An evaluation item (scene or frame) of the current stage finished.
    fn item(&self, done: u64, total: u64);
}

/// An observer that says nothing (tests, library users who only want the report).
#[derive(Debug, Default)]
pub struct Quiet;

impl Observer for Quiet {
    fn stage(&self, _: &StageStart) {}
    fn step(&self, _: u64, _: u64, _: &str) {}
    fn item(&self, _: u64, _: u64) {}
}

/// A stage as it begins.
#[derive(Debug, Clone)]
pub struct StageStart {
    /// The seed it belongs to.
    pub seed: u64,
    /// What it does (`sft focusdrive-warmup`).
    pub name: String,
    /// Its number, from 1.
    pub index: usize,
    /// Stages in the experiment.
    pub total: usize,
    /// Seconds since the experiment started.
    pub elapsed: f64,
    /// Estimated seconds left (from the stages' times so far), once one stage has finished.
    pub left: Option<f64>,
}

/// One method's scores on one seed's navtest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanScores {
    /// The report row.
    pub row: String,
    /// PDMS table means `(column, mean)` (NaN where no scene has the column; stored as null).
    #[serde(with = "nan_as_null")]
    pub pdms: Vec<(String, f64)>,
    /// EPDMS table means.
    #[serde(with = "nan_as_null")]
    pub epdms: Vec<(String, f64)>,
    /// Per-scene PDMS in split order (empty for the reference rows).
    pub per_scene_pdms: Vec<f64>,
    /// Per-scene EPDMS in split order (empty for the reference rows).
    pub per_scene_epdms: Vec<f64>,
    /// Share of scenes whose completion parsed (a model's rows only).
    pub parse_rate: Option<f64>,
    /// Share of scenes with a focus span (a model's rows only).
    pub focus_rate: Option<f64>,
    /// Greedy PDMS on the first training scenes (the GRPO stages' before/after measure).
    pub train_pdms: Option<f64>,
    /// Scenes whose EC was measured (they have a previous frame of their log).
    pub ec_scenes: usize,
    /// Distance of the trajectories from the human's: does the method read the scene?
    pub displacement: Displacement,
}

/// JSON has no NaN: a column mean without scenes is stored as null and read back as NaN.
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub(super) fn serialize<S: Serializer>(v: &[(String, f64)], s: S) -> Result<S::Ok, S::Error> {
        v.iter()
            .map(|(c, x)| (c, x.is_finite().then_some(*x)))
            .collect::<Vec<_>>()
            .serialize(s)
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Vec<(String, f64)>, D::Error> {
        let v = Vec::<(String, Option<f64>)>::deserialize(d)?;
        Ok(v.into_iter()
            .map(|(c, x)| (c, x.unwrap_or(f64::NAN)))
            .collect())
    }

    /// The same for a plain series (a GRPO trace's per-step values).
    pub(super) mod values {
        use serde::{Deserialize, Deserializer, Serialize, Serializer};

        pub(in super::super) fn serialize<S: Serializer>(
            v: &[f64],
            s: S,
        ) -> Result<S::Ok, S::Error> {
            v.iter()
                .map(|x| x.is_finite().then_some(*x))
                .collect::<Vec<_>>()
                .serialize(s)
        }

        pub(in super::super) fn deserialize<'de, D: Deserializer<'de>>(
            d: D,
        ) -> Result<Vec<f64>, D::Error> {
            let v = Vec::<Option<f64>>::deserialize(d)?;
            Ok(v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect())
        }
    }
}

impl PlanScores {
    /// The mean of `col` in the PDMS (`v1`) or EPDMS table.
    pub fn mean(&self, version: Version, col: &str) -> f64 {
        let table = match version {
            Version::V1 => &self.pdms,
            Version::V2 => &self.epdms,
        };
        table.iter().find(|c| c.0 == col).map_or(f64::NAN, |c| c.1)
    }
}

/// A GRPO stage's log, reduced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GrpoTrace {
    /// The RFT report row.
    pub row: String,
    /// Steps taken.
    pub steps: u64,
    /// The sampled mean reward per step (NaN where the log has none).
    #[serde(with = "nan_as_null::values")]
    pub reward: Vec<f64>,
    /// Share of sampled completions that parsed, per step.
    #[serde(with = "nan_as_null::values")]
    pub parse_rate: Vec<f64>,
    /// Share of sampled completions with a focus span, per step.
    #[serde(with = "nan_as_null::values")]
    pub focus_rate: Vec<f64>,
    /// Share of groups skipped (reward std below the threshold), per step.
    #[serde(with = "nan_as_null::values")]
    pub skipped: Vec<f64>,
    /// KL to the reference, per step.
    #[serde(with = "nan_as_null::values")]
    pub kl: Vec<f64>,
}

/// One seed's gaze results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GazeScores {
    /// The model's `All` row.
    pub model: MeanReport,
    /// The centre bias's `All` row.
    pub centre_bias: MeanReport,
    /// Per test frame, the model's CC and the centre bias's.
    pub per_frame_cc: Vec<(f64, f64)>,
    /// Training steps.
    pub steps: u64,
    /// The first and last step's loss.
    pub loss: (f64, f64),
}

/// Everything one seed produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedResult {
    /// The seed.
    pub seed: u64,
    /// navtest scenes.
    pub test_scenes: usize,
    /// The gaze stage's scores.
    pub gaze: Option<GazeScores>,
    /// The reference rows (human, constant velocity, PDM-Closed), then every planner stage.
    pub plans: Vec<PlanScores>,
    /// The GRPO stages.
    pub grpo: Vec<GrpoTrace>,
    /// Seconds per stage (this process's; a reused stage takes ~0).
    pub seconds: BTreeMap<String, f64>,
}

/// The file in `OUT` that records the recipe.
pub const RECIPE_FILE: &str = "recipe.json";

/// The stages of `recipe` for one seed, by name, in order.
fn stage_names(recipe: &Recipe) -> Vec<String> {
    let mut names = vec!["world".to_string()];
    if recipe.gaze.is_some() {
        names.extend(["gaze train".into(), "gaze eval".into()]);
    }
    if let Some(p) = &recipe.plan {
        for v in warmups(p) {
            names.push(format!("warm-up {v}"));
        }
        for spec in &p.planners {
            names.push(format!("sft {}", spec.slug()));
            names.push(format!("eval sft {}", spec.slug()));
            if spec.grpo {
                names.push(format!("grpo {}", spec.slug()));
                names.push(format!("eval rft {}", spec.slug()));
            }
        }
    }
    names
}

/// The reference warm-ups the planners need: FocusDrive's (for FocusDrive and Text-2D) and the
/// learned ID's own.
fn warmups(p: &PlanStages) -> Vec<Variant> {
    let mut out = Vec::new();
    for spec in p.planners.iter().filter(|s| s.warmup) {
        let v = warmup_variant(spec.variant);
        if !out.contains(&v) {
            out.push(v);
        }
    }
    out
}

/// The planners' base model: the recipe's text width and depth, the rest the tiny defaults.
fn planner_spec(p: &PlanStages) -> TinySpec {
    TinySpec {
        hidden: p.planner_hidden,
        layers: p.planner_layers,
        ..TinySpec::default()
    }
}

fn warmup_variant(v: Variant) -> Variant {
    if v == Variant::LearnedId {
        Variant::LearnedId
    } else {
        Variant::FocusDrive
    }
}

/// Checks `OUT/recipe.json` against `recipe` (written when absent).
fn check_recipe(out: &Path, recipe: &Recipe) -> Result<()> {
    let path = out.join(RECIPE_FILE);
    let mine = serde_json::to_value(recipe).unwrap_or_default();
    if path.is_file() {
        let text = std::fs::read_to_string(&path).map_err(|source| ExperimentError::Io {
            path: path.clone(),
            source,
        })?;
        let old: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| ExperimentError::Stored {
                path: path.clone(),
                message: e.to_string(),
            })?;
        if let Some(d) = focusdrive_train::identity::first_difference(&old, &mine) {
            return Err(ExperimentError::OtherRecipe {
                path,
                field: d.field.clone(),
                old: d.old.clone(),
                new: d.new.clone(),
            });
        }
        return Ok(());
    }
    let text = serde_json::to_string_pretty(&mine).unwrap_or_default() + "\n";
    in_run(out, write_atomic(&path, text.as_bytes()))
}

/// Runs every seed of `recipe` into `out`; returns the per-seed results (the report is built
/// from them by [`crate::report::Report::new`]).
pub fn run(recipe: &Recipe, out: &Path, observer: &dyn Observer) -> Result<Vec<SeedResult>> {
    recipe.validate()?;
    std::fs::create_dir_all(out).map_err(|source| ExperimentError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    check_recipe(out, recipe)?;
    let mut clock = Clock {
        started: Instant::now(),
        names: stage_names(recipe),
        seeds: recipe.seeds.len(),
        done: 0,
        spent: BTreeMap::new(),
        observer,
    };
    let mut results = Vec::new();
    for (k, &seed) in recipe.seeds.iter().enumerate() {
        let dir = out.join(format!("seed-{seed}"));
        results.push(run_seed(recipe, seed, k, &dir, &mut clock)?);
    }
    Ok(results)
}

/// Stage timing and the estimate of the time left: a stage not yet run takes what the same
/// stage took on the earlier seeds (their mean), else the mean of every stage so far.
struct Clock<'a> {
    started: Instant,
    /// The stages of one seed, in order.
    names: Vec<String>,
    seeds: usize,
    done: usize,
    spent: BTreeMap<String, Vec<f64>>,
    observer: &'a dyn Observer,
}

impl Clock<'_> {
    /// Seconds stage `name` is expected to take.
    fn estimate(&self, name: &str, fallback: f64) -> f64 {
        self.spent
            .get(name)
            .map_or(fallback, |v| v.iter().sum::<f64>() / v.len() as f64)
    }

    /// Stage `position` (0-based within its seed) of seed number `seed_index` begins.
    fn begin(&mut self, seed: u64, seed_index: usize, position: usize) -> Instant {
        self.done += 1;
        let all: Vec<f64> = self.spent.values().flatten().copied().collect();
        let left = (!all.is_empty()).then(|| {
            let fallback = all.iter().sum::<f64>() / all.len() as f64;
            let this_seed: f64 = self.names[position..]
                .iter()
                .map(|n| self.estimate(n, fallback))
                .sum();
            let per_seed: f64 = self.names.iter().map(|n| self.estimate(n, fallback)).sum();
            this_seed + (self.seeds - seed_index - 1) as f64 * per_seed
        });
        self.observer.stage(&StageStart {
            seed,
            name: self.names[position].clone(),
            index: self.done,
            total: self.names.len() * self.seeds,
            elapsed: self.started.elapsed().as_secs_f64(),
            left,
        });
        Instant::now()
    }

    fn end(&mut self, name: &str, t: Instant, seconds: &mut BTreeMap<String, f64>) {
        let s = t.elapsed().as_secs_f64();
        self.spent.entry(name.to_string()).or_default().push(s);
        seconds.insert(name.to_string(), s);
    }
}

/// The training observer of a stage: every step to the caller.
fn on_step<R>(observer: &dyn Observer) -> impl FnMut(&StepReport<'_, R>) + '_ {
    move |r| observer.step(r.entry.step, r.total_steps, &r.entry.fields())
}

fn run_seed(
    recipe: &Recipe,
    seed: u64,
    seed_index: usize,
    dir: &Path,
    clock: &mut Clock<'_>,
) -> Result<SeedResult> {
    let first = seed_index == 0;
    let mut position = 0;
    let mut seconds = BTreeMap::new();
    // Each stage of the seed, in the order of `stage_names`.
    let mut stage = |clock: &mut Clock<'_>| {
        let t = clock.begin(seed, seed_index, position);
        let name = clock.names[position].clone();
        position += 1;
        (name, t)
    };
    let world = dir.join("world");
    let (name, t) = stage(clock);
    ensure_world(recipe, seed, &world, clock.observer)?;
    clock.end(&name, t, &mut seconds);
    let overlays = first.then(|| dir.join("overlays"));
    let gaze = match &recipe.gaze {
        Some(g) => {
            let (name, t) = stage(clock);
            let model_dir = train_gaze(g, seed, &world, &dir.join("gaze"), clock.observer)?;
            clock.end(&name, t, &mut seconds);
            let (name, t) = stage(clock);
            let scores = eval_gaze(
                &model_dir,
                &world,
                &dir.join("gaze-eval"),
                overlays.as_deref().map(|o| (o, recipe.overlays)),
                clock.observer,
            )?;
            clock.end(&name, t, &mut seconds);
            Some(scores)
        }
        None => None,
    };
    let (mut plans, mut grpo) = (Vec::new(), Vec::new());
    let mut test_scenes = 0;
    if let Some(p) = &recipe.plan {
        let plan_dir = dir.join("plan");
        let train = in_run(&world, PlanSet::read(&world, "navtrain"))?;
        let test = in_run(&world, PlanSet::read(&world, "navtest"))?;
        test_scenes = test.len();
        let base = in_run(
            &plan_dir,
            tiny_base(&plan_dir, seed, &planner_spec(p), || {
                focusdrive_train::plan::encode::tokenizer_corpus(&train.split.samples)
            }),
        )?;
        let mut warm: Vec<(Variant, PathBuf)> = Vec::new();
        for v in warmups(p) {
            let (name, t) = stage(clock);
            let out = plan_dir.join(format!("warmup-{v}"));
            let m = train_lm(
                p,
                seed,
                LmKind::Warmup,
                v,
                &world,
                &base,
                &out,
                clock.observer,
            )?;
            warm.push((v, m));
            clock.end(&name, t, &mut seconds);
        }
        let ctx = EvalContext {
            train: &train,
            test: &test,
            decode: DecodeSettings {
                max_new_tokens: p.max_new_tokens,
                ..DecodeSettings::default()
            },
            train_scenes: p.grpo_eval_scenes,
            observer: clock.observer,
        };
        // The overlays show the last stage of the first planner with references (else the
        // first planner's), first seed only.
        let drawn = p
            .planners
            .iter()
            .find(|s| s.variant.has_references())
            .unwrap_or(&p.planners[0]);
        let draw = |spec: &PlannerSpec, rft: bool| {
            (spec == drawn && rft == spec.grpo)
                .then_some(overlays.as_deref())
                .flatten()
                .map(|o| (o, recipe.overlays))
        };
        for spec in &p.planners {
            let wanted = warmup_variant(spec.variant);
            let start = match warm.iter().find(|w| spec.warmup && w.0 == wanted) {
                Some((_, dir)) => dir,
                None => &base,
            };
            let (name, t) = stage(clock);
            let sft_out = plan_dir.join(format!("sft-{}", spec.slug()));
            let sft = train_lm(
                p,
                seed,
                LmKind::Sft,
                spec.variant,
                &world,
                start,
                &sft_out,
                clock.observer,
            )?;
            clock.end(&name, t, &mut seconds);
            let (name, t) = stage(clock);
            let baselines = plans.is_empty();
            let eval_dir = plan_dir.join(format!("eval-sft-{}", spec.slug()));
            let scores = eval_plan(
                &ctx,
                &sft_out,
                &eval_dir,
                &spec.row,
                baselines,
                spec.grpo,
                draw(spec, false),
            )?;
            plans.extend(scores);
            clock.end(&name, t, &mut seconds);
            if !spec.grpo {
                continue;
            }
            let (name, t) = stage(clock);
            let grpo_out = plan_dir.join(format!("grpo-{}", spec.slug()));
            let sft_greedy = plans
                .iter()
                .find(|s| s.row == spec.row)
                .and_then(|s| s.train_pdms);
            let trace = train_grpo(
                p,
                seed,
                spec,
                &world,
                (&sft, sft_greedy),
                &grpo_out,
                clock.observer,
            )?;
            grpo.push(trace);
            clock.end(&name, t, &mut seconds);
            let (name, t) = stage(clock);
            let eval_dir = plan_dir.join(format!("eval-rft-{}", spec.slug()));
            let scores = eval_plan(
                &ctx,
                &grpo_out,
                &eval_dir,
                &spec.rft_row(),
                false,
                true,
                draw(spec, true),
            )?;
            plans.extend(scores);
            clock.end(&name, t, &mut seconds);
        }
    }
    Ok(SeedResult {
        seed,
        test_scenes,
        gaze,
        plans,
        grpo,
        seconds,
    })
}

/// The world of `seed`, written unless `world.json` records the same settings.
fn ensure_world(recipe: &Recipe, seed: u64, dir: &Path, observer: &dyn Observer) -> Result<()> {
    let w = &recipe.world;
    let cfg = WorldConfig {
        scenes: w.scenes,
        seed,
        test_every: w.test_every,
        log_share: w.log_share,
        log_frames: w.log_frames,
        ..WorldConfig::default()
    };
    let record = serde_json::json!({"scenes": cfg.scenes, "seed": seed, "width": cfg.width,
        "height": cfg.height, "test_every": cfg.test_every, "log_share": cfg.log_share,
        "log_frames": cfg.log_frames});
    let marker = dir.with_file_name("world.json");
    if dir.join("w3da").is_dir() {
        let same = std::fs::read_to_string(&marker)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .is_some_and(|v| v == record);
        if same {
            return Ok(());
        }
        return Err(ExperimentError::Stored {
            path: marker,
            message: "the world there was written with other settings (or its record is missing); use another --out".into(),
        });
    }
    let done = std::sync::atomic::AtomicU64::new(0);
    let scene_done = |_frames: usize| {
        let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        observer.item(n, cfg.scenes);
    };
    write_world(&cfg, dir, Existing::Replace, &scene_done).map_err(|e| ExperimentError::World {
        dir: dir.to_path_buf(),
        source: Box::new(e),
    })?;
    let text = serde_json::to_string_pretty(&record).unwrap_or_default() + "\n";
    in_run(dir, write_atomic(&marker, text.as_bytes()))
}

fn setup(run: focusdrive_train::RunConfig, out: &Path, save_every: u64) -> RunSetup {
    RunSetup {
        book: Bookkeeping {
            save_every,
            keep: 1,
            ..Bookkeeping::new(out)
        },
        ..RunSetup::cpu(run, out)
    }
}

fn gaze_source(world: &Path, split: &str) -> GazeSource {
    GazeSource {
        root: world.join("w3da"),
        split: split.into(),
        datasets: Vec::new(),
        template_start: QUESTION_TEMPLATE.to_string(),
    }
}

fn train_gaze(
    g: &crate::recipe::GazeStage,
    seed: u64,
    world: &Path,
    out: &Path,
    observer: &dyn Observer,
) -> Result<PathBuf> {
    let run = GazeRun {
        train: gaze_source(world, "training"),
        eval: None,
        base: ModelSource::Tiny,
        settings: GazeSettings {
            lr_vlm: g.lr_vlm,
            lr_adapter: g.lr_adapter,
            weight_decay: 0.01,
            ..GazeSettings::default()
        },
        description: ModelDescription {
            padt: PadtConfig {
                rank: 64,
                variant: Variant::FocusDrive,
                learned_id_rows: 2040,
                ..PadtConfig::default()
            },
            gaze_adapter: Some(GazeAdapterConfig::default()),
            frame: Some([512, 288]),
            ..ModelDescription::default()
        },
    };
    let config = focusdrive_train::RunConfig {
        epochs: Some(g.epochs),
        steps: None,
        batch_size: g.batch_size,
        seed,
        ..GazeTask::preset()
    };
    let summary = in_run(
        out,
        gaze_run(&run, &setup(config, out, 100), &Solo, on_step(observer)),
    )?;
    Ok(summary.model_dir)
}

/// A stored result and what it was computed from.
#[derive(Serialize, Deserialize)]
struct Stored<T> {
    /// The scored run's `run.json` and its log's line count.
    source: (String, usize),
    result: T,
}

/// What identifies a finished run: its `run.json` and how many steps its log holds.
fn run_source(run_dir: &Path) -> (String, usize) {
    let identity = std::fs::read_to_string(run_dir.join("run.json")).unwrap_or_default();
    let steps = std::fs::read_to_string(run_dir.join("log.jsonl")).map_or(0, |t| t.lines().count());
    (identity, steps)
}

fn reuse<T: serde::de::DeserializeOwned>(dir: &Path, run_dir: &Path) -> Option<T> {
    let text = std::fs::read_to_string(dir.join("result.json")).ok()?;
    let stored: Stored<T> = serde_json::from_str(&text).ok()?;
    (stored.source == run_source(run_dir)).then_some(stored.result)
}

fn store<T: Serialize>(dir: &Path, run_dir: &Path, result: &T) -> Result<()> {
    let doc = Stored {
        source: run_source(run_dir),
        result,
    };
    let text = serde_json::to_string(&doc).unwrap_or_default() + "\n";
    in_run(dir, write_atomic(&dir.join("result.json"), text.as_bytes()))
}

fn eval_gaze(
    model_dir: &Path,
    world: &Path,
    out: &Path,
    overlays: Option<(&Path, usize)>,
    observer: &dyn Observer,
) -> Result<GazeScores> {
    let run_dir = model_dir.parent().unwrap_or(model_dir);
    if let Some(r) = reuse::<GazeScores>(out, run_dir) {
        if overlays.is_none_or(|(o, _)| o.join("centre_bias.png").is_file()) {
            return Ok(r);
        }
    }
    let model = in_run(
        model_dir,
        FocusDriveModel::load_frozen(model_dir, &Device::Cpu).map_err(Into::into),
    )?;
    let source = gaze_source(world, "test");
    let frames = in_run(world, scan_frames(&source))?.frames;
    let total = frames.len() as u64;
    let (report, base) = in_run(
        out,
        evaluate(&model, &frames, &source, 0, true, |i| {
            observer.item(i as u64, total)
        }),
    )?;
    let base = base.ok_or_else(|| ExperimentError::Stored {
        path: out.to_path_buf(),
        message: "the centre-bias rows were requested but not computed".into(),
    })?;
    let all = |r: &focusdrive_train::gaze::EvalReport| {
        r.rows
            .last()
            .map(|x| x.1.clone())
            .ok_or_else(|| ExperimentError::Stored {
                path: out.to_path_buf(),
                message: "the gaze evaluation scored no frame".into(),
            })
    };
    let history = read_history(run_dir)?;
    let scores = GazeScores {
        model: all(&report)?,
        centre_bias: all(&base)?,
        per_frame_cc: report
            .frames
            .iter()
            .zip(&base.frames)
            .map(|(m, c)| (m.scores.cc, c.scores.cc))
            .collect(),
        steps: history.len() as u64,
        loss: (
            history.first().map_or(f64::NAN, |e| e.loss),
            history.last().map_or(f64::NAN, |e| e.loss),
        ),
    };
    if let Some((dir, n)) = overlays {
        crate::pictures::gaze_overlays(&model, &source, &frames, dir, n)?;
    }
    store(out, run_dir, &scores)?;
    Ok(scores)
}

fn read_history(run_dir: &Path) -> Result<Vec<LogEntry>> {
    let path = run_dir.join("log.jsonl");
    let text = std::fs::read_to_string(&path).map_err(|source| ExperimentError::Io {
        path: path.clone(),
        source,
    })?;
    text.lines()
        .map(|l| {
            serde_json::from_str(l).map_err(|e| ExperimentError::Stored {
                path: path.clone(),
                message: e.to_string(),
            })
        })
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn train_lm(
    p: &PlanStages,
    seed: u64,
    kind: LmKind,
    variant: Variant,
    world: &Path,
    base: &Path,
    out: &Path,
    observer: &dyn Observer,
) -> Result<PathBuf> {
    let run = LmRun {
        kind,
        data: world.to_path_buf(),
        split: "navtrain".into(),
        eval_split: None,
        base: ModelSource::Dir(base.to_path_buf()),
        variant,
        frame: Some(p.frame),
        settings: LmSettings {
            lr: p.lr,
            weight_decay: 0.05,
            robust_ce: false,
        },
        decode: DecodeSettings {
            max_new_tokens: p.max_new_tokens,
            ..DecodeSettings::default()
        },
    };
    let config = focusdrive_train::RunConfig {
        epochs: Some(match kind {
            LmKind::Warmup => p.warmup_epochs,
            LmKind::Sft => p.sft_epochs,
        }),
        steps: None,
        batch_size: 1,
        grad_accum: 1,
        warmup: Warmup::Steps(20),
        seed,
        ..PlanTask::preset(kind)
    };
    let summary = in_run(
        out,
        lm_run(&run, &setup(config, out, 200), &Solo, on_step(observer)),
    )?;
    Ok(summary.model_dir)
}

#[allow(clippy::too_many_arguments)]
/// GRPO from `sft` (the SFT model and its greedy PDMS on the training scenes, drawn as the
/// curves' reference level).
fn train_grpo(
    p: &PlanStages,
    seed: u64,
    spec: &PlannerSpec,
    world: &Path,
    (sft, sft_greedy): (&Path, Option<f64>),
    out: &Path,
    observer: &dyn Observer,
) -> Result<GrpoTrace> {
    let run = GrpoRun {
        data: world.to_path_buf(),
        split: "navtrain".into(),
        eval_split: None,
        model: sft.to_path_buf(),
        settings: GrpoSettings {
            group: p.grpo_group,
            max_new_tokens: p.max_new_tokens,
            lr: p.grpo_lr,
            ..GrpoSettings::default()
        },
        reward: Version::V1,
        train_eval_scenes: p.grpo_eval_scenes,
    };
    let config = focusdrive_train::RunConfig {
        steps: Some(p.grpo_steps),
        epochs: None,
        batch_size: p.grpo_scenes_per_step,
        seed,
        ..GrpoTask::preset()
    };
    let summary = in_run(
        out,
        grpo_run(&run, &setup(config, out, 200), &Solo, on_step(observer)),
    )?;
    in_run(
        out,
        write_curves_with(
            out,
            &summary.history,
            &GRPO_CURVES,
            &grpo_references(sft_greedy),
        ),
    )?;
    let pick = |k: &str| -> Vec<f64> {
        summary
            .history
            .iter()
            .map(|e| e.extra.get(k).copied().unwrap_or(f64::NAN))
            .collect()
    };
    Ok(GrpoTrace {
        row: spec.rft_row(),
        steps: summary.steps,
        reward: pick("reward"),
        parse_rate: pick("parse_rate"),
        focus_rate: pick("focus_rate"),
        skipped: pick("skipped"),
        kl: pick("kl"),
    })
}

/// What every plan evaluation of a seed shares.
struct EvalContext<'a> {
    train: &'a PlanSet,
    test: &'a PlanSet,
    decode: DecodeSettings,
    train_scenes: usize,
    observer: &'a dyn Observer,
}

/// Scores of a model's navtest evaluation (and, with `baselines`, the reference rows before
/// it); with `train_pdms`, also its greedy PDMS on the first training scenes.
fn eval_plan(
    ctx: &EvalContext<'_>,
    run_dir: &Path,
    out: &Path,
    row: &str,
    baselines: bool,
    train_pdms: bool,
    overlays: Option<(&Path, usize)>,
) -> Result<Vec<PlanScores>> {
    let observer = ctx.observer;
    if let Some(r) = reuse::<Vec<PlanScores>>(out, run_dir) {
        if overlays.is_none_or(|(o, _)| o.join(crate::pictures::PLAN_OVERLAYS_DONE).is_file()) {
            return Ok(r);
        }
    }
    let model_dir = run_dir.join("model");
    let model = in_run(
        &model_dir,
        load_planner(&model_dir, &Device::Cpu, DType::F32),
    )?;
    let label = model.variant().label();
    let total = ctx.test.len() as u64;
    let done = std::sync::atomic::AtomicU64::new(0);
    let tick = || {
        let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        observer.item(n, total);
    };
    let report = in_run(
        out,
        evaluate_plans(&model, ctx.test, label, ctx.decode, None, baselines, &tick),
    )?;
    let train = if train_pdms {
        let r = in_run(
            out,
            evaluate_plans(
                &model,
                ctx.train,
                label,
                ctx.decode,
                Some(ctx.train_scenes),
                false,
                &|| {},
            ),
        )?;
        Some(r.methods[0].pdms.mean_of("pdms"))
    } else {
        None
    };
    in_run(out, write_plan_eval(&report, out))?;
    if let Some((dir, n)) = overlays {
        crate::pictures::plan_overlays(ctx.test, &report, dir, n)?;
    }
    let mut rows = Vec::new();
    if baselines {
        for m in &report.methods[1..] {
            rows.push(scores_of(m, None));
        }
    }
    let mut own = scores_of(&report.methods[0], Some(&report));
    own.row = row.to_string();
    own.train_pdms = train;
    rows.push(own);
    store(out, run_dir, &rows)?;
    Ok(rows)
}

fn means(s: &focusdrive_pdm::dataset::Summary) -> Vec<(String, f64)> {
    s.means.iter().map(|m| (m.0.to_string(), m.1)).collect()
}

fn scores_of(m: &focusdrive_train::plan::MethodRow, own: Option<&PlanEval>) -> PlanScores {
    PlanScores {
        row: match m.label.as_str() {
            "Constant velocity" | "constant velocity" => "Constant velocity".into(),
            other => other.to_string(),
        },
        pdms: means(&m.pdms),
        epdms: means(&m.epdms),
        per_scene_pdms: own.map_or_else(Vec::new, |r| r.per_scene(Version::V1, "pdms")),
        per_scene_epdms: own.map_or_else(Vec::new, |r| r.per_scene(Version::V2, "epdms")),
        parse_rate: own.map(|r| r.rates.parse_rate()),
        focus_rate: own.map(|r| r.rates.focus_rate()),
        train_pdms: None,
        ec_scenes: m
            .epdms
            .means
            .iter()
            .find(|c| c.0 == "ec")
            .map_or(0, |c| c.2),
        displacement: m.displacement,
    }
}
