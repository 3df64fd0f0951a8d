//! Decoding with limits, and the frame-shape check.
//!
//! The header is read first: a declared side beyond [`ReadLimits::max_side`] or a decoded
//! buffer beyond [`ReadLimits::max_alloc`] is [`ImageIoError::TooLarge`] before any pixel
//! buffer exists; the same limits are then handed to the decoder (`image::Limits`), which
//! also bounds its own working memory.

use crate::ImageIoError;
use image::{DynamicImage, ImageDecoder, ImageFormat, ImageReader, RgbImage};
use std::path::Path;

/// Limits on the images we decode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadLimits {
    /// Largest width or height, px.
    pub max_side: u32,
    /// Largest decoded buffer (and decoder allocation), bytes.
    pub max_alloc: u64,
}

impl Default for ReadLimits {
    /// 8192 px per side and 256 MiB: a 3840×2160 RGBA frame (33 MB) passes, a
    /// 20000×20000 PNG (400 MB even in 8-bit gray) does not.
    fn default() -> Self {
        Self {
            max_side: 8192,
            max_alloc: 256 << 20,
        }
    }
}

fn open_error(path: &Path) -> impl Fn(std::io::Error) -> ImageIoError + '_ {
    move |source| ImageIoError::Open {
        path: path.to_path_buf(),
        source,
    }
}

pub(crate) fn too_large(path: &Path, (width, height): (u32, u32), limit: String) -> ImageIoError {
    ImageIoError::TooLarge {
        path: path.to_path_buf(),
        width,
        height,
        limit,
    }
}

fn decode_error(path: &Path) -> impl Fn(image::ImageError) -> ImageIoError + '_ {
    move |source| ImageIoError::Decode {
        path: path.to_path_buf(),
        source,
    }
}

/// The format (from the content) and a decoder that has read the header of `path`.
pub(crate) fn header_of(path: &Path) -> Result<(ImageFormat, impl ImageDecoder), ImageIoError> {
    let reader = ImageReader::open(path)
        .map_err(open_error(path))?
        .with_guessed_format()
        .map_err(open_error(path))?;
    let format = reader.format();
    let decoder = reader.into_decoder().map_err(decode_error(path))?;
    let format = format.ok_or_else(|| {
        decode_error(path)(image::ImageError::Unsupported(
            image::error::ImageFormatHint::Unknown.into(),
        ))
    })?;
    Ok((format, decoder))
}

/// Decodes the image at `path` (format from its content) within `limits`.
pub fn read_image(path: &Path, limits: &ReadLimits) -> Result<DynamicImage, ImageIoError> {
    let (_, mut decoder) = header_of(path)?;
    let dims = decoder.dimensions();
    if dims.0 > limits.max_side || dims.1 > limits.max_side {
        return Err(too_large(
            path,
            dims,
            format!("{} px per side", limits.max_side),
        ));
    }
    if decoder.total_bytes() > limits.max_alloc {
        return Err(too_large(
            path,
            dims,
            format!(
                "{} MiB of decoded pixels (this one needs {} MiB)",
                limits.max_alloc >> 20,
                decoder.total_bytes().div_ceil(1 << 20)
            ),
        ));
    }
    let mut decoder_limits = image::Limits::default();
    decoder_limits.max_image_width = Some(limits.max_side);
    decoder_limits.max_image_height = Some(limits.max_side);
    decoder_limits.max_alloc = Some(limits.max_alloc);
    decoder
        .set_limits(decoder_limits)
        .map_err(decode_error(path))?;
    DynamicImage::from_decoder(decoder).map_err(|e| match e {
        image::ImageError::Limits(l) => too_large(path, dims, l.to_string()),
        other => decode_error(path)(other),
    })
}

/// [`read_image`], converted to 8-bit RGB.
pub fn read_rgb(path: &Path, limits: &ReadLimits) -> Result<RgbImage, ImageIoError> {
    read_image(path, limits).map(|img| img.to_rgb8())
}

/// Shapes an image may have to be resized to a model's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeLimits {
    /// Smallest width or height, px.
    pub min_side: u32,
    /// Largest ratio of the longer side to the shorter.
    pub max_aspect: f64,
}

impl Default for ShapeLimits {
    /// 32 px (one merged Qwen3-VL patch block) and 4:1 (wider than any driving camera we
    /// know of: NAVSIM's front camera is 1920×1080, W3DA's frames 16:9).
    fn default() -> Self {
        Self {
            min_side: 32,
            max_aspect: 4.0,
        }
    }
}

impl ShapeLimits {
    /// What is wrong with a `width`×`height` image under these limits: smaller than `min_side`
    /// or more elongated than `max_aspect` (`None`: nothing).
    pub fn problem(&self, (width, height): (u32, u32)) -> Option<String> {
        if width.min(height) < self.min_side {
            return Some(format!("each side must be at least {} px", self.min_side));
        }
        let aspect = width.max(height) as f64 / width.min(height) as f64;
        (aspect > self.max_aspect).then(|| {
            format!(
                "aspect ratio {aspect:.2}:1 exceeds {}:1; resizing it to the model's frame would distort it",
                self.max_aspect
            )
        })
    }
}

/// Refuses an image of `width`×`height` (read from `path`, which only names it in the error)
/// that is smaller than `limits.min_side` or more elongated than `limits.max_aspect`.
pub fn check_shape(
    path: &Path,
    (width, height): (u32, u32),
    limits: &ShapeLimits,
) -> Result<(), ImageIoError> {
    match limits.problem((width, height)) {
        Some(problem) => Err(ImageIoError::Shape {
            path: path.to_path_buf(),
            width,
            height,
            problem,
        }),
        None => Ok(()),
    }
}
