//! Images as a model sees them: read with limits, resized to the model's frame when it has one.
//!
//! What it is: the one place where training, evaluation and prediction turn an image file into
//! the RGB frame the codec processes — Pillow's bilinear filter (the W3DA loader's resize, App.
//! A.2.1) to the description's `frame` when it is set, the image as it is otherwise.
//! What it is not: the Qwen3-VL processor's own resize (bicubic, `focusdrive_model::qwen3vl`).

use crate::error::Result;
use focusdrive_imageio::{check_shape, ReadLimits, ShapeLimits};
use focusdrive_metrics::resize::resize_levels;
use focusdrive_model::FocusDriveModel;
use image::RgbImage;
use std::path::Path;

/// Resizes an RGB image with Pillow's bilinear filter, channel by channel.
pub fn resize_rgb(img: &RgbImage, (w, h): (u32, u32)) -> RgbImage {
    if img.dimensions() == (w, h) {
        return img.clone();
    }
    let (sw, sh) = (img.width() as usize, img.height() as usize);
    let mut out = RgbImage::new(w, h);
    for c in 0..3 {
        let plane: Vec<u32> = img.pixels().map(|p| p.0[c] as u32).collect();
        let resized = resize_levels(&plane, (sw, sh), (w as usize, h as usize), true);
        for (p, v) in out.pixels_mut().zip(resized) {
            p.0[c] = v.min(255) as u8;
        }
    }
    out
}

/// `img` at the model's frame size (unchanged when the model has none).
pub fn fit_frame(model: &FocusDriveModel, img: RgbImage) -> RgbImage {
    match model.description.frame {
        Some([w, h]) => resize_rgb(&img, (w, h)),
        None => img,
    }
}

/// Reads an image file as RGB within `focusdrive-imageio`'s default limits (a decompression bomb
/// is an error naming the file, found before anything is decoded).
pub fn read_rgb(path: &Path) -> Result<RgbImage> {
    Ok(focusdrive_imageio::read_rgb(path, &ReadLimits::default())?)
}

/// Reads an image a user hands a model command ([`read_rgb`]) and refuses one too small or too
/// elongated to be resized to a model's frame without distortion ([`ShapeLimits::default`]).
pub fn read_model_image(path: &Path) -> Result<RgbImage> {
    let img = read_rgb(path)?;
    check_shape(path, img.dimensions(), &ShapeLimits::default())?;
    Ok(img)
}
