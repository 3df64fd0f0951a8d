//! `focusdrive`: the command-line front of FocusDrive.
//!
//! The binary is glue: each subcommand module parses its arguments into a validated
//! options struct and calls the library crates. Errors travel as `anyhow::Error` with
//! context naming the file, line or field, and are mapped to an exit code in one place
//! ([`main`]): 0 success, 1 failure of the job, 2 bad usage (clap's own code).

mod commands;
mod output;

use clap::{Parser, Subcommand};
use focusdrive_model::threads::on_pool;
use std::process::ExitCode;

/// FocusDrive: a vision-language driving model that reasons through explicit visual focus.
#[derive(Debug, Parser)]
#[command(name = "focusdrive", version, about, propagate_version = true)]
struct Cli {
    /// Log filter (tracing `EnvFilter` syntax), e.g. `info` or `focusdrive_pdm=debug`.
    /// `RUST_LOG` is used when this is absent; the default is `warn`.
    #[arg(long, global = true)]
    log: Option<String>,

    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Evaluate predictions against ground truth.
    #[command(subcommand)]
    Eval(commands::eval::EvalCommand),
    /// NAVSIM PDM scorer (PDMS v1.1, EPDMS v2) and reference agents.
    #[command(subcommand)]
    Pdm(commands::pdm::PdmCommand),
    /// Chat with a Qwen3-VL checkpoint about one image.
    Chat(commands::chat::ChatArgs),
    /// The embedded synthetic driving world: generate data, show a scene.
    #[command(subcommand)]
    World(commands::world::WorldCommand),
    /// The FocusDrive gaze model: train, predict, evaluate.
    #[command(subcommand)]
    Gaze(commands::gaze::GazeCommand),
    /// The FocusDrive planner: reference warm-up, SFT, predict, evaluate on NAVSIM metrics.
    #[command(subcommand)]
    Plan(commands::plan::PlanCommand),
    /// End to end on the synthetic world, one seed: a tiny gaze model and the FocusDrive and
    /// text-CoT planners (warm-up, SFT, GRPO) trained on CPU, evaluated beside their baselines;
    /// the report with the paper's claims, tables and pictures.
    Demo(commands::demo::DemoArgs),
    /// The paper's tables as an experiment: every seed's world, gaze model and planners
    /// (Tables 1–5), means with 95 % intervals over seeds, paired differences and a verdict on
    /// each of the paper's claims.
    Reproduce(commands::demo::ReproduceArgs),
    /// Data parallel training on this machine: one process per GPU, each running `<command>`
    /// with torchrun's environment (RANK, WORLD_SIZE, LOCAL_RANK, MASTER_ADDR, MASTER_PORT).
    Launch(commands::launch::LaunchArgs),
    /// Driving-focus annotation: screening, the review web app, export and statistics.
    #[command(subcommand)]
    Annotate(commands::annotate::AnnotateCommand),
}

fn init_logging(filter: Option<&str>) {
    use tracing_subscriber::EnvFilter;
    let filter = match filter {
        Some(f) => EnvFilter::new(f),
        None => EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("warn")),
    };
    // Logs go to stderr so that stdout stays clean for tables and JSON.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

fn main() -> ExitCode {
    focusdrive_model::allocator::keep_freed_memory();
    let cli = Cli::parse();
    init_logging(cli.log.as_deref());
    // The compute commands run on a thread of rayon's pool, so that each parallel op splits its
    // work with the calling thread instead of waking the pool and sleeping until it is done
    // (`focusdrive_model::threads`). The launcher waits on child processes and keeps the main
    // thread; `annotate` puts its screening on the pool (its server waits on sockets).
    let result = match cli.command {
        Command::Eval(cmd) => on_pool(|| commands::eval::run(cmd)),
        Command::Pdm(cmd) => on_pool(|| commands::pdm::run(cmd)),
        Command::Chat(args) => on_pool(|| commands::chat::run(args)),
        Command::World(cmd) => on_pool(|| commands::world::run(cmd)),
        Command::Gaze(cmd) => on_pool(|| commands::gaze::run(cmd)),
        Command::Plan(cmd) => on_pool(|| commands::plan::run(cmd)),
        Command::Demo(args) => on_pool(|| commands::demo::run(args)),
        Command::Reproduce(args) => on_pool(|| commands::demo::reproduce(args)),
        Command::Annotate(cmd) => commands::annotate::run(cmd),
        Command::Launch(args) => commands::launch::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", message(&err));
            ExitCode::from(1)
        }
    }
}

/// An error and its causes, `: `-separated, each said once: a cause whose text the message
/// already holds (a library error that prints its source and also returns it as its cause) is
/// left out.
fn message(err: &anyhow::Error) -> String {
    let mut said = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if said.contains(&text) {
            continue;
        }
        if !said.is_empty() {
            said.push_str(": ");
        }
        said.push_str(&text);
    }
    said
}
