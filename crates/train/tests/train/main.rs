//! Integration tests of focusdrive-train: golden AdamW, gradients, checkpoints and resume, the
//! gaze task, padded micro-batches, data parallel training over the TCP group, the planning
//! tasks and their losses against PyTorch, bf16 compute over f32 weights (`mixed_precision`), a step
//! whose items are all skipped (`skipped`), the displacement diagnostic (`displacement`), how a
//! step combines its items' logged values (`metrics_pooling`), a GRPO log's curves (`curves`), a
//! resume on changed data naming the file (`resume`).

mod batches;
mod checkpoint;
mod common;
mod curves;
mod displacement;
mod dist;
mod gaze;
mod golden;
mod grads;
mod grpo;
mod metrics_pooling;
mod mixed_precision;
mod non_finite;
mod plan;
mod plan_losses;
mod resume;
mod skipped;
mod world;
