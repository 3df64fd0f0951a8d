//! One module per top-level subcommand group.

pub mod chat;
pub mod eval;
pub mod pdm;
pub mod world;
