//! FocusDrive's vision-language model: Qwen3-VL on candle, matching transformers and trainable.
//!
//! Reference: `../shared/spec/qwen3vl-padt.md` §1–5 (Qwen3-VL-2B-Instruct as implemented by
//! Hugging Face transformers `modeling_qwen3_vl.py` and the Qwen2-VL image processor).
//!
//! Overview ([`qwen3vl`]):
//! - [`qwen3vl::Checkpoint`] loads an HF checkpoint directory as it is (config, single or
//!   sharded safetensors in f32 or bf16, tokenizer, processor and generation configs).
//! - [`qwen3vl::ImageProcessor`] does smart_resize, the antialiased bicubic resize and the
//!   patch flattening; [`qwen3vl::ChatTokenizer`] renders the one-image chat prompt.
//! - [`qwen3vl::Qwen3Vl`] is the model: `encode_images` (vision tower, deepstack),
//!   `forward` (final hidden states for every position, image scatter, embedding overrides,
//!   MRoPE, KV cache) and `logits` (tied head). All of it is differentiable.
//! - [`qwen3vl::generate`] runs prefill and incremental decode, greedy or sampled, through
//!   an in-place [`qwen3vl::KvCache`]; [`qwen3vl::generate_batch`] decodes a group (one
//!   prompt, G rows) or a batch of prompts of different lengths in lockstep.
//! - [`qwen3vl::attention`] holds both attention paths: the full score matrix for small shapes
//!   and, for long sequences (a real frame's vision patches, a 2.8k-token prompt), a blockwise
//!   path whose forward and recompute backward keep memory bounded
//!   ([`qwen3vl::AttentionOptions`], set with `Qwen3Vl::set_attention`).
//! - [`padt`] adds PaDT visual-reference tokens (`<|VRT_n|>`): the prototype projector, the
//!   extended head, the SFT loss, mixed text ∪ reference decoding (single, grouped, batched)
//!   and teacher-forced log-probabilities of completions ([`padt::FocusModel`]).
//!
//! The one model type of every task ([`model`]): [`FocusDriveModel`] = Qwen3-VL + references
//! (+ gaze adapter) with its [`model::Codec`], loaded trainable or frozen, exported and described;
//! it computes in f32 or, over its f32 parameters, in bf16
//! ([`FocusDriveModel::with_compute_dtype`]: mixed precision with f32 master weights).
//!
//! Gaze readout ([`gaze`]): [`gaze::GazeAdapter`] decodes reference scores `z = P(I)·h` into
//! a 256×256 gaze map (paper App. A.2.1); [`gaze::gaze_loss`] is its BCE + KL loss.
//!
//! [`allocator::keep_freed_memory`] keeps glibc from returning (and re-faulting) the buffers
//! a forward pass frees; binaries call it once at start, and run their work through
//! [`threads::on_pool`], on a thread of rayon's pool, so that parallel ops share it with the caller.
//!
//! # Example
//! ```no_run
//! use focusdrive_model::qwen3vl::{generate, Checkpoint, CheckpointLoadOptions, SamplingOptions};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let ckpt = Checkpoint::load("Qwen3-VL-2B-Instruct".as_ref(), &CheckpointLoadOptions::default())?;
//! let image = image::open("front.png")?.to_rgb8();
//! let processed = ckpt.processor.process(&image)?;
//! let pixels = ckpt.processor.pixel_values(&processed.levels, ckpt.model.device())?;
//! let merge = ckpt.model.config().vision_config.spatial_merge_size;
//! let ids = ckpt.tokenizer.chat_ids("Describe the scene.", processed.grid.merged_tokens(merge))?;
//! let params = SamplingOptions::greedy(32, ckpt.tokenizer.default_stop_ids());
//! let out = generate(&ckpt.model, &ids, Some((&pixels, &[processed.grid])), &params, false, |_| Ok(()))?;
//! let ids: Vec<u32> = out.tokens.iter().map(|t| t.id).collect();
//! println!("{}", ckpt.tokenizer.decode(&ids)?);
//! # Ok(()) }
//! ```
#![deny(missing_docs)]
#![warn(unreachable_pub)]

pub mod allocator;
mod device;
mod error;
pub mod gaze;
pub mod model;
pub mod padt;
pub mod qwen3vl;
pub mod threads;

pub use device::parse_device;
pub use error::{ModelError, Result};
pub use model::FocusDriveModel;
