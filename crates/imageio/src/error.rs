//! The one error type of image reading and writing; every variant names the file.

use std::path::PathBuf;

/// Why an image could not be read, checked or written.
#[derive(Debug, thiserror::Error)]
pub enum ImageIoError {
    /// The file could not be opened or read.
    #[error("{}: cannot open", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a decodable image.
    #[error("{}: cannot decode image", path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// The decoder's error.
        source: image::ImageError,
    },
    /// The image declares a size beyond the read limits (a decompression bomb, or simply an
    /// image too large for this use); nothing was decoded.
    #[error(
        "{}: the image declares {width}×{height} px, beyond the read limit of {limit} (a decompression bomb or an image too large to decode); nothing was decoded",
        path.display()
    )]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Declared width, px.
        width: u32,
        /// Declared height, px.
        height: u32,
        /// The limit that was exceeded, in words.
        limit: String,
    },
    /// The image is not the size its source says it is.
    #[error(
        "{}: the image is {}×{} px but its sample says {}×{} px",
        path.display(), found.0, found.1, expected.0, expected.1
    )]
    Size {
        /// The file.
        path: PathBuf,
        /// The size the sample (or other source) declares, `(width, height)`.
        expected: (u32, u32),
        /// The size in the file's header.
        found: (u32, u32),
    },
    /// The file's structure ends early: a partly written or cut copy.
    #[error("{}: truncated {format} file: {problem}", path.display())]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Its MIME type.
        format: &'static str,
        /// Where it ends, in words.
        problem: String,
    },
    /// The image is too small or too elongated for the use it was given to.
    #[error("{}: image of {width}×{height} px: {problem}", path.display())]
    Shape {
        /// The file.
        path: PathBuf,
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
        /// What is wrong and what would work.
        problem: String,
    },
    /// An output path whose extension names no format we write.
    #[error(
        "{}: cannot tell the image format from the extension `{extension}`; use .png, .jpg or .jpeg",
        path.display()
    )]
    UnknownExtension {
        /// The output path.
        path: PathBuf,
        /// Its extension (empty when it has none).
        extension: String,
    },
    /// Encoding failed.
    #[error("{}: cannot encode {format}", path.display())]
    Encode {
        /// The output path.
        path: PathBuf,
        /// `PNG` or `JPEG`.
        format: &'static str,
        /// The encoder's error.
        source: image::ImageError,
    },
}
