//! The experiment runner's tests: intervals against SciPy / NumPy, the claims' verdicts on
//! constructed results, and a small recipe end to end with a resume.

mod common;
mod intervals;
mod runner;
mod verdicts;
