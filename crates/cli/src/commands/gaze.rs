//! `focusdrive gaze …`: train, run and evaluate the FocusDrive gaze model (paper Sec. 3.4).
//!
//! * `gaze train --data W3DA_ROOT --model DIR|tiny --out DIR` trains Qwen3-VL + visual
//!   references + gaze adapter jointly (checkpoints `DIR/checkpoint-<step>`, final model
//!   `DIR/model`); an `--out` that holds a checkpoint resumes from it. `--model tiny` writes a
//!   fresh tiny Qwen3-VL (tokenizer trained on the training texts) to `DIR/base` first.
//! * `gaze predict --model DIR --image FILE --scene TEXT --out heatmap.png` runs one forward
//!   pass and writes the 256×256 map (and, with `--overlay`, the map over the image).
//! * `gaze eval --model DIR --data W3DA_ROOT` prints Table-1 rows (Normal = DR(eye)VE + LBW,
//!   Safety = BDD-A, Accident = DADA, other datasets by name, All) with the metrics of
//!   `eval gaze`; `--baseline` adds the centre-bias rows.

use super::args::{
    AucSeedArgs, BaseModelArgs, DeviceArgs, GazeOutputsArgs, LimitArgs, RobustCeArgs,
};
use super::eval::gaze::render_table;
use super::run::{eval_split, report_summary, RunArgs, PAIR_FLAGS};
use crate::output::{
    check_image_output, check_max_new_tokens, check_not_input, setting_error, write_atomic,
    Progress,
};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use focusdrive_data::w3da::QUESTION_TEMPLATE;
use focusdrive_imageio::{ReadLimits, ShapeLimits};
use focusdrive_metrics::MeanReport;
use focusdrive_model::gaze::GazeAdapterConfig;
use focusdrive_model::model::{ModelDescription, DESCRIPTION_FILE};
use focusdrive_model::padt::{PadtConfig, Variant};
use focusdrive_model::FocusDriveModel;
use focusdrive_train::frame::read_model_image;
use focusdrive_train::gaze::{
    evaluate, explain as gaze_explain, gaze_levels, gaze_overlay, predict as gaze_predict,
    scan_frames, EvalReport, GazeSettings, GazeSource, GazeTask, OverlayScale,
};
use focusdrive_train::runs::{gaze_run, write_image, GazeRun};
use focusdrive_train::FitSummary;
use serde_json::json;
use std::path::{Path, PathBuf};

/// Gaze-model subcommands.
#[derive(Debug, Subcommand)]
pub enum GazeCommand {
    /// Train the gaze model on a W3DA-layout root.
    Train(Box<TrainArgs>),
    /// Predict one heatmap.
    Predict(PredictArgs),
    /// Evaluate on a W3DA-layout split (Table 1 rows).
    Eval(EvalArgs),
}

/// Where the frames are.
#[derive(Debug, Args, Clone)]
pub struct DataArgs {
    /// W3DA root (holds `<dataset>/<split>/<video>/…`; `world generate` writes one to `OUT/w3da`).
    #[arg(long)]
    pub(crate) data: PathBuf,
    /// Sub-datasets to use, comma-separated (default: every folder with the split).
    #[arg(long, value_delimiter = ',')]
    pub(crate) datasets: Vec<String>,
    /// The scene description is the question cut before this text (default: the synthetic
    /// world's question template; for real W3DA pass the first words of LLada's BLANK_QUESTION).
    #[arg(long)]
    pub(crate) template_start: Option<String>,
}

impl DataArgs {
    pub(crate) fn source(&self, split: &str) -> GazeSource {
        GazeSource {
            root: self.data.clone(),
            split: split.to_string(),
            datasets: self.datasets.clone(),
            template_start: self
                .template_start
                .clone()
                .unwrap_or_else(|| QUESTION_TEMPLATE.to_string()),
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub(crate) enum ReferenceArg {
    /// PaDT prototypes as input embeddings.
    Prototype,
    /// Learned reference ids (the paper's ablation).
    LearnedId,
}

/// Arguments of `gaze train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    #[command(flatten)]
    pub(crate) data: DataArgs,
    /// Training split folder.
    #[arg(long, default_value = "training")]
    pub(crate) split: String,
    /// Evaluation split folder (`none`: no evaluation).
    #[arg(long, default_value = "test")]
    pub(crate) eval_split: String,
    #[command(flatten)]
    pub(crate) model: BaseModelArgs,
    #[command(flatten)]
    pub(crate) run: RunArgs,
    /// Learning rate of Qwen3-VL and the projector (paper: 1e-5).
    #[arg(long, default_value_t = GazeSettings::default().lr_vlm)]
    pub(crate) lr_vlm: f64,
    /// Learning rate of the gaze adapter (paper: 1e-4).
    #[arg(long, default_value_t = GazeSettings::default().lr_adapter)]
    pub(crate) lr_adapter: f64,
    /// AdamW weight decay (biases and norms excluded, as the Hugging Face Trainer).
    #[arg(long, default_value_t = GazeSettings::default().weight_decay)]
    pub(crate) weight_decay: f64,
    #[command(flatten)]
    pub(crate) robust_ce: RobustCeArgs,
    /// Frame size WxH every image is resized to (paper: 1024x576).
    #[arg(long, default_value = "1024x576")]
    pub(crate) frame: String,
    /// Channels of the adapter's convolutions, at most 1024 (the model crate's
    /// `MAX_ADAPTER_CHANNELS`).
    #[arg(long, default_value_t = GazeAdapterConfig::default().channels)]
    pub(crate) adapter_channels: usize,
    /// Rank of the reference projector (paper: 64).
    #[arg(long, default_value_t = PadtConfig::default().rank)]
    pub(crate) rank: usize,
    /// Reference input embeddings.
    #[arg(long, value_enum, default_value_t = ReferenceArg::Prototype)]
    pub(crate) reference: ReferenceArg,
    /// Rows of the learned reference-id table (`--reference learned-id`).
    #[arg(long, default_value_t = PadtConfig::default().learned_id_rows)]
    pub(crate) table_size: usize,
}

/// Arguments of `gaze predict`.
#[derive(Debug, Args)]
pub struct PredictArgs {
    /// A trained gaze model directory (`gaze train`'s `OUT/model` or a checkpoint).
    #[arg(long)]
    model: PathBuf,
    /// Front-camera image.
    #[arg(long)]
    image: PathBuf,
    /// Scenario description.
    #[arg(long)]
    scene: String,
    /// Output heatmap (8-bit gray, 256×256, level = round(255·Ĝ); PNG or JPEG by the extension).
    #[arg(long)]
    out: PathBuf,
    /// Also write the heatmap blended over the image, with a colour bar (PNG or JPEG by the
    /// extension).
    #[arg(long)]
    overlay: Option<PathBuf>,
    /// What the ends of the overlay's colour scale stand for: `stretch` (the map's own minimum
    /// and maximum, printed on the bar) or `absolute` (Ĝ = 0 and 1, so maps compare).
    #[arg(long, value_enum, default_value_t = ScaleArg::Stretch)]
    overlay_scale: ScaleArg,
    /// Also generate the focus span and explanation (greedy, at most N tokens, N from 1 to
    /// 32768, the model crate's `MAX_NEW_TOKENS`) and print it.
    #[arg(long, value_name = "N")]
    explain: Option<usize>,
    #[command(flatten)]
    device: DeviceArgs,
}

/// Arguments of `gaze eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A trained gaze model directory.
    #[arg(long)]
    model: PathBuf,
    #[command(flatten)]
    data: DataArgs,
    /// Split folder.
    #[arg(long, default_value = "test")]
    split: String,
    #[command(flatten)]
    limit: LimitArgs,
    /// Also score the centre-bias baseline.
    #[arg(long)]
    baseline: bool,
    #[command(flatten)]
    seed: AucSeedArgs,
    #[command(flatten)]
    outputs: GazeOutputsArgs,
    #[command(flatten)]
    device: DeviceArgs,
}

/// `--overlay-scale`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub(crate) enum ScaleArg {
    /// The map's own minimum and maximum.
    Stretch,
    /// Ĝ = 0 and Ĝ = 1.
    Absolute,
}

impl From<ScaleArg> for OverlayScale {
    fn from(a: ScaleArg) -> Self {
        match a {
            ScaleArg::Stretch => Self::Stretch,
            ScaleArg::Absolute => Self::Absolute,
        }
    }
}

/// Runs a gaze subcommand.
pub fn run(cmd: GazeCommand) -> Result<()> {
    match cmd {
        GazeCommand::Train(a) => train(*a).map(|_| ()),
        GazeCommand::Predict(a) => predict(a),
        GazeCommand::Eval(a) => eval(a),
    }
}

/// A `--frame WxH`: both sides at least 32 px, at most the largest image we read
/// (`focusdrive-imageio`'s 8192 px), and no more elongated than [`ShapeLimits::default`]; checked
/// before anything is allocated.
pub(crate) fn parse_frame(text: &str) -> Result<[u32; 2]> {
    let parsed = text
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)));
    let max = ReadLimits::default().max_side;
    let shape = ShapeLimits::default();
    let min = shape.min_side;
    match parsed {
        Some((w, h)) if (min..=max).contains(&w) && (min..=max).contains(&h) => {
            match shape.problem((w, h)) {
                Some(problem) => bail!("--frame {text}: {problem}"),
                None => Ok([w, h]),
            }
        }
        _ => bail!(
            "--frame: expected WxH with both sides from {min} to {max} px (e.g. 1024x576), got `{text}`"
        ),
    }
}

/// A refusal of the model description `gaze train` builds, said with the flag of its field.
fn description_flag(e: focusdrive_model::ModelError) -> anyhow::Error {
    use focusdrive_model::ModelError;
    if let ModelError::Description { field, message, .. } = &e {
        let flag = match field.as_str() {
            "frame" => Some("--frame"),
            "padt.rank" => Some("--rank"),
            "padt.learned_id_rows" => Some("--table-size"),
            "gaze_adapter.channels" => Some("--adapter-channels"),
            _ => None,
        };
        if let Some(flag) = flag {
            return anyhow::anyhow!("{flag}: {message}");
        }
    }
    e.into()
}

/// Trains; returns the summary.
pub(crate) fn train(a: TrainArgs) -> Result<FitSummary<EvalReport>> {
    let frame = parse_frame(&a.frame)?;
    let prepared = a
        .run
        .prepare(GazeTask::preset(), &a.model.inputs(&a.data.data))?;
    let run = GazeRun {
        train: a.data.source(&a.split),
        eval: eval_split(&a.eval_split).map(|split| a.data.source(&split)),
        base: a.model.model.clone(),
        settings: GazeSettings {
            lr_vlm: a.lr_vlm,
            lr_adapter: a.lr_adapter,
            weight_decay: a.weight_decay,
            robust_ce: a.robust_ce.robust_ce,
            ..GazeSettings::default()
        },
        description: ModelDescription {
            padt: PadtConfig {
                rank: a.rank,
                variant: match a.reference {
                    ReferenceArg::Prototype => Variant::FocusDrive,
                    ReferenceArg::LearnedId => Variant::LearnedId,
                },
                learned_id_rows: a.table_size,
                ..PadtConfig::default()
            },
            gaze_adapter: Some(GazeAdapterConfig {
                channels: a.adapter_channels,
                ..GazeAdapterConfig::default()
            }),
            frame: Some(frame),
            ..ModelDescription::default()
        },
    };
    // `gaze_run` checks the settings and the heads first; the heads are checked here too to say
    // a refusal with its flag.
    run.description
        .validate(Path::new("the model's heads"))
        .map_err(description_flag)?;
    let summary = gaze_run(
        &run,
        &prepared.setup,
        prepared.comm.as_ref(),
        prepared.observer("gaze"),
    )
    .map_err(|e| setting_error(e, &PAIR_FLAGS))
    .with_context(|| prepared.context())?;
    if !prepared.lead() {
        return Ok(summary); // rank 0 reports and draws
    }
    report_summary(&summary);
    if let Some(e) = &summary.eval {
        print!("{}", render_table(&e.report.rows));
    }
    Ok(summary)
}

/// Loads a trained gaze model (one with a gaze adapter) for inference.
fn load_trained(dir: &Path, device: &DeviceArgs) -> Result<FocusDriveModel> {
    check_trained(dir)?;
    FocusDriveModel::load_frozen(dir, &device.device()?)
        .with_context(|| format!("loading {}", dir.display()))
}

/// Refuses, from its description alone, a model directory that is not a trained gaze model.
fn check_trained(dir: &Path) -> Result<()> {
    match ModelDescription::read(dir)? {
        Some(d) if d.gaze_adapter.is_some() => {}
        Some(_) => bail!(
            "{}: a FocusDrive model without a gaze adapter (train one with `focusdrive gaze train`)",
            dir.display()
        ),
        None => bail!(
            "{}: no {DESCRIPTION_FILE} — not a trained gaze model (train one with `focusdrive gaze train`)",
            dir.display()
        ),
    }
    Ok(())
}

/// The size `(W_g, H_g)` of the model's gaze maps.
pub(crate) fn gaze_size(model: &FocusDriveModel) -> (usize, usize) {
    let [h, w] = model
        .description
        .gaze_adapter
        .as_ref()
        .map_or([256, 256], |g| g.out_size);
    (w, h)
}

fn predict(a: PredictArgs) -> Result<()> {
    check_image_output(&a.out, "--out")?;
    if let Some(path) = &a.overlay {
        check_image_output(path, "--overlay")?;
    }
    check_not_input(
        &[
            ("--out", Some(a.out.as_path())),
            ("--overlay", a.overlay.as_deref()),
        ],
        &[
            ("--image", a.image.as_path()),
            ("--model", a.model.as_path()),
        ],
    )?;
    if let Some(n) = a.explain {
        check_max_new_tokens(n, "--explain")?;
    }
    let img = read_model_image(&a.image).context("--image")?;
    let model = load_trained(&a.model, &a.device)?;
    let map = gaze_predict(&model, &img, &a.scene)?;
    let size = gaze_size(&model);
    write_image(&a.out, &gaze_levels(&map, size).into())?;
    println!("wrote {}", a.out.display());
    if let Some(path) = &a.overlay {
        write_image(
            path,
            &gaze_overlay(&img, &map, size, a.overlay_scale.into()).into(),
        )?;
        println!("wrote {}", path.display());
    }
    if let Some(n) = a.explain {
        println!("{}", gaze_explain(&model, &img, &a.scene, n)?);
    }
    Ok(())
}

/// The rows of a report as a JSON object.
pub(crate) fn rows_json(rows: &[(String, MeanReport)]) -> serde_json::Value {
    rows.iter()
        .map(|(n, r)| (n.clone(), serde_json::to_value(r).expect("plain numbers")))
        .collect::<serde_json::Map<_, _>>()
        .into()
}

/// Scores the model (and, with `baseline`, the centre bias) on `frames` of `source`.
/// A model (and optionally the centre-bias baseline) scored on a split.
pub(crate) struct Scored {
    pub(crate) report: EvalReport,
    pub(crate) baseline: Option<EvalReport>,
    /// Frames the W3DA loader's rules left out (said on stderr).
    pub(crate) dropped: usize,
}

/// Scores the first `limit` frames (all when `None`) of `source`, with progress; the frames the
/// loader drops are counted and said on stderr, never silently lost.
pub(crate) fn score(
    model: &FocusDriveModel,
    source: &GazeSource,
    limit: Option<usize>,
    seed: u32,
    baseline: bool,
) -> Result<Scored> {
    let scan = scan_frames(source)?;
    if let Some(note) = scan.dropped_note() {
        eprintln!("{}: {note}", source.root.join(&source.split).display());
    }
    let mut frames = scan.frames;
    if let Some(n) = limit {
        frames.truncate(n);
    }
    let bar = Progress::new(frames.len() as u64, "frames scored");
    let (report, base) = evaluate(model, &frames, source, seed, baseline, |i| {
        bar.set_done(i as u64, "")
    })?;
    bar.finish();
    Ok(Scored {
        report,
        baseline: base,
        dropped: scan.dropped.len(),
    })
}

fn eval(a: EvalArgs) -> Result<()> {
    a.outputs.check(&[
        ("--model", a.model.as_path()),
        ("--data", a.data.data.as_path()),
    ])?;
    let model = load_trained(&a.model, &a.device)?;
    let source = a.data.source(&a.split);
    let Scored {
        report,
        baseline: base,
        dropped,
    } = score(&model, &source, a.limit.limit, a.seed.seed, a.baseline)?;
    println!("FocusDrive gaze model ({})", a.model.display());
    print!("{}", render_table(&report.rows));
    if let Some(b) = &base {
        println!("centre-bias baseline");
        print!("{}", render_table(&b.rows));
    }
    if let Some(path) = &a.outputs.json {
        let doc = json!({
            "model": rows_json(&report.rows),
            "centre_bias": base.as_ref().map(|b| rows_json(&b.rows)),
            "frames": report.frames.len(),
            "dropped_frames": dropped,
            "seed": a.seed.seed,
        });
        let text = serde_json::to_string_pretty(&doc).expect("plain JSON") + "\n";
        write_atomic(path, text.as_bytes())?;
    }
    a.outputs.write_per_map(
        report
            .frames
            .iter()
            .map(|f| (f.key.as_str(), f.group.as_str(), &f.scores)),
    )?;
    Ok(())
}
