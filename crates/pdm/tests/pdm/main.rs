//! Integration tests of focusdrive-pdm: golden cases from the upstream scorers (`golden`), the spec's
//! cases (`spec_cases`), trajectories at 10, 4 and 2 Hz against upstream (`sampling`) and properties of
//! the geometry and filters (`properties`).

mod golden;
mod properties;
mod sampling;
mod spec_cases;
