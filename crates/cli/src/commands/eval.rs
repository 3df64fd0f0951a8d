//! `focusdrive eval …`: evaluation commands.

pub(crate) mod gaze;

use anyhow::Result;
use clap::Subcommand;

/// Evaluation subcommands.
#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// Gaze-map metrics (KLdiv, CC, SIM, AUC-J, AUC-B, NSS) as the W3DA benchmark
    /// computes them, per scenario group.
    Gaze(gaze::GazeArgs),
}

/// Runs an evaluation subcommand.
pub fn run(cmd: EvalCommand) -> Result<()> {
    match cmd {
        EvalCommand::Gaze(args) => gaze::run(args),
    }
}
