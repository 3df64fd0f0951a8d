//! The gaze adapter `f_φ`: reference scores `z` `(B, N)` → gaze logits `(B, H, W)`.
//!
//! What it is: the z-score normalisation of paper eq. gaze-score-normalization and the
//! five-convolution readout of paper App. A.2.1 (design and shape table in the [module
//! doc](super)). What it is not: the sigmoid or the loss ([`super::loss`]), nor the score
//! computation `z = P(I)·h` (the caller matches the hidden state against the prototypes).
//!
//! Precision: the adapter computes in f32 whatever the model's compute dtype — its parameters
//! are f32 and its input is cast to f32 first (a bf16 forward's scores arrive in bf16, and
//! leave their gradient in bf16) — so under mixed precision it is an f32 island (candle's bf16
//! conv2d does not run on CPU; the adapter is ~28 k parameters, so bf16 would save nothing).

use super::im2col::im2col3;
use super::interp::resize_bilinear;
use crate::error::{ModelError, Result};
use candle_core::{DType, Tensor, D};
use candle_nn::{Conv2dConfig, VarBuilder};
use serde::{Deserialize, Serialize};

/// The ε of the z-score denominator, `s_z + 10⁻⁶` (paper eq. gaze-score-normalization).
pub const ZSCORE_EPS: f64 = 1e-6;

/// Variance floor of [`zscore`]: far below any variance f32 scores reach in practice
/// (`√VAR_FLOOR` = 10⁻¹⁸ ≪ [`ZSCORE_EPS`]), so it only changes the constant-row case.
pub(crate) const VAR_FLOOR: f64 = 1e-36;

/// Number of middle blocks (conv → ReLU → ×2 upsample); with the input and output
/// convolutions this gives the paper's five convolutional layers.
pub const MIDDLE_BLOCKS: usize = 3;

/// The largest [`GazeAdapterConfig::channels`] a model description may ask for.
pub const MAX_ADAPTER_CHANNELS: usize = 1024;

/// The largest side of [`GazeAdapterConfig::out_size`] a model description may ask for (the
/// output map is upsampled to it: 4096 × 4096 floats are 64 MiB per map).
pub const MAX_ADAPTER_OUT_SIDE: usize = 4096;

/// Shape of the gaze adapter (`gaze_adapter` in a FocusDrive config file).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct GazeAdapterConfig {
    /// Channel width of the four hidden convolutions (the paper does not give it; 32 trains
    /// on a laptop CPU in minutes and is ~28 k parameters).
    pub channels: usize,
    /// Output map size `[H, W]`: 256×256, the resolution W3DA's ground truth is evaluated at
    /// (`../shared/spec/gaze-metrics-and-data.md` §1.2).
    pub out_size: [usize; 2],
}

impl Default for GazeAdapterConfig {
    fn default() -> Self {
        Self {
            channels: 32,
            out_size: [256, 256],
        }
    }
}

/// z-score across the last dimension: `(z − μ) / (s + 10⁻⁶)` with the unbiased (N − 1)
/// standard deviation `s` (paper eq. gaze-score-normalization, torch `z.std(-1)`), in the
/// input dtype. A constant row gives zeros.
///
/// Deviation in the degenerate case only: torch's backward of a constant row is NaN (0/0 in
/// the derivative of `s` at 0), which is what a fresh PaDT projector (zero LayerNorm, so
/// P ≡ 0 and z ≡ 0) produces at the first step. Here the variance is clamped to
/// [`VAR_FLOOR`] before the square root, so the `s` branch has gradient 0 there (its limit:
/// `(z − μ)·∂s/∂z` → 0) and training starts; for every row with variance ≥ `VAR_FLOOR` the
/// forward and backward are torch's.
///
/// Errors when the last dimension is shorter than 2 (the unbiased std needs two samples).
pub fn zscore(z: &Tensor) -> Result<Tensor> {
    let n = z.dim(D::Minus1)?;
    if n < 2 {
        return Err(ModelError::TensorShape {
            what: "gaze zscore: z",
            shape: z.dims().to_vec(),
            expected: "at least 2 scores in the last dimension (the unbiased standard deviation \
                       needs at least 2)",
        });
    }
    let centred = z.broadcast_sub(&z.mean_keepdim(D::Minus1)?)?;
    let var = (centred.sqr()?.sum_keepdim(D::Minus1)? / (n - 1) as f64)?;
    let std = var.maximum(VAR_FLOOR)?.sqrt()?;
    Ok(centred.broadcast_div(&(std + ZSCORE_EPS)?)?)
}

/// A 3×3 convolution, stride 1, zero padding 1, with bias — `nn.Conv2d(c_in, c_out, 3,
/// padding=1)` — computed as im2col ([`im2col3`]) times the weight matrix, so that its
/// backward is two matrix products and a col2im instead of candle's direct convolution
/// kernels.
#[derive(Debug, Clone)]
struct Conv3x3 {
    /// `(C_out, C_in·9)`, the `(C_out, C_in, 3, 3)` weight in its row-major order.
    weight: Tensor,
    /// `(1, C_out, 1)`.
    bias: Tensor,
}

impl Conv3x3 {
    /// `weight` `(C_out, C_in, 3, 3)` and `bias` `(C_out)`, initialised as candle's `conv2d`.
    fn new(c_in: usize, c_out: usize, vb: VarBuilder) -> Result<Self> {
        let conv = candle_nn::conv2d(
            c_in,
            c_out,
            3,
            Conv2dConfig {
                padding: 1,
                ..Default::default()
            },
            vb,
        )?;
        let bias = conv
            .bias()
            .ok_or(ModelError::NoBias {
                layer: "gaze adapter conv",
            })?
            .reshape((1, c_out, 1))?;
        Ok(Self {
            weight: conv.weight().reshape((c_out, c_in * 9))?,
            bias,
        })
    }

    /// `(B, C_in, H, W)` → `(B, C_out, H, W)`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (b, _, h, w) = x.dims4()?;
        let o = self.weight.dim(0)?;
        // 1. The nine shifted views of the zero-padded input: (B, C_in·9, H·W), column
        //    c·9 + 3·dy + dx as the weight's.
        let cols = im2col3(x)?;
        // 2. (C_out, C_in·9) · (B, C_in·9, H·W) + bias → (B, C_out, H, W)
        let y = self
            .weight
            .broadcast_matmul(&cols)?
            .broadcast_add(&self.bias)?;
        Ok(y.reshape((b, o, h, w))?)
    }
}

/// The gaze adapter: z-score, reshape to the patch grid, five 3×3 convolutions with ReLU and
/// bilinear ×2 upsampling, bilinear resize to [`GazeAdapterConfig::out_size`].
///
/// Weight names under the builder (as the PyTorch module of `tools/golden/gaze_adapter.py`):
/// `input.{weight,bias}`, `middle.{0,1,2}.{weight,bias}`, `output.{weight,bias}`.
#[derive(Debug, Clone)]
pub struct GazeAdapter {
    input: Conv3x3,
    middle: Vec<Conv3x3>,
    output: Conv3x3,
    out_size: (usize, usize),
}

impl GazeAdapter {
    /// Parameters under `vb` (the integrator roots it at `gaze_adapter`), always f32 (module
    /// doc). Errors on a zero channel count or output size.
    pub fn new(cfg: &GazeAdapterConfig, vb: VarBuilder) -> Result<Self> {
        let [h, w] = cfg.out_size;
        if cfg.channels == 0 || h == 0 || w == 0 {
            return Err(ModelError::GazeAdapterSize {
                channels: cfg.channels,
                out_size: cfg.out_size,
            });
        }
        let vb = vb.set_dtype(DType::F32);
        let c = cfg.channels;
        let input = Conv3x3::new(1, c, vb.pp("input"))?;
        let middle = (0..MIDDLE_BLOCKS)
            .map(|i| Conv3x3::new(c, c, vb.pp("middle").pp(i)))
            .collect::<Result<Vec<_>>>()?;
        let output = Conv3x3::new(c, 1, vb.pp("output"))?;
        Ok(Self {
            input,
            middle,
            output,
            out_size: (h, w),
        })
    }

    /// z `(B, N)` raw reference scores (any float dtype; cast to f32), grid `(Hp, Wp)`
    /// with `Hp·Wp = N` in row-major cell order → logits `(B, H, W)` (pre-sigmoid).
    pub fn forward(&self, z: &Tensor, grid: (usize, usize)) -> Result<Tensor> {
        let (hp, wp) = grid;
        let (b, n) = match z.dims() {
            &[b, n] => (b, n),
            dims => {
                return Err(ModelError::TensorShape {
                    what: "gaze adapter: z",
                    shape: dims.to_vec(),
                    expected: "(B, N) reference scores",
                })
            }
        };
        if hp * wp != n || hp == 0 || wp == 0 {
            return Err(ModelError::GazeGrid {
                scores: n,
                grid: (hp, wp),
            });
        }
        // 1. z̃ = zscore(z), on the grid: (B, 1, Hp, Wp)
        let x = zscore(&z.to_dtype(DType::F32)?)?.reshape((b, 1, hp, wp))?;
        // 2. input block: (B, C, Hp, Wp)
        let mut x = self.input.forward(&x)?.relu()?;
        // 3. middle blocks: (B, C, 2^k·Hp, 2^k·Wp) after block k
        for conv in &self.middle {
            let y = conv.forward(&x)?.relu()?;
            let (_, _, h, w) = y.dims4()?;
            x = resize_bilinear(&y, (2 * h, 2 * w))?;
        }
        // 4. output block: (B, 1, 8·Hp, 8·Wp)
        let x = self.output.forward(&x)?;
        // 5. resize to the output size: (B, H, W)
        Ok(resize_bilinear(&x, self.out_size)?.squeeze(1)?)
    }
}
