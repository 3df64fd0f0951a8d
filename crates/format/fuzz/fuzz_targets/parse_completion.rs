//! Fuzz target: the completion parsers must never panic, and a successful planning parse
//! always yields 8 waypoints. Run with `cargo +nightly fuzz run parse_completion` from
//! `crates/format`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(p) = focusdrive_format::parse_planning(&text) {
        assert_eq!(p.waypoints.len(), focusdrive_format::NUM_WAYPOINTS);
    }
    let _ = focusdrive_format::parse_warmup(&text);
    let _ = focusdrive_format::parse_focus(&text);
});
