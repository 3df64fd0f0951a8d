//! Integration tests of focusdrive-train: golden AdamW, gradients, checkpoints and resume, the
//! gaze task, data parallel training over the TCP group, the planning tasks and their losses against PyTorch.

mod checkpoint;
mod common;
mod dist;
mod gaze;
mod golden;
mod grads;
mod grpo;
mod plan;
mod plan_losses;
mod world;
