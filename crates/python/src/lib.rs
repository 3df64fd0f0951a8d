//! The extension module `focusdrive._focusdrive` behind the Python package `focusdrive`.
//!
//! What it is: thin PyO3 bindings (stable ABI, CPython ≥ 3.9) of the project's crates for
//! Python users — NAVSIM's PDM scorer ([`pdm`]), the W3DA gaze metrics ([`metrics`]), the
//! FocusDrive answer parser ([`format`]) and the checks of the NAVSIM exporter ([`navsim`]).
//! Inputs are converted and checked here ([`arrays`]); every number comes from the wrapped
//! crates. Long work runs with the GIL released; errors become `ValueError` / `TypeError` /
//! `OSError` with the library's message ([`errors`]).
//! What it is not: the Python-side API (`python/focusdrive/*.py` re-exports these with
//! docstrings and holds the NAVSIM converter, which reads NAVSIM's own Python objects).
//! Tests: `crates/python/tests` (pytest on the built wheel; `crates/python/run-tests.sh`).
#![deny(missing_docs)]

mod args;
mod arrays;
mod errors;
mod format;
mod metrics;
mod navsim;
mod pdm;

use pyo3::prelude::*;

/// The compiled part of the `focusdrive` package.
#[pymodule]
fn _focusdrive(m: &Bound<'_, PyModule>) -> PyResult<()> {
    pdm::register(m)?;
    metrics::register(m)?;
    format::register(m)?;
    navsim::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
