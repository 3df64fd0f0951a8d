//! The experiment runner's tests: intervals against SciPy / NumPy, the claims' verdicts on
//! constructed results, the GRPO picture on constructed results (`pictures`), and a small
//! recipe end to end with a resume.

mod common;
mod intervals;
mod pictures;
mod runner;
mod verdicts;
