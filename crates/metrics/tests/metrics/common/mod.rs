//! Where the golden cases live: the committed subset under `tests/fixtures/gaze`, and
//! the full set in `../shared/golden/gaze` when this checkout has it.

use std::path::PathBuf;

/// The committed subset, always present.
pub fn fixture_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/gaze")
}

/// The full golden folder, or `None` (with a message saying the test is skipped).
pub fn shared_golden_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/golden/gaze");
    if dir.join("cases.json").is_file() {
        Some(dir)
    } else {
        eprintln!(
            "skipping: ../shared/golden/gaze is absent in this checkout; only the committed subset was checked"
        );
        None
    }
}
