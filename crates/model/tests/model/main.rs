//! Integration tests of focusdrive-model, one module per part: the Qwen3-VL port against transformers
//! (`qwen3vl`), the memory-bounded attention against the full path (`attention`), PaDT references
//! (`padt`), padded batches and batched decoding (`batch`), the gaze adapter (`gaze`), bf16 compute
//! over f32 weights (`mixed_precision`), the tiny checkpoint writer (`tiny`) and the patched
//! candle-core of `patches/candle-core` (`candle_patch`); `common` and `compare` are shared.

mod attention;
mod batch;
mod candle_patch;
mod common;
mod compare;
mod gaze;
mod mixed_precision;
mod padt;
mod qwen3vl;
mod tiny;
