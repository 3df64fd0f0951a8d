//! One module per top-level subcommand group.

pub mod eval;
