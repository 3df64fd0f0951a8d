//! Integration tests of focusdrive-train: golden AdamW, gradients, checkpoints and resume, the
//! gaze task, padded micro-batches, data parallel training over the TCP group, the planning
//! tasks and their losses against PyTorch, bf16 compute over f32 weights (`mixed_precision`), a step
//! whose items are all skipped (`skipped`), the displacement diagnostic (`displacement`), a resume on changed data naming the file
//! (`resume`).

mod batches;
mod checkpoint;
mod common;
mod displacement;
mod dist;
mod gaze;
mod golden;
mod grads;
mod grpo;
mod mixed_precision;
mod non_finite;
mod plan;
mod plan_losses;
mod resume;
mod skipped;
mod world;
