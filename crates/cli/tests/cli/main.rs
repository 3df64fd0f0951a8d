//! The `focusdrive` binary's integration tests, one target: every command as a user runs it.

mod bad_input;
mod chat;
mod common;
mod eval_gaze;
mod gaze;
mod launch;
mod pdm;
mod plan;
mod reproduce;
mod world;
