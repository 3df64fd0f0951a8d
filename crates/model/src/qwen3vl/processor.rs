//! The Qwen3-VL image processor: smart_resize, bicubic resize, rescale + normalise, and the
//! patch flattening into `[N_p, C·T·P·P]` rows in 2×2 merge-block order (spec §2).
//!
//! What it is: a port of `Qwen2VLImageProcessor` (the torchvision backend, transformers 5.x,
//! which Qwen3-VL uses for images) for one still image: grid_t = 1 and the frame repeated
//! `temporal_patch_size` times.
//! What it is not: the video processor, nor qwen-vl-utils (which composites alpha over white
//! and clamps tiny images instead of upscaling them).
//!
//! Reproduced quirks: `round` in smart_resize is Python's half-to-even; the transformers 5.x
//! version neither rejects images smaller than the factor (the spec's older copy did) nor lets
//! the downscale branch go below one factor (`max(factor, …)`); rescale and normalise are fused
//! as `(v − mean·255) / (std·255)` in f32, as the fast processor does.

use super::config::PreprocessorConfig;
use super::resize::resize_bicubic_rgb8;
use crate::error::{ModelError, Result};
use candle_core::{Device, Tensor};

/// The patch grid of one image in patch units (not merged): `[t, h, w]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GridThw {
    /// Temporal patches (1 for an image).
    pub t: usize,
    /// Patch rows (resized height / patch size).
    pub h: usize,
    /// Patch columns (resized width / patch size).
    pub w: usize,
}

impl GridThw {
    /// Number of patch rows of `pixel_values` (`t·h·w`).
    pub fn patches(&self) -> usize {
        self.t * self.h * self.w
    }
    /// Number of merged tokens (`t·h·w / merge²`), i.e. `<|image_pad|>` copies.
    pub fn merged_tokens(&self, merge: usize) -> usize {
        self.patches() / (merge * merge)
    }
}

/// `smart_resize` (factor = patch·merge): the resized `(height, width)` in pixels,
/// computed by [`focusdrive_format::grid::smart_resize`].
pub(crate) fn smart_resize(
    height: usize,
    width: usize,
    factor: usize,
    min_pixels: u64,
    max_pixels: u64,
) -> Result<(usize, usize)> {
    let as_u32 = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
    focusdrive_format::grid::smart_resize(
        as_u32(height),
        as_u32(width),
        as_u32(factor),
        min_pixels,
        max_pixels,
    )
    .map(|(h, w)| (h as usize, w as usize))
    .map_err(|e| ModelError::Image {
        context: format!("{width}×{height}"),
        message: e.to_string(),
    })
}

/// One processed image.
#[derive(Debug, Clone)]
pub struct ProcessedImage {
    /// Resized 8-bit levels in `pixel_values` layout: `N_p` rows of `C·T·P·P` values.
    pub levels: Vec<u8>,
    /// The patch grid.
    pub grid: GridThw,
    /// Resized `(width, height)` in pixels.
    pub resized: (usize, usize),
}

/// The image processor of one checkpoint.
#[derive(Debug, Clone)]
pub struct ImageProcessor {
    cfg: PreprocessorConfig,
}

impl ImageProcessor {
    /// Wraps a validated processor config.
    pub fn new(cfg: PreprocessorConfig) -> Self {
        Self { cfg }
    }

    /// Columns of one `pixel_values` row: `3·T·P·P` (1536 for Qwen3-VL).
    pub(crate) fn row_len(&self) -> usize {
        3 * self.cfg.temporal_patch_size * self.cfg.patch_size * self.cfg.patch_size
    }

    /// Resizes and flattens an RGB image (alpha already dropped, as PIL `convert("RGB")`).
    pub fn process(&self, image: &image::RgbImage) -> Result<ProcessedImage> {
        let (w, h) = (image.width() as usize, image.height() as usize);
        let (p, m, tp) = (
            self.cfg.patch_size,
            self.cfg.merge_size,
            self.cfg.temporal_patch_size,
        );
        let factor = p * m;
        let (rh, rw) = if self.cfg.do_resize {
            smart_resize(
                h,
                w,
                factor,
                self.cfg.size.shortest_edge,
                self.cfg.size.longest_edge,
            )?
        } else if h % factor == 0 && w % factor == 0 {
            (h, w)
        } else {
            return Err(ModelError::Image {
                context: format!("{w}×{h}"),
                message: format!("do_resize is false but the size is not a multiple of {factor}"),
            });
        };
        let rgb = resize_bicubic_rgb8(image.as_raw(), w, h, rw, rh);
        let (gh, gw) = (rh / p, rw / p);
        let row_len = self.row_len();
        let mut levels = vec![0u8; gh * gw * row_len];
        // Row n = ((bh·(gw/m) + bw)·m + ih)·m + iw ; column ((c·T + tt)·P + py)·P + px.
        let mut n = 0usize;
        for bh in 0..gh / m {
            for bw in 0..gw / m {
                for ih in 0..m {
                    for iw in 0..m {
                        let row = &mut levels[n * row_len..(n + 1) * row_len];
                        let (y0, x0) = ((bh * m + ih) * p, (bw * m + iw) * p);
                        for c in 0..3 {
                            for tt in 0..tp {
                                for py in 0..p {
                                    let base = ((c * tp + tt) * p + py) * p;
                                    let src = ((y0 + py) * rw + x0) * 3 + c;
                                    for px in 0..p {
                                        row[base + px] = rgb[src + px * 3];
                                    }
                                }
                            }
                        }
                        n += 1;
                    }
                }
            }
        }
        Ok(ProcessedImage {
            levels,
            grid: GridThw { t: 1, h: gh, w: gw },
            resized: (rw, rh),
        })
    }

    /// `pixel_values` `(N_p, C·T·P·P)` f32 from processed levels: the fused
    /// `(v − mean·(1/rescale)) / (std·(1/rescale))` in f32.
    pub fn pixel_values(&self, levels: &[u8], device: &Device) -> Result<Tensor> {
        let row_len = self.row_len();
        if levels.len() % row_len != 0 {
            return Err(ModelError::PixelLevels {
                values: levels.len(),
                row_len,
            });
        }
        let inv = (1.0 / self.cfg.rescale_factor) as f32;
        let mean: Vec<f32> = self.cfg.image_mean.iter().map(|m| m * inv).collect();
        let std: Vec<f32> = self.cfg.image_std.iter().map(|s| s * inv).collect();
        let per_channel = row_len / 3;
        let values: Vec<f32> = levels
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                let c = (i % row_len) / per_channel;
                (f32::from(v) - mean[c]) / std[c]
            })
            .collect();
        Ok(Tensor::from_vec(
            values,
            (levels.len() / row_len, row_len),
            device,
        )?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIN: u64 = 65536;
    const MAX: u64 = 16_777_216;

    #[test]
    fn smart_resize_matches_the_spec_table() {
        // (W, H) → (W', H') from spec §2.2 with the Qwen3-VL defaults.
        let table = [
            ((1920, 1080), (1920, 1088)),
            ((1024, 576), (1024, 576)),
            ((640, 480), (640, 480)),
            ((644, 362), (640, 352)),
        ];
        for ((w, h), (ew, eh)) in table {
            let (rh, rw) = smart_resize(h, w, 32, MIN, MAX).unwrap();
            assert_eq!((rw, rh), (ew, eh), "input {w}×{h}");
        }
        // The README budget: longest_edge = 1280·32².
        assert_eq!(
            smart_resize(1080, 1920, 32, MIN, 1_310_720).unwrap(),
            (832, 1504)
        );
        // The min_pixels branch upscales 200×100 to 384×192.
        assert_eq!(smart_resize(100, 200, 32, MIN, MAX).unwrap(), (192, 384));
    }

    #[test]
    fn merged_grids_of_the_focusdrive_sizes() {
        for ((w, h), (hm, wm)) in [((1920, 1080), (34, 60)), ((1024, 576), (18, 32))] {
            let (rh, rw) = smart_resize(h, w, 32, MIN, MAX).unwrap();
            let g = GridThw {
                t: 1,
                h: rh / 16,
                w: rw / 16,
            };
            assert_eq!((g.h / 2, g.w / 2), (hm, wm));
            assert_eq!(g.merged_tokens(2), hm * wm);
        }
    }

    #[test]
    fn half_to_even_rounding() {
        // 48/32 = 1.5 rounds to 2, 80/32 = 2.5 rounds to 2 (not 3).
        assert_eq!(smart_resize(48, 80, 32, 0, MAX).unwrap(), (64, 64));
    }

    #[test]
    fn extreme_aspect_ratio_is_an_error() {
        let e = smart_resize(32, 32 * 201, 32, 0, MAX).unwrap_err();
        assert!(e.to_string().contains("aspect ratio"), "{e}");
    }
}
