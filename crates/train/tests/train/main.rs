//! Integration tests of focusdrive-train: golden AdamW, gradients, checkpoints and resume.

mod checkpoint;
mod common;
mod golden;
mod grads;
