//! Integration tests of focusdrive-pdm: golden cases from the upstream scorers (`golden`), the spec's
//! cases (`spec_cases`) and properties of the geometry and filters (`properties`).

mod golden;
mod properties;
mod spec_cases;
