//! `focusdrive plan …`: the FocusDrive planner (paper Sec. 3.4, App. A.3).
//!
//! * `plan warmup --data ROOT --model DIR|tiny --out RUN`: the reference warm-up (objects with
//!   their references) on `ROOT/navtrain`;
//! * `plan sft --data ROOT --model DIR --out RUN [--variant …]`: planning SFT (focus when
//!   annotated, plan, 8 waypoints); `--model` is a warm-up run's `model/`, a Qwen3-VL directory or
//!   `tiny`;
//! * `plan predict --model RUN/model --data ROOT --split navtest --token T`: one completion,
//!   parsed, as JSON (`--overlay` draws it);
//! * `plan eval --model RUN/model --data ROOT --split navtest --out DIR`: greedy decoding of every
//!   scene, scored in process: the PDMS and EPDMS tables, per-scene rows and the trajectories.
//!
//! A run folder that holds a checkpoint resumes from it (same data, model and settings).

use super::args::{
    BaseModelArgs, DecodeArgs, DeviceArgs, LimitArgs, PlanDataArgs, PlanSplitsArgs, PrecisionArgs,
    RobustCeArgs,
};
use super::run::{eval_split, report_summary, RunArgs, PAIR_FLAGS};
use crate::output::{
    check_image_output, check_not_input, check_output_dir, setting_error, Progress,
};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use focusdrive_model::padt::Variant;
use focusdrive_model::qwen3vl::{DType, Device};
use focusdrive_model::FocusDriveModel;
use focusdrive_pdm::metrics::Version;
use focusdrive_train::plan::{
    evaluate_plans, predict, GrpoReport, GrpoSettings, GrpoTask, LmKind, LmReport, LmSettings,
    PlanSet, PlanTask,
};
use focusdrive_train::runs::{
    grpo_run, lm_run, plan_overlay_image, write_curves, write_image, write_plan_eval, GrpoRun,
    LmRun, GRPO_CURVES,
};
use focusdrive_train::FitSummary;
use std::path::{Path, PathBuf};

/// Planner subcommands.
#[derive(Debug, Subcommand)]
pub enum PlanCommand {
    /// Reference warm-up: describe and reference the scene's objects.
    Warmup(Box<TrainArgs>),
    /// Planning SFT: focus, plan and waypoints.
    Sft(Box<TrainArgs>),
    /// GRPO: reinforcement fine-tuning of an SFT planner with the PDMS reward.
    Grpo(Box<GrpoArgs>),
    /// One scene's completion, parsed, as JSON.
    Predict(PredictArgs),
    /// Greedy decoding of a split, scored with PDMS and EPDMS.
    Eval(EvalArgs),
}

/// `--variant`.
#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub(crate) enum VariantArg {
    /// Focus span with a patch reference embedded as its prototype.
    Focusdrive,
    /// The learned reference-ID control.
    LearnedId,
    /// The focus location as text coordinates.
    Text2d,
    /// No focus span.
    TextCot,
    /// Beyond the paper: one focus span per ordered focus label (the world's `--max-foci`).
    MultiFocus,
}

impl From<VariantArg> for Variant {
    fn from(v: VariantArg) -> Self {
        match v {
            VariantArg::Focusdrive => Variant::FocusDrive,
            VariantArg::LearnedId => Variant::LearnedId,
            VariantArg::Text2d => Variant::Text2d,
            VariantArg::TextCot => Variant::TextCot,
            VariantArg::MultiFocus => Variant::MultiFocus,
        }
    }
}

/// Arguments of `plan warmup` and `plan sft`.
#[derive(Debug, Args, Clone)]
pub struct TrainArgs {
    #[command(flatten)]
    pub(crate) data: PlanDataArgs,
    #[command(flatten)]
    pub(crate) splits: PlanSplitsArgs,
    #[command(flatten)]
    pub(crate) model: BaseModelArgs,
    /// The completion format (Tables 4–5 rows).
    #[arg(long, value_enum, default_value_t = VariantArg::Focusdrive)]
    pub(crate) variant: VariantArg,
    /// Resize every frame to WxH before the model sees it (e.g. 1920x1080, the paper's); default:
    /// the base model's setting, else each frame's own size.
    #[arg(long)]
    pub(crate) frame: Option<String>,
    #[command(flatten)]
    pub(crate) run: RunArgs,
    /// Peak learning rate (paper: 4e-5).
    #[arg(long, default_value_t = LmSettings::default().lr)]
    pub(crate) lr: f64,
    /// AdamW weight decay (biases and norms excluded, as the Hugging Face Trainer; paper: 0.05).
    #[arg(long, default_value_t = LmSettings::default().weight_decay)]
    pub(crate) weight_decay: f64,
    #[command(flatten)]
    pub(crate) robust_ce: RobustCeArgs,
    #[command(flatten)]
    pub(crate) decode: DecodeArgs,
}

/// `--reward`.
#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub(crate) enum RewardArg {
    /// Unscaled PDMS (NAVSIM v1.1), the paper's.
    Pdms,
    /// EPDMS (NAVSIM v2).
    Epdms,
}

/// Arguments of `plan grpo`.
#[derive(Debug, Args, Clone)]
pub struct GrpoArgs {
    #[command(flatten)]
    pub(crate) data: PlanDataArgs,
    #[command(flatten)]
    pub(crate) splits: PlanSplitsArgs,
    /// The SFT planner (`plan sft`'s `RUN/model`): the policy's start and the frozen KL reference.
    #[arg(long)]
    pub(crate) model: PathBuf,
    #[command(flatten)]
    pub(crate) run: RunArgs,
    /// Completions per scene G, from 2 to 256 (`focusdrive_train::plan::MAX_GROUP`).
    #[arg(long, default_value_t = GrpoSettings::default().group)]
    pub(crate) group: usize,
    /// Sampling temperature.
    #[arg(long, default_value_t = GrpoSettings::default().temperature)]
    pub(crate) temperature: f64,
    /// Nucleus mass (1: no truncation).
    #[arg(long, default_value_t = GrpoSettings::default().top_p)]
    pub(crate) top_p: f64,
    /// Generated-token limit of the rollouts and evaluations (1 to 32768, the model crate's
    /// `MAX_NEW_TOKENS`).
    #[arg(long, default_value_t = GrpoSettings::default().max_new_tokens)]
    pub(crate) max_new_tokens: usize,
    /// KL coefficient β.
    #[arg(long, default_value_t = GrpoSettings::default().beta)]
    pub(crate) beta: f64,
    /// Learning rate.
    #[arg(long, default_value_t = GrpoSettings::default().lr)]
    pub(crate) lr: f64,
    /// AdamW weight decay.
    #[arg(long, default_value_t = GrpoSettings::default().weight_decay)]
    pub(crate) weight_decay: f64,
    /// Groups whose reward std is below this are left out of the update.
    #[arg(long, default_value_t = GrpoSettings::default().min_reward_std)]
    pub(crate) min_reward_std: f64,
    /// The reward.
    #[arg(long, value_enum, default_value_t = RewardArg::Pdms)]
    pub(crate) reward: RewardArg,
    /// Training scenes decoded greedily at every evaluation (their PDMS should rise).
    #[arg(long, default_value_t = 32)]
    pub(crate) train_eval_scenes: usize,
}

/// Arguments of `plan predict`.
#[derive(Debug, Args)]
pub struct PredictArgs {
    /// A trained planner (`plan sft`'s `RUN/model`).
    #[arg(long)]
    model: PathBuf,
    #[command(flatten)]
    data: PlanDataArgs,
    /// Split folder.
    #[arg(long, default_value = "navtest")]
    split: String,
    /// The scene's token.
    #[arg(long)]
    token: String,
    /// Also draw the front image with the focus cell and the trajectory, beside a bird's-eye view.
    #[arg(long)]
    overlay: Option<PathBuf>,
    #[command(flatten)]
    decode: DecodeArgs,
    #[command(flatten)]
    device: DeviceArgs,
    #[command(flatten)]
    precision: PrecisionArgs,
}

/// Arguments of `plan eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A trained planner.
    #[arg(long)]
    model: PathBuf,
    #[command(flatten)]
    data: PlanDataArgs,
    /// Split folder.
    #[arg(long, default_value = "navtest")]
    split: String,
    /// Output folder: pdms.txt/json, epdms.txt/json, rows.jsonl, trajectories.jsonl.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    limit: LimitArgs,
    /// Also score the human, constant-velocity and PDM-Closed trajectories on the same scenes.
    #[arg(long)]
    baselines: bool,
    #[command(flatten)]
    decode: DecodeArgs,
    #[command(flatten)]
    device: DeviceArgs,
    #[command(flatten)]
    precision: PrecisionArgs,
}

/// Runs a `plan` subcommand.
pub fn run(cmd: PlanCommand) -> Result<()> {
    match cmd {
        PlanCommand::Warmup(a) => train(LmKind::Warmup, *a).map(|_| ()),
        PlanCommand::Sft(a) => train(LmKind::Sft, *a).map(|_| ()),
        PlanCommand::Grpo(a) => grpo(*a).map(|_| ()),
        PlanCommand::Predict(a) => predict_one(a),
        PlanCommand::Eval(a) => eval(a),
    }
}

/// GRPO's settings and the flags that set them.
const GRPO_FLAGS: [(&str, &str); 8] = [
    ("group", "--group"),
    ("max_new_tokens", "--max-new-tokens"),
    ("temperature", "--temperature"),
    ("top_p", "--top-p"),
    ("beta", "--beta"),
    ("lr", "--lr"),
    ("weight_decay", "--weight-decay"),
    ("min_reward_std", "--min-reward-std"),
];

/// Trains a warm-up or SFT run; returns the summary.
pub(crate) fn train(kind: LmKind, a: TrainArgs) -> Result<FitSummary<LmReport>> {
    let variant = Variant::from(a.variant);
    let eval_split = eval_split(&a.splits.eval_split);
    let decode = a.decode.settings()?;
    let prepared = a
        .run
        .prepare(PlanTask::preset(kind), &a.model.inputs(&a.data.data))?;
    let run = LmRun {
        kind,
        data: a.data.data.clone(),
        split: a.splits.split.clone(),
        eval_split,
        base: a.model.model.clone(),
        variant,
        frame: a
            .frame
            .as_deref()
            .map(super::gaze::parse_frame)
            .transpose()?,
        settings: LmSettings {
            lr: a.lr,
            weight_decay: a.weight_decay,
            robust_ce: a.robust_ce.robust_ce,
        },
        decode,
    };
    let what = match kind {
        LmKind::Warmup => "warm-up",
        LmKind::Sft => "sft",
    };
    let summary = lm_run(
        &run,
        &prepared.setup,
        prepared.comm.as_ref(),
        prepared.observer(what),
    )
    .map_err(|e| setting_error(e, &PAIR_FLAGS))
    .with_context(|| prepared.context())?;
    if !prepared.lead() {
        return Ok(summary); // rank 0 reports and draws
    }
    report_summary(&summary);
    match summary.eval.as_ref().map(|e| &e.report) {
        Some(LmReport::Plan(p)) => print!("{}\n{}", p.pdms_text(), p.epdms_text()),
        Some(LmReport::Loss { loss, samples }) => {
            println!("held-out warm-up loss {loss:.4} over {samples} samples")
        }
        None => {}
    }
    Ok(summary)
}

/// Runs GRPO; returns the summary.
pub(crate) fn grpo(a: GrpoArgs) -> Result<FitSummary<GrpoReport>> {
    let eval_split = eval_split(&a.splits.eval_split);
    let settings = GrpoSettings {
        group: a.group,
        temperature: a.temperature,
        top_p: a.top_p,
        max_new_tokens: a.max_new_tokens,
        beta: a.beta,
        lr: a.lr,
        weight_decay: a.weight_decay,
        min_reward_std: a.min_reward_std,
        ..GrpoSettings::default()
    };
    settings
        .validate()
        .map_err(|e| setting_error(e, &GRPO_FLAGS))?;
    let prepared = a.run.prepare(
        GrpoTask::preset(),
        &[
            ("--data", a.data.data.as_path()),
            ("--model", a.model.as_path()),
        ],
    )?;
    let run = GrpoRun {
        data: a.data.data.clone(),
        split: a.splits.split.clone(),
        eval_split,
        model: a.model.clone(),
        settings,
        reward: match a.reward {
            RewardArg::Pdms => Version::V1,
            RewardArg::Epdms => Version::V2,
        },
        train_eval_scenes: a.train_eval_scenes,
    };
    let summary = grpo_run(
        &run,
        &prepared.setup,
        prepared.comm.as_ref(),
        prepared.observer("grpo"),
    )
    .map_err(|e| setting_error(e, &PAIR_FLAGS))
    .with_context(|| prepared.context())?;
    if !prepared.lead() {
        return Ok(summary); // rank 0 reports and draws
    }
    report_summary(&summary);
    let curves = write_curves(&a.run.out, &summary.history, &GRPO_CURVES)?;
    println!("curves in {}", curves.display());
    if let Some(e) = &summary.eval {
        if e.report.train.rates.scenes > 0 {
            println!(
                "greedy PDMS on {} training scenes: {:.4}",
                e.report.train.rates.scenes,
                e.metrics.first().map_or(f64::NAN, |m| m.1)
            );
        }
        if let Some(t) = &e.report.test {
            print!("{}\n{}", t.pdms_text(), t.epdms_text());
        }
    }
    Ok(summary)
}

/// Loads a trained planner for inference on `device`, held and computing in `dtype`.
pub(crate) fn load_planner(dir: &Path, device: &Device, dtype: DType) -> Result<FocusDriveModel> {
    focusdrive_train::runs::load_planner(dir, device, dtype)
        .with_context(|| format!("loading {}", dir.display()))
}

fn predict_one(a: PredictArgs) -> Result<()> {
    let decode = a.decode.settings()?;
    if let Some(path) = &a.overlay {
        check_image_output(path, "--overlay")?;
    }
    check_not_input(
        &[("--overlay", a.overlay.as_deref())],
        &[
            ("--data", a.data.data.as_path()),
            ("--model", a.model.as_path()),
        ],
    )?;
    let set = PlanSet::read(&a.data.data, &a.split)?;
    let Some(i) = set.split.position(&a.token) else {
        bail!(
            "{}: no sample with token `{}`",
            set.dir().display(),
            a.token
        );
    };
    let model = load_planner(&a.model, &a.device.device()?, a.precision.dtype())?;
    let p = predict(&model, &set, i, decode)?;
    if let Some(path) = &a.overlay {
        write_image(path, &plan_overlay_image(&set, i, &p)?)?;
        eprintln!("wrote {}", path.display());
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&p).context("prediction JSON")?
    );
    Ok(())
}

fn eval(a: EvalArgs) -> Result<()> {
    let decode = a.decode.settings()?;
    check_not_input(
        &[("--out", Some(a.out.as_path()))],
        &[
            ("--data", a.data.data.as_path()),
            ("--model", a.model.as_path()),
        ],
    )?;
    check_output_dir(&a.out, "--out")?;
    let set = PlanSet::read(&a.data.data, &a.split)?;
    let model = load_planner(&a.model, &a.device.device()?, a.precision.dtype())?;
    let limit = a.limit.limit;
    let n = limit.unwrap_or(set.len()).min(set.len());
    let bar = Progress::new(n as u64, "scenes decoded");
    let label = model.variant().label();
    let report = evaluate_plans(&model, &set, label, decode, limit, a.baselines, &|| {
        bar.inc()
    })?;
    bar.finish();
    print!("{}\n{}", report.pdms_text(), report.epdms_text());
    for path in write_plan_eval(&report, &a.out)? {
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
