//! Patch grids: locations and boxes ↔ merged-cell indices.
//!
//! What it is: the merged patch grid of an image as Qwen3-VL processes it, following
//! `smart_resize` of `image_processing_qwen2_vl.py` (`../shared/spec/qwen3vl-padt.md` §2.2:
//! factor 32 = patch 16 × merge 2, Python's half-to-even `round`, the division order
//! `h / beta / factor`), and the mapping of App. A.1: a normalised location goes to the
//! cell that contains it, cells row-major (left to right, top to bottom). 1920×1080 gives
//! 34×60 cells (the image is stretched to 1920×1088), 1024×576 gives 18×32.
//!
//! Because the processor stretches the whole image, a *normalised* location is the same on
//! the original and the processed image; a cell covers `[c·W/Wm, (c+1)·W/Wm) ×
//! [r·H/Hm, (r+1)·H/Hm)` of the original image and exactly 32×32 processed pixels.
//! Pixel indices map to cells in integer arithmetic (their centres `i + ½`), so the
//! mapping is exact; boxes use their centre (App. A.1).
//! What it is not: the pixel resampling itself (model crate).

use crate::error::FormatError;
use serde::{Deserialize, Serialize};

/// ViT patch side, processed pixels.
pub const PATCH_SIZE: u32 = 16;
/// Spatial merge of the Qwen3-VL merger (2×2 patches per cell).
pub const MERGE_SIZE: u32 = 2;
/// Side of one merged cell in processed pixels (`PATCH_SIZE · MERGE_SIZE`).
pub const FACTOR: u32 = PATCH_SIZE * MERGE_SIZE;
/// `preprocessor_config.json` `size.shortest_edge` (a pixel count: min_pixels).
pub const MIN_PIXELS: u64 = 65_536;
/// `preprocessor_config.json` `size.longest_edge` (a pixel count: max_pixels).
pub const MAX_PIXELS: u64 = 16_777_216;

/// `smart_resize(height, width)`: the processed (height, width), multiples of `factor`,
/// as the installed transformers 5.x computes it (the one implementation in the
/// workspace; the model's image processor calls it too).
pub fn smart_resize(
    height: u32,
    width: u32,
    factor: u32,
    min_pixels: u64,
    max_pixels: u64,
) -> Result<(u32, u32), FormatError> {
    let err = |reason| FormatError::ImageSize {
        width,
        height,
        reason,
    };
    if height == 0 || width == 0 {
        return Err(err("image is empty"));
    }
    let (h, w, f) = (height as f64, width as f64, factor as f64);
    if h.max(w) / h.min(w) > 200.0 {
        return Err(err("aspect ratio must be at most 200"));
    }
    // Quirk: Python's round() is half-to-even.
    let mut h_bar = (h / f).round_ties_even() * f;
    let mut w_bar = (w / f).round_ties_even() * f;
    if h_bar * w_bar > max_pixels as f64 {
        let beta = (h * w / max_pixels as f64).sqrt();
        // Quirk: the reference divides twice, `h / beta / factor`, and clamps at one factor.
        h_bar = f.max((h / beta / f).floor() * f);
        w_bar = f.max((w / beta / f).floor() * f);
    } else if h_bar * w_bar < min_pixels as f64 {
        let beta = (min_pixels as f64 / (h * w)).sqrt();
        h_bar = (h * beta / f).ceil() * f;
        w_bar = (w * beta / f).ceil() * f;
    }
    // transformers 5.x accepts images under one block and clamps; only a result that
    // is still under one block (min_pixels too small) cannot be patched.
    if h_bar < f || w_bar < f {
        return Err(err(
            "resizes below one 32-pixel block; raise min_pixels (size.shortest_edge)",
        ));
    }
    Ok((h_bar as u32, w_bar as u32))
}

/// A box in pixels of some image: `[x0, x1) × [y0, y1)`, x right, y down.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PixelBox {
    /// Left edge, px.
    pub x0: f64,
    /// Top edge, px.
    pub y0: f64,
    /// Right edge, px.
    pub x1: f64,
    /// Bottom edge, px.
    pub y1: f64,
}

impl PixelBox {
    /// The box centre, px.
    pub fn centre(&self) -> (f64, f64) {
        ((self.x0 + self.x1) / 2.0, (self.y0 + self.y1) / 2.0)
    }
}

/// The merged patch grid of one image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PatchGrid {
    /// Original image width, px.
    pub image_width: u32,
    /// Original image height, px.
    pub image_height: u32,
    /// Processed width, px (multiple of 32).
    pub resized_width: u32,
    /// Processed height, px (multiple of 32).
    pub resized_height: u32,
    /// Merged rows `Hm`.
    pub rows: u32,
    /// Merged columns `Wm`.
    pub cols: u32,
}

impl PatchGrid {
    /// The grid of an image under the default Qwen3-VL pixel budget.
    pub fn for_image(width: u32, height: u32) -> Result<Self, FormatError> {
        Self::with_budget(width, height, MIN_PIXELS, MAX_PIXELS)
    }

    /// The grid of an image under a given pixel budget (pixel counts).
    pub fn with_budget(
        width: u32,
        height: u32,
        min_pixels: u64,
        max_pixels: u64,
    ) -> Result<Self, FormatError> {
        let (rh, rw) = smart_resize(height, width, FACTOR, min_pixels, max_pixels)?;
        Ok(Self {
            image_width: width,
            image_height: height,
            resized_width: rw,
            resized_height: rh,
            rows: rh / FACTOR,
            cols: rw / FACTOR,
        })
    }

    /// Number of merged cells (image tokens, VRT ids).
    pub fn num_cells(&self) -> u32 {
        self.rows * self.cols
    }

    fn check_cell(&self, cell: u32) -> Result<(u32, u32), FormatError> {
        if cell >= self.num_cells() {
            return Err(FormatError::Cell {
                cell,
                rows: self.rows,
                cols: self.cols,
            });
        }
        Ok((cell / self.cols, cell % self.cols))
    }

    /// The cell containing normalised location `(x, y)` ∈ [0, 1]² (x right, y down).
    ///
    /// `1.0` belongs to the last row / column.
    pub fn cell_of_normalised(&self, x: f64, y: f64) -> Result<u32, FormatError> {
        if !(0.0..=1.0).contains(&x) || !(0.0..=1.0).contains(&y) {
            return Err(FormatError::Location { x, y });
        }
        let col = ((x * self.cols as f64).floor() as u32).min(self.cols - 1);
        let row = ((y * self.rows as f64).floor() as u32).min(self.rows - 1);
        Ok(row * self.cols + col)
    }

    /// The cell containing the centre of original-image pixel `(i, j)` (column, row); exact.
    pub fn cell_of_pixel_index(&self, i: u32, j: u32) -> Result<u32, FormatError> {
        let (w, h) = (self.image_width as u64, self.image_height as u64);
        if i as u64 >= w || j as u64 >= h {
            return Err(FormatError::Location {
                x: (i as f64 + 0.5) / w as f64,
                y: (j as f64 + 0.5) / h as f64,
            });
        }
        // floor((i + ½)·Wm / W) in integers.
        let col = ((2 * i as u64 + 1) * self.cols as u64 / (2 * w)) as u32;
        let row = ((2 * j as u64 + 1) * self.rows as u64 / (2 * h)) as u32;
        Ok(row * self.cols + col)
    }

    /// The cell of the centre of a box given in original-image pixels (App. A.1).
    pub fn cell_of_box(&self, b: &PixelBox) -> Result<u32, FormatError> {
        let (cx, cy) = b.centre();
        self.cell_of_normalised(cx / self.image_width as f64, cy / self.image_height as f64)
    }

    /// The box a cell covers in original-image pixels.
    pub fn cell_box(&self, cell: u32) -> Result<PixelBox, FormatError> {
        let (r, c) = self.check_cell(cell)?;
        let (w, h) = (self.image_width as f64, self.image_height as f64);
        let (cols, rows) = (self.cols as f64, self.rows as f64);
        Ok(PixelBox {
            x0: c as f64 * w / cols,
            y0: r as f64 * h / rows,
            x1: (c + 1) as f64 * w / cols,
            y1: (r + 1) as f64 * h / rows,
        })
    }

    /// The box a cell covers in processed pixels: `(x0, y0, x1, y1)`, 32×32, exact.
    pub fn cell_box_processed(&self, cell: u32) -> Result<(u32, u32, u32, u32), FormatError> {
        let (r, c) = self.check_cell(cell)?;
        Ok((c * FACTOR, r * FACTOR, (c + 1) * FACTOR, (r + 1) * FACTOR))
    }

    /// The normalised centre of a cell.
    pub fn cell_centre_normalised(&self, cell: u32) -> Result<(f64, f64), FormatError> {
        let (r, c) = self.check_cell(cell)?;
        Ok((
            (c as f64 + 0.5) / self.cols as f64,
            (r as f64 + 0.5) / self.rows as f64,
        ))
    }

    /// Cells whose centres fall inside a box of original-image pixels (App. A.2.1: the gaze
    /// reference is sampled from these); empty when the box holds no centre.
    pub fn cells_with_centre_in(&self, b: &PixelBox) -> Vec<u32> {
        (0..self.num_cells())
            .filter(|&cell| {
                let (u, v) = self.cell_centre_normalised(cell).unwrap_or((-1.0, -1.0));
                let (x, y) = (u * self.image_width as f64, v * self.image_height as f64);
                x >= b.x0 && x <= b.x1 && y >= b.y0 && y <= b.y1
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_worked_examples() {
        // (W, H) -> (resized W, H, rows, cols), ../shared/spec/qwen3vl-padt.md §2.2.
        let table = [
            ((1920, 1080), (1920, 1088, 34, 60)),
            ((1024, 576), (1024, 576, 18, 32)),
            ((640, 480), (640, 480, 15, 20)),
            ((644, 362), (640, 352, 11, 20)),
            ((200, 100), (384, 192, 6, 12)),
        ];
        for ((w, h), (rw, rh, rows, cols)) in table {
            let g = PatchGrid::for_image(w, h).expect("valid size");
            assert_eq!(
                (g.resized_width, g.resized_height, g.rows, g.cols),
                (rw, rh, rows, cols),
                "{w}x{h}"
            );
        }
    }

    #[test]
    fn lower_budget_example() {
        let g = PatchGrid::with_budget(1920, 1080, MIN_PIXELS, 1280 * 32 * 32).expect("valid");
        assert_eq!(
            (g.resized_width, g.resized_height, g.rows, g.cols),
            (1504, 832, 26, 47)
        );
    }

    #[test]
    fn upscales_tiny_images_and_rejects_thin_ones() {
        // transformers 5.x: an image under one block is scaled up to min_pixels…
        let g = PatchGrid::for_image(31, 100).unwrap();
        assert!(
            g.rows >= 1
                && g.cols >= 1
                && g.resized_width as u64 * g.resized_height as u64 >= MIN_PIXELS
        );
        // …unless min_pixels is too small to reach one block.
        assert!(smart_resize(10, 10, FACTOR, 0, MAX_PIXELS).is_err());
        assert!(PatchGrid::for_image(32 * 201, 32).is_err());
        assert!(smart_resize(0, 64, FACTOR, MIN_PIXELS, MAX_PIXELS).is_err());
    }
}
