//! [`GazeMap`]: a dense single-channel attention map, row-major float32.
//!
//! Values are what the reference feeds its metrics: image levels scaled to [0, 1]
//! (level / 255 or level / 65535, divided in float32). Nothing here normalises or
//! blurs; the metrics do their own normalisation, exactly as the reference does.

use crate::MetricError;

/// A gaze (saliency) map: `height × width` float32 values, row-major (`y · width + x`).
#[derive(Debug, Clone, PartialEq)]
pub struct GazeMap {
    width: usize,
    height: usize,
    values: Vec<f32>,
}

impl GazeMap {
    /// Wraps `values` (row-major, `height · width` of them).
    pub fn new(width: usize, height: usize, values: Vec<f32>) -> Result<Self, MetricError> {
        if width == 0 || height == 0 || values.len() != width * height {
            return Err(MetricError::BadShape {
                width,
                height,
                len: values.len(),
            });
        }
        Ok(Self {
            width,
            height,
            values,
        })
    }

    /// Builds a map from integer image levels, scaled as the reference reads images:
    /// `level as f32 / max_level as f32` (255 for 8-bit, 65535 for 16-bit).
    pub fn from_levels<T: Copy + Into<u32>>(
        width: usize,
        height: usize,
        levels: &[T],
        max_level: u32,
    ) -> Result<Self, MetricError> {
        let scale = max_level as f32;
        let values = levels.iter().map(|&l| l.into() as f32 / scale).collect();
        Self::new(width, height, values)
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The values, row-major.
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Always false: a map has at least one pixel.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }
}
