//! Integration tests of `focusdrive-annotate`: screening on generated worlds, the review
//! store, the HTTP API against a server on a random loopback port, export (multi-focus
//! reviews included), statistics
//! (golden agreement cases from scikit-learn, snapshot of the table) and a real browser.
//! The fault test (SIGKILL during writes) is its own target, `tests/fault.rs`.

#[path = "../common/mod.rs"]
mod common;

mod api;
mod browser;
mod export;
mod hardening;
mod multi_focus;
mod review;
mod screening;
mod stats;
