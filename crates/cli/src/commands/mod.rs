//! One module per top-level subcommand group.

pub mod annotate;
mod args;
pub mod chat;
pub mod demo;
pub mod eval;
pub mod gaze;
pub mod launch;
pub mod pdm;
pub mod plan;
mod run;
pub mod world;
