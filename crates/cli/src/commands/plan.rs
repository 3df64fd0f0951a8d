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

use super::gaze::parse_device;
use super::run::{base_model, report_summary, write_curves, RunArgs};
use crate::output::{check_image_output, check_output_dir, write_atomic, write_image, Progress};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use focusdrive_format::PatchGrid;
use focusdrive_model::model::{LoadOptions, ModelDescription};
use focusdrive_model::padt::Variant;
use focusdrive_model::FocusDriveModel;
use focusdrive_pdm::metrics::Version;
use focusdrive_train::frame::read_rgb;
use focusdrive_train::plan::encode::tokenizer_corpus;
use focusdrive_train::plan::{
    evaluate_plans, predict, DecodeSettings, GrpoEval, GrpoReport, GrpoSettings, GrpoTask, LmKind,
    LmReport, LmSettings, PlanEval, PlanEvalSet, PlanPrediction, PlanSet, PlanTask, Reward,
};
use focusdrive_train::FitSummary;
use focusdrive_world::chart::{render, Panel, PanelKind, PALETTE};
use focusdrive_world::plan_plot::plan_overlay;
use image::DynamicImage;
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
    /// A planning data root (holds `navtrain/`, `navtest/`; `world generate` writes one).
    #[arg(long)]
    pub(crate) data: PathBuf,
    /// Training split folder.
    #[arg(long, default_value = "navtrain")]
    pub(crate) split: String,
    /// Evaluation split folder (`none`: no evaluation).
    #[arg(long, default_value = "navtest")]
    pub(crate) eval_split: String,
    /// A FocusDrive model directory (e.g. a warm-up run's `model/`), a Qwen3-VL directory, or
    /// `tiny` for a fresh tiny model.
    #[arg(long)]
    pub(crate) model: String,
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
    /// PaDT's robust CE at the focus reference (the box's other cells masked).
    #[arg(long)]
    pub(crate) robust_ce: bool,
    /// Generated-token limit of the periodic plan evaluation.
    #[arg(long, default_value_t = DecodeSettings::default().max_new_tokens)]
    pub(crate) max_new_tokens: usize,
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
    /// A planning data root.
    #[arg(long)]
    pub(crate) data: PathBuf,
    /// Training split folder.
    #[arg(long, default_value = "navtrain")]
    pub(crate) split: String,
    /// Held-out split evaluated at the end (and every --eval-every steps); `none`: no test split.
    #[arg(long, default_value = "navtest")]
    pub(crate) eval_split: String,
    /// The SFT planner (`plan sft`'s `RUN/model`): the policy's start and the frozen KL reference.
    #[arg(long)]
    pub(crate) model: PathBuf,
    #[command(flatten)]
    pub(crate) run: RunArgs,
    /// Completions per scene G.
    #[arg(long, default_value_t = GrpoSettings::default().group)]
    pub(crate) group: usize,
    /// Sampling temperature.
    #[arg(long, default_value_t = GrpoSettings::default().temperature)]
    pub(crate) temperature: f64,
    /// Nucleus mass (1: no truncation).
    #[arg(long, default_value_t = GrpoSettings::default().top_p)]
    pub(crate) top_p: f64,
    /// Generated-token limit of the rollouts and evaluations.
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
    /// A planning data root.
    #[arg(long)]
    data: PathBuf,
    /// Split folder.
    #[arg(long, default_value = "navtest")]
    split: String,
    /// The scene's token.
    #[arg(long)]
    token: String,
    /// Also draw the front image with the focus cell and the trajectory, beside a bird's-eye view.
    #[arg(long)]
    overlay: Option<PathBuf>,
    /// Generated-token limit.
    #[arg(long, default_value_t = DecodeSettings::default().max_new_tokens)]
    max_new_tokens: usize,
    /// `cpu` or `cuda:N`.
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// Arguments of `plan eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A trained planner.
    #[arg(long)]
    model: PathBuf,
    /// A planning data root.
    #[arg(long)]
    data: PathBuf,
    /// Split folder.
    #[arg(long, default_value = "navtest")]
    split: String,
    /// Output folder: pdms.txt/json, epdms.txt/json, rows.jsonl, trajectories.jsonl.
    #[arg(long)]
    out: PathBuf,
    /// Evaluate the first N scenes only (N ≥ 1; default: all).
    #[arg(long, value_parser = super::run::at_least_one)]
    limit: Option<usize>,
    /// Also score the human, constant-velocity and PDM-Closed trajectories on the same scenes.
    #[arg(long)]
    baselines: bool,
    /// Generated-token limit.
    #[arg(long, default_value_t = DecodeSettings::default().max_new_tokens)]
    max_new_tokens: usize,
    /// `cpu` or `cuda:N`.
    #[arg(long, default_value = "cpu")]
    device: String,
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

/// The heads a planning run trains: the base model's own description with `variant` (its gaze
/// adapter kept only while the variant has references), or the default planner's.
fn run_description(
    base: &Path,
    variant: Variant,
    frame: Option<[u32; 2]>,
) -> Result<ModelDescription> {
    let mut d = ModelDescription::read(base)?.unwrap_or_default();
    d.padt.variant = variant;
    if !variant.has_references() {
        d.gaze_adapter = None;
    }
    if frame.is_some() {
        d.frame = frame;
    }
    Ok(d)
}

/// The evaluation split `split` of `data` (`none`: no evaluation).
fn held_out(data: &Path, split: &str) -> Result<Option<PlanSet>> {
    if split == "none" {
        return Ok(None);
    }
    Ok(Some(PlanSet::read(data, split)?))
}

/// Trains a warm-up or SFT run; returns the summary (the demo reads it).
pub(crate) fn train(kind: LmKind, a: TrainArgs) -> Result<FitSummary<LmReport>> {
    let prepared = a.run.prepare(PlanTask::preset(kind))?;
    let (run, device) = (&prepared.run, prepared.device.clone());
    if a.max_new_tokens == 0 {
        bail!("--max-new-tokens must be at least 1");
    }
    let settings = LmSettings {
        lr: a.lr,
        weight_decay: a.weight_decay,
        robust_ce: a.robust_ce,
    };
    let frame = a
        .frame
        .as_deref()
        .map(super::gaze::parse_frame)
        .transpose()?;
    let variant = Variant::from(a.variant);
    if kind == LmKind::Warmup && !variant.has_references() {
        bail!("--variant {variant}: the reference warm-up trains references (use focusdrive, learned-id or multi-focus)");
    }
    let train_set = PlanSet::read(&a.data, &a.split)?;
    let eval_set = held_out(&a.data, &a.eval_split)?;
    let base = base_model(
        &a.model,
        &a.run.out,
        run.seed,
        prepared.comm.as_ref(),
        || Ok(tokenizer_corpus(&train_set.split.samples)?),
    )?;
    let model = FocusDriveModel::load(
        &base,
        &LoadOptions {
            description: Some(run_description(&base, variant, frame)?),
            seed: run.seed,
            device,
        },
    )
    .with_context(|| format!("loading {}", base.display()))?;
    let model = prepared.computing(model)?;
    let eval = eval_set.map(|set| PlanEvalSet {
        set,
        decode: DecodeSettings {
            max_new_tokens: a.max_new_tokens,
            ..DecodeSettings::default()
        },
    });
    let task = PlanTask::new(&model, kind, settings, train_set, eval)?;
    let what = match kind {
        LmKind::Warmup => "warm-up",
        LmKind::Sft => "sft",
    };
    let summary = prepared.fit(&model, &task, what)?;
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

/// Runs GRPO; returns the summary (the demo reads it).
pub(crate) fn grpo(a: GrpoArgs) -> Result<FitSummary<GrpoReport>> {
    let prepared = a.run.prepare(GrpoTask::preset())?;
    let (run, device) = (&prepared.run, prepared.device.clone());
    let settings = GrpoSettings {
        group: a.group,
        temperature: a.temperature,
        top_p: a.top_p,
        max_new_tokens: a.max_new_tokens,
        beta: a.beta,
        lr: a.lr,
        weight_decay: a.weight_decay,
        min_reward_std: a.min_reward_std,
        reward: match a.reward {
            RewardArg::Pdms => Reward::Pdms,
            RewardArg::Epdms => Reward::Epdms,
        },
        ..GrpoSettings::default()
    };
    settings.validate().context("GRPO settings")?;
    let train_set = PlanSet::read(&a.data, &a.split)?;
    let test = held_out(&a.data, &a.eval_split)?.map(|set| PlanEvalSet {
        set,
        decode: DecodeSettings {
            max_new_tokens: a.max_new_tokens,
            ..DecodeSettings::default()
        },
    });
    let reference = prepared.computing(load_planner(&a.model, &a.run.device)?)?;
    let policy = FocusDriveModel::load(
        &a.model,
        &LoadOptions {
            description: None,
            seed: run.seed,
            device,
        },
    )
    .with_context(|| format!("loading {}", a.model.display()))?;
    let policy = prepared.computing(policy)?;
    let task = GrpoTask::new(
        &policy,
        reference,
        settings,
        train_set,
        GrpoEval {
            train_scenes: a.train_eval_scenes,
            test,
        },
    )?;
    let summary = prepared.fit(&policy, &task, "grpo")?;
    if !prepared.lead() {
        return Ok(summary); // rank 0 reports and draws
    }
    report_summary(&summary);
    let curves = write_curves(
        &a.run.out,
        &summary.history,
        &[
            "reward",
            "reward_std",
            "skipped",
            "kl",
            "completion_tokens",
            "parse_rate",
            "focus_rate",
        ],
    )?;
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

/// Loads a trained planner for inference.
pub(crate) fn load_planner(dir: &Path, device: &str) -> Result<FocusDriveModel> {
    if ModelDescription::read(dir)?.is_none() {
        bail!(
            "{}: not a FocusDrive model (no focusdrive.json); train one with `focusdrive plan sft`",
            dir.display()
        );
    }
    FocusDriveModel::load_frozen(dir, &parse_device(device)?)
        .with_context(|| format!("loading {}", dir.display()))
}

fn predict_one(a: PredictArgs) -> Result<()> {
    if a.max_new_tokens == 0 {
        bail!("--max-new-tokens must be at least 1");
    }
    if let Some(path) = &a.overlay {
        check_image_output(path, "--overlay")?;
    }
    let set = PlanSet::read(&a.data, &a.split)?;
    let Some(i) = set.split.position(&a.token) else {
        bail!(
            "{}: no sample with token `{}`",
            set.dir().display(),
            a.token
        );
    };
    let model = load_planner(&a.model, &a.device)?;
    let p = predict(
        &model,
        &set,
        i,
        DecodeSettings {
            max_new_tokens: a.max_new_tokens,
            ..DecodeSettings::default()
        },
    )?;
    if let Some(path) = &a.overlay {
        write_image(path, &overlay_image(&set, i, &p)?)?;
        eprintln!("wrote {}", path.display());
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&p).context("prediction JSON")?
    );
    Ok(())
}

/// The prediction picture of sample `i`: the front image with focus cell and trajectory, beside
/// a bird's-eye view.
pub(crate) fn overlay_image(set: &PlanSet, i: usize, p: &PlanPrediction) -> Result<DynamicImage> {
    let sample = set.sample(i);
    let front = read_rgb(&set.split.image_path(sample))
        .with_context(|| format!("reading the image of `{}`", sample.token))?;
    let grid = PatchGrid::for_image(front.width(), front.height())?;
    let waypoints = p
        .parsed
        .as_ref()
        .map_or(&[][..], |c| c.waypoints.as_slice());
    Ok(DynamicImage::ImageRgb8(plan_overlay(
        &front,
        sample.intrinsics.as_ref(),
        &grid,
        &set.split.scenes[i],
        waypoints,
        p.focus_cell,
    )))
}

/// Writes the outputs of a plan evaluation into `out`; returns the files written.
pub(crate) fn write_eval(report: &PlanEval, out: &Path) -> Result<Vec<PathBuf>> {
    let json = |v: serde_json::Value| serde_json::to_string_pretty(&v).unwrap_or_default() + "\n";
    let doc = report.to_json();
    let files = [
        ("pdms.txt", report.pdms_text()),
        ("epdms.txt", report.epdms_text()),
        ("eval.json", json(doc)),
        ("rows.jsonl", report.rows_jsonl()),
        ("trajectories.jsonl", report.trajectories_jsonl()),
    ];
    let mut written = Vec::new();
    for (name, text) in files {
        let path = out.join(name);
        write_atomic(&path, text.as_bytes())?;
        written.push(path);
    }
    let path = out.join("subscores.png");
    write_image(&path, &DynamicImage::ImageRgb8(subscore_histograms(report)))?;
    written.push(path);
    Ok(written)
}

/// Histograms of the model's per-scene PDMS sub-scores (NAVSIM v1.1 columns), one panel each.
fn subscore_histograms(report: &PlanEval) -> image::RgbImage {
    let panels: Vec<Panel> = focusdrive_train::plan::eval::PDMS_COLUMNS
        .iter()
        .enumerate()
        .map(|(i, (label, col))| Panel {
            title: format!("{label} per scene ({})", report.methods[0].label),
            kind: PanelKind::Histogram {
                values: report.per_scene(Version::V1, col),
                bins: 10,
                range: (0.0, 1.0),
                colour: PALETTE[i % PALETTE.len()],
            },
        })
        .collect();
    render(&panels, 3)
}

fn eval(a: EvalArgs) -> Result<()> {
    if a.max_new_tokens == 0 {
        bail!("--max-new-tokens must be at least 1");
    }
    check_output_dir(&a.out, "--out")?;
    let set = PlanSet::read(&a.data, &a.split)?;
    let model = load_planner(&a.model, &a.device)?;
    let n = a.limit.unwrap_or(set.len()).min(set.len());
    let bar = Progress::new(n as u64, "scenes decoded");
    let label = model.variant().label();
    let report = evaluate_plans(
        &model,
        &set,
        label,
        DecodeSettings {
            max_new_tokens: a.max_new_tokens,
            ..DecodeSettings::default()
        },
        a.limit,
        a.baselines,
        &|| bar.inc(),
    )?;
    bar.finish();
    print!("{}\n{}", report.pdms_text(), report.epdms_text());
    for path in write_eval(&report, &a.out)? {
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
