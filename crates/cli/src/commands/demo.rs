//! `focusdrive demo` and `focusdrive reproduce`: the experiment runner of
//! `focusdrive-experiment` on the embedded synthetic world, on a CPU.
//!
//! Glue only: the flags override the library's recipe ([`Recipe::demo`], one seed;
//! [`Recipe::reproduce`], three seeds and every Table 5 variant), the runner trains and
//! evaluates (reusing finished runs, so a killed command resumes where it was), and the report
//! is printed and written (`report.md`, `report.json`, `deltas.png`, `grpo.png`) into `--out`.
//! Progress: one line per stage on stderr with the time spent and an estimate of the time left,
//! and a bar (or periodic lines) per stage.

use crate::output::Progress;
use anyhow::{Context, Result};
use clap::Args;
use focusdrive_experiment::{
    run as run_recipe, write_report, ExperimentError, Observer, Recipe, Report, StageStart,
};
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

/// The recipe flags `demo` and `reproduce` share (each overrides the preset).
#[derive(Debug, Args)]
pub struct RecipeArgs {
    /// Scenes of each seed's synthetic world (every 5th in navtest).
    #[arg(long)]
    scenes: Option<u64>,
    /// Share of the scenes written as logs of 4 frames (their later frames have EC measured).
    #[arg(long)]
    log_share: Option<f64>,
    /// Gaze training epochs over the training frames.
    #[arg(long)]
    epochs: Option<u64>,
    /// Gaze frames per optimiser step (they run in parallel on the CPU's cores).
    #[arg(long)]
    batch_size: Option<usize>,
    /// Learning rate of the gaze VLM (demo setting).
    #[arg(long)]
    lr_vlm: Option<f64>,
    /// Learning rate of the gaze adapter (demo setting).
    #[arg(long)]
    lr_adapter: Option<f64>,
    /// Reference warm-up epochs of the planners (demo setting; the paper's is 2).
    #[arg(long)]
    warmup_epochs: Option<u64>,
    /// Planning SFT epochs (demo setting; the paper's is 3).
    #[arg(long)]
    sft_epochs: Option<u64>,
    /// Text width of the planners' fresh tiny Qwen3-VL (demo setting).
    #[arg(long)]
    planner_hidden: Option<usize>,
    /// Text decoder layers of the planners' fresh tiny Qwen3-VL (demo setting).
    #[arg(long)]
    planner_layers: Option<usize>,
    /// Learning rate of the planners' warm-up and SFT (demo setting).
    #[arg(long)]
    lr_plan: Option<f64>,
    /// GRPO steps (one scene's group each) from each SFT planner (demo setting).
    #[arg(long)]
    grpo_steps: Option<u64>,
    /// Scenes (groups) per GRPO step (demo setting).
    #[arg(long)]
    grpo_scenes_per_step: Option<usize>,
    /// GRPO completions per scene G (demo setting; the paper's is 16).
    #[arg(long)]
    grpo_group: Option<usize>,
    /// GRPO learning rate (demo setting; the paper's is 1e-5).
    #[arg(long)]
    lr_grpo: Option<f64>,
    /// Training scenes decoded greedily before and after GRPO.
    #[arg(long)]
    grpo_eval_scenes: Option<usize>,
    /// Generated-token limit of the plan evaluations and the GRPO rollouts.
    #[arg(long)]
    max_new_tokens: Option<usize>,
    /// Test frames (gaze) and test scenes (planning) drawn as overlays (first seed).
    #[arg(long)]
    overlays: Option<usize>,
    /// Skip the planning stages (gaze only).
    #[arg(long)]
    gaze_only: bool,
    /// Only the FocusDrive planner's warm-up → SFT and its evaluation (no gaze, other
    /// planners or GRPO).
    #[arg(long, conflicts_with = "gaze_only")]
    planner_sft_only: bool,
}

/// Arguments of `focusdrive demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "focusdrive-demo")]
    out: PathBuf,
    /// Seed of the world and of the training runs.
    #[arg(long, default_value_t = Recipe::demo().seeds[0])]
    seed: u64,
    #[command(flatten)]
    recipe: RecipeArgs,
}

/// Arguments of `focusdrive reproduce`.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Output folder.
    #[arg(long, default_value = "focusdrive-reproduce")]
    out: PathBuf,
    /// Number of seeds (seeds 0, 1, …; each seeds its world and its training runs); default:
    /// the recipe's (3).
    #[arg(long)]
    seeds: Option<u64>,
    #[command(flatten)]
    recipe: RecipeArgs,
}

impl RecipeArgs {
    /// `preset` with the flags applied.
    fn apply(&self, mut r: Recipe) -> Recipe {
        set(&mut r.world.scenes, self.scenes);
        set(&mut r.world.log_share, self.log_share);
        set(&mut r.overlays, self.overlays);
        if let Some(g) = &mut r.gaze {
            set(&mut g.epochs, self.epochs);
            set(&mut g.batch_size, self.batch_size);
            set(&mut g.lr_vlm, self.lr_vlm);
            set(&mut g.lr_adapter, self.lr_adapter);
        }
        if let Some(p) = &mut r.plan {
            set(&mut p.warmup_epochs, self.warmup_epochs);
            set(&mut p.sft_epochs, self.sft_epochs);
            set(&mut p.planner_hidden, self.planner_hidden);
            set(&mut p.planner_layers, self.planner_layers);
            set(&mut p.lr, self.lr_plan);
            set(&mut p.grpo_steps, self.grpo_steps);
            set(&mut p.grpo_group, self.grpo_group);
            set(&mut p.grpo_scenes_per_step, self.grpo_scenes_per_step);
            set(&mut p.grpo_lr, self.lr_grpo);
            set(&mut p.grpo_eval_scenes, self.grpo_eval_scenes);
            set(&mut p.max_new_tokens, self.max_new_tokens);
        }
        if self.gaze_only {
            r.plan = None;
        }
        if self.planner_sft_only {
            r.gaze = None;
            if let Some(p) = &mut r.plan {
                p.planners
                    .retain(|s| s.row == focusdrive_experiment::claims::rows::FOCUSDRIVE_SFT);
                for s in &mut p.planners {
                    s.grpo = false;
                }
            }
        }
        r
    }
}

/// `*slot = v` when the flag was given.
fn set<T>(slot: &mut T, v: Option<T>) {
    if let Some(v) = v {
        *slot = v;
    }
}

/// The flag a recipe field is set by (for errors in the user's terms).
fn flag_of(field: &str) -> Option<&'static str> {
    Some(match field {
        "world.scenes" => "--scenes",
        "world.log_share" => "--log-share",
        "gaze.epochs" => "--epochs",
        "gaze.batch_size" => "--batch-size",
        "gaze.lr_vlm" => "--lr-vlm",
        "gaze.lr_adapter" => "--lr-adapter",
        "plan.warmup_epochs" => "--warmup-epochs",
        "plan.sft_epochs" => "--sft-epochs",
        "plan.planner_hidden" => "--planner-hidden",
        "plan.planner_layers" => "--planner-layers",
        "plan.lr" => "--lr-plan",
        "plan.grpo_steps" => "--grpo-steps",
        "plan.grpo_group" => "--grpo-group",
        "plan.grpo_scenes_per_step" => "--grpo-scenes-per-step",
        "plan.grpo_lr" => "--lr-grpo",
        "plan.max_new_tokens" => "--max-new-tokens / --grpo-eval-scenes",
        "seeds" => "--seeds",
        _ => return None,
    })
}

/// Checks the recipe before any work, naming the flag.
fn checked(recipe: Recipe) -> Result<Recipe> {
    match recipe.validate() {
        Ok(()) => Ok(recipe),
        Err(ExperimentError::Setting {
            field,
            value,
            expected,
        }) => match flag_of(field) {
            Some(flag) => anyhow::bail!("{flag} {value}: expected {expected}"),
            None => anyhow::bail!("recipe field `{field}` = {value}: expected {expected}"),
        },
        Err(e) => Err(e.into()),
    }
}

/// Stage lines and per-stage progress on stderr.
struct Lines {
    current: Mutex<Option<(Progress, String)>>,
}

impl Lines {
    fn with<F: FnOnce(&Progress)>(&self, total: u64, what: &str, f: F) {
        let mut cur = self.current.lock().unwrap_or_else(|p| p.into_inner());
        let fresh = !matches!(&*cur, Some((_, w)) if w == what);
        if fresh {
            if let Some((p, _)) = cur.take() {
                p.finish();
            }
            *cur = Some((Progress::new(total, what), what.to_string()));
        }
        if let Some((p, _)) = &*cur {
            f(p);
        }
    }
}

fn minutes(s: f64) -> String {
    let s = s.round() as u64;
    if s < 60 {
        format!("{s} s")
    } else {
        format!("{} min {:02} s", s / 60, s % 60)
    }
}

impl Observer for Lines {
    fn stage(&self, s: &StageStart) {
        if let Some((p, _)) = self
            .current
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .take()
        {
            p.finish();
        }
        let left = s
            .left
            .map_or(String::new(), |l| format!(", about {} left", minutes(l)));
        eprintln!(
            "[{}/{}] seed {}: {} ({} in{left})",
            s.index,
            s.total,
            s.seed,
            s.name,
            minutes(s.elapsed)
        );
    }

    fn step(&self, done: u64, total: u64, fields: &str) {
        self.with(total, "steps", |p| p.set_done(done, fields));
    }

    fn item(&self, done: u64, total: u64) {
        self.with(total, "items", |p| p.set_done(done, ""));
    }
}

/// Runs `recipe` into `out` and prints its report.
fn execute(recipe: Recipe, out: PathBuf) -> Result<()> {
    crate::output::check_output_dir(&out, "--out")?;
    let recipe = checked(recipe)?;
    let started = Instant::now();
    let lines = Lines {
        current: Mutex::new(None),
    };
    let results = run_recipe(&recipe, &out, &lines)?;
    if let Some((p, _)) = lines
        .current
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .take()
    {
        p.finish();
    }
    let report = Report::new(&recipe, results, started.elapsed().as_secs_f64());
    print!("{}", report.markdown());
    let written = write_report(&report, &out).context("writing the report")?;
    for path in written {
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

/// Runs `focusdrive demo`.
pub fn run(a: DemoArgs) -> Result<()> {
    let mut recipe = a.recipe.apply(Recipe::demo());
    recipe.seeds = vec![a.seed];
    execute(recipe, a.out)
}

/// Runs `focusdrive reproduce`.
pub fn reproduce(a: ReproduceArgs) -> Result<()> {
    let mut recipe = a.recipe.apply(Recipe::reproduce());
    if let Some(n) = a.seeds {
        recipe.seeds = (0..n).collect();
    }
    execute(recipe, a.out)
}
