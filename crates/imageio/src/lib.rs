//! Image files in and out for every FocusDrive command: decoding with limits, a frame-shape
//! check, and encoding chosen by the file's extension.
//!
//! Reference: the `image` crate's [`image::Limits`] (dimension and allocation limits that its
//! decoders honour). Every image a user hands us — a camera frame, a gaze map, a chat image —
//! is read through [`read_image`], so a decompression bomb (a small file declaring a huge
//! image) is a typed error naming the file before any pixel buffer is allocated, and every
//! picture we write goes through [`encode_for_path`], so `x.jpg` holds JPEG bytes and an
//! unknown extension is refused.
//!
//! * [`ReadLimits`]: largest side and largest decoder allocation ([`ReadLimits::default`] is
//!   8192 px and 256 MiB: a 4K camera frame passes, a 20000×20000 PNG does not);
//! * [`read_image`] / [`read_rgb`]: decode with those limits, header checked first;
//! * [`check_image`]: the check of an input before any work — format by content, complete
//!   (PNG chunks to `IEND`, JPEG end marker), within the limits and of the size its sample
//!   says ([`check_size`]), without decoding; its [`ImageHeader`] gives the real MIME type;
//! * [`check_shape`] with [`ShapeLimits`]: refuses images too small or too elongated to be
//!   resized to a model's frame without distortion (for the gaze and plan commands);
//! * [`OutputFormat`] and [`encode_for_path`]: PNG or JPEG from `.png`, `.jpg`, `.jpeg`.
//!
//! What it is not: an image-processing library (no resizing or colour conversion beyond what
//! the encoders need).
//!
//! ```
//! use focusdrive_imageio::{encode_for_path, read_rgb, ReadLimits};
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("frame.jpg");
//! let img = image::DynamicImage::ImageRgb8(image::RgbImage::new(64, 36));
//! std::fs::write(&path, encode_for_path(&img, &path).unwrap()).unwrap();
//! assert_eq!(read_rgb(&path, &ReadLimits::default()).unwrap().dimensions(), (64, 36));
//! ```
#![deny(missing_docs)]

mod check;
mod error;
mod read;
mod write;

pub use check::{check_image, check_size, ImageHeader};
pub use error::ImageIoError;
pub use read::{check_shape, read_image, read_rgb, ReadLimits, ShapeLimits};
pub use write::{encode, encode_for_path, OutputFormat};
