//! Qwen3-VL on candle, written to match Hugging Face transformers numerically and to train.
//!
//! Reference: `transformers/models/qwen3_vl/modeling_qwen3_vl.py` and
//! `qwen2_vl/image_processing_qwen2_vl.py` (transformers 5.x, same math as 4.57), as
//! summarised in `../shared/spec/qwen3vl-padt.md` §1–5.
//!
//! Read bottom-up: [`config`] → [`processor`] (with [`resize`]) → [`ops`] → [`rope`] →
//! [`attention`] → [`vision`] → [`cache`] → [`text`] → [`model`] → [`sampler`] → `decode`
//! (the one decoding loop) → [`generate`]; [`checkpoint`] and [`chat`] load a checkpoint
//! directory and render the prompt.
//!
//! Dimension letters used in shape comments across the module: B batch, L positions,
//! S cached + new positions, D text width, H/K query/key-value heads, d head width,
//! N_p image patches, N merged image tokens (N_p / merge²), D_v vision width, V vocabulary rows.

pub mod attention;
pub(crate) mod cache;
pub mod chat;
pub mod checkpoint;
pub mod config;
pub(crate) mod decode;
pub(crate) mod fast;
pub mod generate;
pub(crate) mod model;
pub(crate) mod ops;
pub(crate) mod processor;
pub(crate) mod resize;
pub(crate) mod rope;
pub(crate) mod sampler;
pub(crate) mod text;
pub(crate) mod tiny;
pub(crate) mod vision;

pub use attention::AttentionOptions;
/// candle types that appear in this module's API.
pub use candle_core::{DType, Device, Tensor};
pub use chat::ChatTokenizer;
pub use checkpoint::{Checkpoint, CheckpointLoadOptions};
pub use config::{Config, GenerationConfig, PreprocessorConfig};
pub use generate::{
    generate, generate_batch, GeneratedToken, Generation, Prompt, Prompts, SamplingOptions,
    MAX_NEW_TOKENS,
};
pub use model::{EmbedOverride, ForwardInput, ForwardOutput, Qwen3Vl};
pub use processor::{GridThw, ImageProcessor, ProcessedImage};
pub use rope::MropePositions;
pub use sampler::row_seed;
pub use text::KvCache;
pub use tiny::{reinit_seeded, write_tiny_checkpoint, TinyOrigin, TinySpec, TINY_ORIGIN_FILE};
pub use vision::VisionOutput;
