//! The one check of an input image before any work: format, completeness, size and limits,
//! from the file's structure alone (no pixel is decoded).
//!
//! [`check_image`] reads the header (format from the content, not the name), refuses a
//! declared size beyond [`ReadLimits`] or different from the size the caller expects (a
//! sample's `image_width × image_height`), and walks the file's structure far enough to find
//! a truncation: a PNG's chunks up to `IEND` (lengths only, seeking over the data), a JPEG's
//! end-of-image marker. A file whose compressed data is damaged inside a complete structure
//! is still found only when it is decoded ([`crate::read_image`]).

use crate::read::{header_of, too_large};
use crate::{ImageIoError, ReadLimits};
use image::ImageFormat;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// What the check found: the format and the size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageHeader {
    /// PNG or JPEG.
    pub format: ImageFormat,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
}

impl ImageHeader {
    /// The MIME type of the format (`image/png`, `image/jpeg`).
    pub fn mime(&self) -> &'static str {
        self.format.to_mime_type()
    }
}

/// Refuses an image of `found` px whose source (`path`) says it is `expected` px: a frame of
/// another size would put every grid cell in the wrong place.
pub fn check_size(
    path: &Path,
    found: (u32, u32),
    expected: (u32, u32),
) -> Result<(), ImageIoError> {
    if found == expected {
        return Ok(());
    }
    Err(ImageIoError::Size {
        path: path.to_path_buf(),
        expected,
        found,
    })
}

/// Checks the image at `path` without decoding it: a PNG or JPEG (by content), complete,
/// within `limits`, and `expected` px when given. Returns its format and size.
pub fn check_image(
    path: &Path,
    expected: Option<(u32, u32)>,
    limits: &ReadLimits,
) -> Result<ImageHeader, ImageIoError> {
    let (format, decoder) = header_of(path)?;
    let (width, height) = image::ImageDecoder::dimensions(&decoder);
    let total_bytes = image::ImageDecoder::total_bytes(&decoder);
    drop(decoder);
    if width > limits.max_side || height > limits.max_side {
        return Err(too_large(
            path,
            (width, height),
            format!("{} px per side", limits.max_side),
        ));
    }
    if total_bytes > limits.max_alloc {
        return Err(too_large(
            path,
            (width, height),
            format!("{} MiB of decoded pixels", limits.max_alloc >> 20),
        ));
    }
    if let Some(expected) = expected {
        check_size(path, (width, height), expected)?;
    }
    let complete = match format {
        ImageFormat::Png => png_complete(path),
        _ => jpeg_complete(path),
    };
    let truncated = |problem: String| ImageIoError::Truncated {
        path: path.to_path_buf(),
        format: format.to_mime_type(),
        problem,
    };
    match complete {
        Ok(None) => Ok(ImageHeader {
            format,
            width,
            height,
        }),
        Ok(Some(problem)) => Err(truncated(problem)),
        Err(source) => Err(ImageIoError::Open {
            path: path.to_path_buf(),
            source,
        }),
    }
}

/// Walks a PNG's chunks (8-byte signature, then length, type, data, CRC) to `IEND`; the
/// problem when the file ends first.
fn png_complete(path: &Path) -> std::io::Result<Option<String>> {
    let mut file = std::fs::File::open(path)?;
    let len = file.metadata()?.len();
    let mut pos = 8u64;
    let mut head = [0u8; 8];
    loop {
        if pos + 8 > len {
            return Ok(Some(format!(
                "the file ends at byte {len} before the IEND chunk"
            )));
        }
        file.seek(SeekFrom::Start(pos))?;
        file.read_exact(&mut head)?;
        let data = u64::from(u32::from_be_bytes([head[0], head[1], head[2], head[3]]));
        let end = pos + 12 + data;
        if end > len {
            return Ok(Some(format!(
                "chunk `{}` at byte {pos} needs {data} bytes of data but the file ends at byte {len}",
                String::from_utf8_lossy(&head[4..8])
            )));
        }
        if &head[4..8] == b"IEND" {
            return Ok(None);
        }
        pos = end;
    }
}

/// A JPEG ends with the end-of-image marker `FF D9` (trailing zero padding allowed).
fn jpeg_complete(path: &Path) -> std::io::Result<Option<String>> {
    let mut file = std::fs::File::open(path)?;
    let len = file.metadata()?.len();
    let tail_len = len.min(4096);
    file.seek(SeekFrom::Start(len - tail_len))?;
    let mut tail = Vec::with_capacity(tail_len as usize);
    file.read_to_end(&mut tail)?;
    let end = tail.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
    Ok((end < 2 || tail[end - 2..end] != [0xFF, 0xD9])
        .then(|| "no end-of-image marker (FF D9) at the end of the file".to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode_for_path;
    use image::{DynamicImage, RgbImage};

    fn write(dir: &Path, name: &str, (w, h): (u32, u32)) -> std::path::PathBuf {
        let path = dir.join(name);
        let mut img = RgbImage::new(w, h);
        for (x, y, p) in img.enumerate_pixels_mut() {
            p.0 = [(x * 7) as u8, (y * 13) as u8, ((x + y) * 3) as u8];
        }
        let bytes = encode_for_path(&DynamicImage::ImageRgb8(img), &path).unwrap();
        std::fs::write(&path, bytes).unwrap();
        path
    }

    #[test]
    fn a_complete_image_of_the_expected_size_passes_with_its_real_format() {
        let dir = tempfile::tempdir().unwrap();
        let png = write(dir.path(), "a.png", (64, 36));
        let h = check_image(&png, Some((64, 36)), &ReadLimits::default()).unwrap();
        assert_eq!((h.format, h.width, h.height), (ImageFormat::Png, 64, 36));
        assert_eq!(h.mime(), "image/png");
        // JPEG bytes under a .png name: the content decides.
        let jpg = write(dir.path(), "b.jpg", (64, 36));
        let disguised = dir.path().join("b.png");
        std::fs::rename(&jpg, &disguised).unwrap();
        let h = check_image(&disguised, None, &ReadLimits::default()).unwrap();
        assert_eq!(h.mime(), "image/jpeg");
    }

    #[test]
    fn wrong_size_truncation_garbage_and_bombs_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let png = write(dir.path(), "a.png", (100, 100));
        match check_image(&png, Some((128, 72)), &ReadLimits::default()) {
            Err(ImageIoError::Size {
                expected, found, ..
            }) => assert_eq!((expected, found), ((128, 72), (100, 100))),
            other => panic!("expected Size, got {other:?}"),
        }
        for name in ["t.png", "t.jpg"] {
            let path = write(dir.path(), name, (64, 36));
            let bytes = std::fs::read(&path).unwrap();
            let cut = dir.path().join(format!("cut-{name}"));
            std::fs::write(&cut, &bytes[..bytes.len() - 40]).unwrap();
            match check_image(&cut, Some((64, 36)), &ReadLimits::default()) {
                Err(ImageIoError::Truncated { path, .. }) => assert_eq!(path, cut),
                other => panic!("{name}: expected Truncated, got {other:?}"),
            }
        }
        let text = dir.path().join("c.png");
        std::fs::write(&text, b"not an image at all").unwrap();
        assert!(matches!(
            check_image(&text, None, &ReadLimits::default()),
            Err(ImageIoError::Decode { .. })
        ));
        let small = ReadLimits {
            max_side: 50,
            max_alloc: 1 << 20,
        };
        match check_image(&png, None, &small) {
            Err(ImageIoError::TooLarge { width, height, .. }) => {
                assert_eq!((width, height), (100, 100))
            }
            other => panic!("expected TooLarge, got {other:?}"),
        }
    }
}
