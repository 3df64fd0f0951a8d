//! The gaze readout: reference scores → dense driver-gaze map, and its training loss.
//!
//! Reference: paper Sec. 3.4 (eq. gaze-readout, `Ĝ = f_φ(z)` with `z = P(I)·h_{t*}`) and
//! App. A.2.1 (eq. gaze-score-normalization, the five-layer readout, eq. gaze-loss).
//! What it is not: the score computation `z = P(I)·h` (the caller has the prototypes and the
//! hidden state), nor the gaze metrics (`focusdrive-metrics`).
//!
//! # The readout (our design; the paper's figure is missing)
//! The paper says only: normalise the N scores across patches, reshape onto the grid, decode
//! "through five convolutional layers with bilinear upsampling", the middle block repeated
//! three times. We use an input block (conv → ReLU), three middle blocks
//! (conv → ReLU → ×2 bilinear upsample) and an output block (conv to one channel), then a
//! bilinear resize to the output size. All convolutions are 3×3, stride 1, padding 1, with
//! bias. Convolving *before* each upsample keeps the three widest convolutions on the smaller
//! grids (4× fewer operations than upsample → conv); the last upsample is followed by the
//! output conv, which smooths the bilinear seams at full resolution. Bilinear resizing is
//! torch's `align_corners=False` without antialias, as matrix products ([`interp`]).
//!
//! Shapes for the paper's 1024×576 input (grid Hp × Wp = 18 × 32, N = 576), C channels
//! ([`GazeAdapterConfig::channels`], default 32), output 256 × 256; any grid works:
//!
//! | step | operation | shape |
//! |---|---|---|
//! | input | z = P(I)·h | (B, 576) |
//! | 1 | z-score across patches ([`zscore`]), reshape | (B, 1, 18, 32) |
//! | 2 | input block: conv 1→C, ReLU | (B, C, 18, 32) |
//! | 3a | middle 0: conv C→C, ReLU, ×2 up | (B, C, 36, 64) |
//! | 3b | middle 1: conv C→C, ReLU, ×2 up | (B, C, 72, 128) |
//! | 3c | middle 2: conv C→C, ReLU, ×2 up | (B, C, 144, 256) |
//! | 4 | output block: conv C→1 | (B, 1, 144, 256) |
//! | 5 | bilinear resize to `out_size`, squeeze | (B, 256, 256) logits |
//!
//! The predicted map is `Ĝ = σ(logits)` ([`sigmoid`], [`heatmap_u8`]); the loss takes the
//! logits ([`gaze_loss`]).
//!
//! # Example
//! ```
//! use candle_core::{DType, Device, Tensor};
//! use candle_nn::{VarBuilder, VarMap};
//! use focusdrive_model::gaze::{gaze_loss, GazeAdapter, GazeAdapterConfig, KL_WEIGHT};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let varmap = VarMap::new();
//! let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
//! let cfg = GazeAdapterConfig { channels: 8, out_size: [64, 64] };
//! let adapter = GazeAdapter::new(&cfg, vb.pp("gaze_adapter"))?;
//! let z = Tensor::randn(0f32, 1.0, (2, 5 * 7), &Device::Cpu)?;
//! let logits = adapter.forward(&z, (5, 7))?; // (2, 64, 64)
//! let target = Tensor::rand(0f32, 1.0, (2, 64, 64), &Device::Cpu)?;
//! let loss = gaze_loss(&logits, &target)?.total(KL_WEIGHT)?;
//! let grads = loss.backward()?;
//! # assert!(grads.get(&varmap.all_vars()[0]).is_some());
//! # Ok(()) }
//! ```

mod adapter;
mod im2col;
mod interp;
mod loss;

pub use adapter::{
    zscore, GazeAdapter, GazeAdapterConfig, MAX_ADAPTER_CHANNELS, MAX_ADAPTER_OUT_SIDE,
    MIDDLE_BLOCKS, ZSCORE_EPS,
};
pub use interp::{bilinear_matrix, resize_bilinear};
pub use loss::{gaze_loss, heatmap_u8, sigmoid, GazeLoss, KL_EPS, KL_WEIGHT};
