//! Intentionally empty: this crate exists for its `Cargo.toml`, which asks for one feature set of
//! a few shared dependencies so that the CLI, the model's benchmarks and the training examples
//! share their compiled dependencies (see the manifest's comment).
