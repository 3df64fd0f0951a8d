//! `focusdrive annotate …`: driving-focus annotation (screening, review app, export).
//!
//! * `annotate screen --data ROOT --split navtrain --db ANN.sqlite [--model RUN/model]` proposes
//!   candidates (risk and traffic-control sources, and with `--model` the planner's own focus
//!   span) into the database; running it again changes nothing;
//! * `annotate user add|list|rotate|disable|admin --db ANN.sqlite` manages annotator accounts
//!   (a new token is printed once; an admin reads every pass, blind double review aside);
//! * `annotate serve --db ANN.sqlite --data ROOT [--addr 127.0.0.1:7878]` runs the review app;
//! * `annotate export --db ANN.sqlite --data ROOT --split navtrain --out ROOT2` writes the
//!   split with the accepted focus labels and the statistics;
//! * `annotate stats --db ANN.sqlite [--split navtrain]` prints the statistics.

use super::args::{AnnotateSplitArgs, DbArgs, DecodeArgs, PlanDataArgs};
use crate::output::{check_not_input, write_atomic};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use focusdrive_annotate::screen::{
    screen_split, Candidate, CandidateSource, RiskSource, ScreenInput, Source, TrafficControlSource,
};
use focusdrive_annotate::server::{self, ServerConfig};
use focusdrive_annotate::stats::Statistics;
use focusdrive_annotate::store::Store;
use focusdrive_annotate::AnnotateError;
use focusdrive_annotate::ScreenConfig;
use focusdrive_data::read_split;
use focusdrive_data::sample::FocusCategory;
use focusdrive_model::qwen3vl::{DType, Device};
use focusdrive_model::FocusDriveModel;
use focusdrive_train::frame::read_rgb;
use focusdrive_train::plan::{predict_image, DecodeSettings};
use std::path::PathBuf;

/// Annotation subcommands.
#[derive(Debug, Subcommand)]
pub enum AnnotateCommand {
    /// Screen a split for candidate scenes and objects.
    Screen(ScreenArgs),
    /// Manage annotator accounts.
    #[command(subcommand)]
    User(UserCommand),
    /// Run the review web app.
    Serve(ServeArgs),
    /// Write the split with the accepted focus labels, and the statistics.
    Export(ExportArgs),
    /// Print the statistics of a split.
    Stats(StatsArgs),
}

/// Arguments of `annotate screen`.
#[derive(Debug, Args)]
pub struct ScreenArgs {
    #[command(flatten)]
    data: PlanDataArgs,
    #[command(flatten)]
    split: AnnotateSplitArgs,
    #[command(flatten)]
    db: DbArgs,
    /// Screening thresholds as JSON (fields of the library's `ScreenConfig`; missing ones
    /// keep their defaults).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Queue every n-th scene for a second, blind review (overrides the config).
    #[arg(long)]
    double_review_every: Option<u32>,
    /// A trained planner (`plan sft`'s `RUN/model`) whose greedy focus span is one more
    /// candidate source (the paper used an external VLM; we use our own, offline).
    #[arg(long)]
    model: Option<PathBuf>,
    #[command(flatten)]
    decode: DecodeArgs,
}

/// The planner's own focus span as a candidate: its reference cell (the cell's centre as the
/// location) and its description, with a category suggested from the description's words.
struct ModelSource {
    model: FocusDriveModel,
    decode: DecodeSettings,
}

/// The category a description's words suggest (`Other` when none matches).
fn suggested_category(description: &str) -> FocusCategory {
    let d = description.to_lowercase();
    let has = |words: &[&str]| words.iter().any(|w| d.contains(w));
    if has(&["traffic light", "signal"]) {
        FocusCategory::TrafficLight
    } else if has(&["stop sign"]) {
        FocusCategory::StopSign
    } else if has(&["pedestrian", "person", "child", "walker"]) {
        FocusCategory::Pedestrian
    } else if has(&["bicycle", "cyclist", "bike"]) {
        FocusCategory::Bicycle
    } else if has(&["car", "truck", "bus", "van", "vehicle", "suv"]) {
        FocusCategory::Vehicle
    } else {
        FocusCategory::Other
    }
}

impl CandidateSource for ModelSource {
    fn source(&self) -> Source {
        Source::Model
    }

    fn propose(&self, input: &ScreenInput) -> std::result::Result<Vec<Candidate>, AnnotateError> {
        let fail = |problem: String| AnnotateError::Source {
            source_name: Source::Model.name(),
            token: input.sample.token.clone(),
            problem,
        };
        let img = read_rgb(input.image_path).map_err(|e| fail(e.to_string()))?;
        let (p, grid) = predict_image(&self.model, input.sample, img, self.decode)
            .map_err(|e| fail(e.to_string()))?;
        let (Some(cell), Some(focus)) = (
            p.focus_cell,
            p.parsed.as_ref().and_then(|c| c.focus.as_ref()),
        ) else {
            return Ok(Vec::new());
        };
        let (x, y) = grid
            .cell_centre_normalised(cell)
            .map_err(|e| fail(e.to_string()))?;
        Ok(vec![Candidate {
            source: Source::Model,
            object_key: format!("cell:{cell}"),
            rule: "focus_span".into(),
            category: suggested_category(&focus.description),
            description: focus.description.clone(),
            relative_position: "named by the model".into(),
            image_box: None,
            location: Some([x, y]),
            cell: None,
            score: 0.5,
            ttc_s: None,
            safety_field: None,
            pet_s: None,
        }])
    }
}

/// Account subcommands.
#[derive(Debug, Subcommand)]
pub enum UserCommand {
    /// Create an account and print its token (shown once).
    Add(UserArgs),
    /// List the accounts.
    List(DbArgs),
    /// Replace an account's token (the old one and its sessions stop working).
    Rotate(UserArgs),
    /// Disable an account (or enable it again).
    Disable(DisableArgs),
    /// Make an account an admin, who reads every pass of every item (or revoke it).
    Admin(AdminArgs),
}

/// An account of a database.
#[derive(Debug, Args)]
pub struct UserArgs {
    #[command(flatten)]
    db: DbArgs,
    /// Annotator name.
    #[arg(long)]
    name: String,
}

/// Arguments of `annotate user disable`.
#[derive(Debug, Args)]
pub struct DisableArgs {
    #[command(flatten)]
    user: UserArgs,
    /// Enable the account again instead.
    #[arg(long)]
    enable: bool,
}

/// Arguments of `annotate user admin`.
#[derive(Debug, Args)]
pub struct AdminArgs {
    #[command(flatten)]
    user: UserArgs,
    /// Make it an annotator again instead.
    #[arg(long)]
    revoke: bool,
}

/// Arguments of `annotate serve`.
#[derive(Debug, Args)]
pub struct ServeArgs {
    #[command(flatten)]
    db: DbArgs,
    #[command(flatten)]
    data: PlanDataArgs,
    /// Address to bind; the default keeps the app on this machine.
    #[arg(long)]
    addr: Option<String>,
    /// Most reviewed foci per item, in order (the first is the focus, the others the samples'
    /// `extra_foci`); the library's default is 2.
    #[arg(long)]
    max_foci: Option<usize>,
}

/// Arguments of `annotate export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    #[command(flatten)]
    db: DbArgs,
    #[command(flatten)]
    data: PlanDataArgs,
    #[command(flatten)]
    split: AnnotateSplitArgs,
    /// Output data root (the split is written to OUT/<split>).
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing OUT/<split>.
    #[arg(long)]
    overwrite: bool,
}

/// Arguments of `annotate stats`.
#[derive(Debug, Args)]
pub struct StatsArgs {
    #[command(flatten)]
    db: DbArgs,
    #[command(flatten)]
    split: AnnotateSplitArgs,
    /// Also write the statistics as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Also write the bar chart as PNG (a path ending in `.png`).
    #[arg(long)]
    png: Option<PathBuf>,
}

/// Runs an annotation subcommand.
pub fn run(cmd: AnnotateCommand) -> Result<()> {
    match cmd {
        AnnotateCommand::Screen(a) => focusdrive_model::threads::on_pool(|| screen(a)),
        AnnotateCommand::User(u) => user(u),
        AnnotateCommand::Serve(a) => serve(a),
        AnnotateCommand::Export(a) => export(a),
        AnnotateCommand::Stats(a) => stats(a),
    }
}

fn screen(a: ScreenArgs) -> Result<()> {
    let mut config = match &a.config {
        Some(path) => ScreenConfig::from_json_file(path)?,
        None => ScreenConfig::default(),
    };
    if let Some(n) = a.double_review_every {
        config.double_review_every = n;
    }
    let decode = a.decode.settings()?;
    let (db, split_name) = (&a.db.db, &a.split.split);
    let mut inputs = vec![("--data", a.data.data.as_path())];
    inputs.extend(a.model.as_deref().map(|m| ("--model", m)));
    inputs.extend(a.config.as_deref().map(|c| ("--config", c)));
    check_not_input(&[("--db", Some(db.as_path()))], &inputs)?;
    let dir = a.data.data.join(split_name);
    let split = read_split(&dir).with_context(|| format!("reading split {}", dir.display()))?;
    let model = a
        .model
        .as_deref()
        .map(|dir| super::plan::load_planner(dir, &Device::Cpu, DType::F32))
        .transpose()?
        .map(|model| ModelSource { model, decode });
    let mut sources: Vec<&dyn CandidateSource> = vec![&RiskSource, &TrafficControlSource];
    if let Some(m) = &model {
        sources.push(m);
    }
    // A refusal leaves no database behind that this run created.
    let created = !db.exists();
    let report = Store::open_or_create(db)
        .and_then(|mut store| screen_split(&mut store, &split, split_name, &sources, &config));
    let report = match report {
        Ok(report) => report,
        Err(e) => {
            if created {
                for suffix in ["", "-wal", "-shm"] {
                    let mut path = db.clone().into_os_string();
                    path.push(suffix);
                    let _ = std::fs::remove_file(path);
                }
            }
            return Err(e.into());
        }
    };
    let by_source: Vec<String> = report
        .by_source
        .iter()
        .map(|(s, n)| format!("{n} {s}"))
        .collect();
    println!(
        "{}: {} samples screened, {} with candidates ({}); {} new, {} changed, {} retired candidates, {} review items created",
        report.split,
        report.samples,
        report.with_candidates,
        by_source.join(", "),
        report.counts.candidates_new,
        report.counts.candidates_changed,
        report.counts.candidates_deactivated,
        report.counts.items_created
    );
    Ok(())
}

fn user(cmd: UserCommand) -> Result<()> {
    match cmd {
        UserCommand::Add(u) => {
            let (annotator, token) = Store::open_existing(&u.db.db)?.add_annotator(&u.name)?;
            println!(
                "annotator `{}` created; access token (shown once):",
                annotator.name
            );
            println!("{token}");
        }
        UserCommand::List(d) => {
            for a in Store::open_existing(&d.db)?.annotators()? {
                let state = if a.disabled { "disabled" } else { "active" };
                let role = if a.admin { "admin" } else { "annotator" };
                println!("{}\t{state}\t{role}\tcreated {}", a.name, a.created_at);
            }
        }
        UserCommand::Admin(d) => {
            let a = Store::open_existing(&d.user.db.db)?.set_admin(&d.user.name, !d.revoke)?;
            println!(
                "annotator `{}` is {}",
                a.name,
                if a.admin { "an admin" } else { "not an admin" }
            );
        }
        UserCommand::Rotate(u) => {
            let token = Store::open_existing(&u.db.db)?.rotate_token(&u.name)?;
            println!("new access token of `{}` (shown once):", u.name);
            println!("{token}");
        }
        UserCommand::Disable(d) => {
            let a = Store::open_existing(&d.user.db.db)?.set_disabled(&d.user.name, !d.enable)?;
            println!(
                "annotator `{}` is {}",
                a.name,
                if a.disabled { "disabled" } else { "active" }
            );
        }
    }
    Ok(())
}

fn serve(a: ServeArgs) -> Result<()> {
    let mut config = ServerConfig::default();
    if let Some(addr) = a.addr {
        config.addr = addr;
    }
    if let Some(k) = a.max_foci {
        config.max_foci = k;
    }
    let running = server::start(config, &a.db.db, &a.data.data)?;
    println!("review app on http://{} (Ctrl-C stops)", running.addr());
    running.run_until_interrupted()?;
    Ok(())
}

fn export(a: ExportArgs) -> Result<()> {
    check_not_input(
        &[("--out", Some(a.out.as_path()))],
        &[
            ("--db", a.db.db.as_path()),
            ("--data", a.data.data.as_path()),
        ],
    )?;
    let store = Store::open_existing(&a.db.db)?;
    let report = focusdrive_annotate::export::export(
        &store,
        &a.data.data,
        &a.split.split,
        &a.out,
        a.overwrite,
    )?;
    print!("{}", report.stats.to_text());
    println!(
        "wrote {}: {} samples, {} with a focus label",
        report.out_dir.display(),
        report.samples,
        report.labelled
    );
    Ok(())
}

fn stats(a: StatsArgs) -> Result<()> {
    if let Some(path) = &a.png {
        let png = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("png"));
        if !png {
            bail!(
                "--png {}: the chart is written as PNG; give a path ending in .png",
                path.display()
            );
        }
    }
    check_not_input(
        &[("--json", a.json.as_deref()), ("--png", a.png.as_deref())],
        &[("--db", a.db.db.as_path())],
    )?;
    let store = Store::open_existing(&a.db.db)?;
    let stats = Statistics::compute(&store, &a.split.split)?;
    print!("{}", stats.to_text());
    if let Some(path) = &a.json {
        write_atomic(path, serde_json::to_string_pretty(&stats)?.as_bytes())?;
    }
    if let Some(path) = &a.png {
        write_atomic(path, &focusdrive_annotate::chart::render_png(&stats))?;
    }
    Ok(())
}
