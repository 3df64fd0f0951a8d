//! Fuzz target: the completion parsers must never panic, a successful planning parse
//! always yields 8 waypoints, and its focus spans (the first, then the multi-focus extras)
//! are exactly those `parse_foci` reads before the answer. Run with `cargo +nightly fuzz run parse_completion` from
//! `crates/format`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(p) = focusdrive_format::parse_planning(&text) {
        assert_eq!(p.waypoints.len(), focusdrive_format::NUM_WAYPOINTS);
        let reasoning = text.split("<answer>").next().unwrap_or(&text);
        let foci = focusdrive_format::parse_foci(reasoning);
        assert_eq!(p.focus_count(), foci.len());
        assert_eq!(p.focus.as_ref(), foci.first());
        assert_eq!(p.extra_foci.as_slice(), foci.get(1..).unwrap_or_default());
    }
    let _ = focusdrive_format::parse_warmup(&text);
    let foci = focusdrive_format::parse_foci(&text);
    assert_eq!(focusdrive_format::parse_focus(&text), foci.into_iter().next());
});
