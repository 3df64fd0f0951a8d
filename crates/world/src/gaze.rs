//! Ground-truth driver-gaze maps.
//!
//! What it is: a synthetic stand-in for recorded gaze, built as a mixture of isotropic
//! Gaussians in image space: one per relevant object (centre of its image box, σ half the
//! square root of the box area clamped to [2 %, 12 %] of the width, weight its screening
//! risk), plus a road-ahead component at the route point 30 m ahead (σ 6 % of the width,
//! weight [`ROAD_PRIOR`]) — drivers keep watching the road. The map is scaled so that its
//! maximum is 255 and stored as 8-bit grayscale, as W3DA's maps are.
//! What it is not: a model of saccades or fixation durations.

use image::{GrayImage, Luma};

/// Weight of the road-ahead component.
pub(crate) const ROAD_PRIOR: f64 = 0.35;

/// One mixture component: centre (px), σ (px), weight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blob {
    /// Centre u, px.
    pub u: f64,
    /// Centre v, px.
    pub v: f64,
    /// Standard deviation, px.
    pub sigma: f64,
    /// Weight.
    pub weight: f64,
}

/// σ of an object's component from its image-box size (px) and the image width.
pub(crate) fn object_sigma(box_w: f64, box_h: f64, width: u32) -> f64 {
    (0.5 * (box_w * box_h).sqrt()).clamp(0.02 * width as f64, 0.12 * width as f64)
}

/// Renders the mixture at `width` × `height`, maximum 255 (all-zero when no blob has weight).
pub(crate) fn gaze_map(width: u32, height: u32, blobs: &[Blob]) -> GrayImage {
    let mut acc = vec![0f64; (width * height) as usize];
    for b in blobs.iter().filter(|b| b.weight > 0.0 && b.sigma > 0.0) {
        let r = (3.5 * b.sigma).ceil();
        let (u0, u1) = (
            ((b.u - r).floor().max(0.0)) as u32,
            ((b.u + r).ceil().min(width as f64)) as u32,
        );
        let (v0, v1) = (
            ((b.v - r).floor().max(0.0)) as u32,
            ((b.v + r).ceil().min(height as f64)) as u32,
        );
        let k = -0.5 / (b.sigma * b.sigma);
        for y in v0..v1 {
            let dy = y as f64 + 0.5 - b.v;
            for x in u0..u1 {
                let dx = x as f64 + 0.5 - b.u;
                acc[(y * width + x) as usize] += b.weight * ((dx * dx + dy * dy) * k).exp();
            }
        }
    }
    let max = acc.iter().copied().fold(0.0, f64::max);
    let mut img = GrayImage::new(width, height);
    if max > 0.0 {
        for (i, p) in img.pixels_mut().enumerate() {
            *p = Luma([(acc[i] / max * 255.0).round() as u8]);
        }
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peak_at_heaviest_blob() {
        let img = gaze_map(
            64,
            32,
            &[
                Blob {
                    u: 10.5,
                    v: 10.5,
                    sigma: 3.0,
                    weight: 1.0,
                },
                Blob {
                    u: 50.5,
                    v: 20.5,
                    sigma: 3.0,
                    weight: 0.5,
                },
            ],
        );
        assert_eq!(img.get_pixel(10, 10).0[0], 255);
        let second = img.get_pixel(50, 20).0[0];
        assert!((127..=129).contains(&second), "{second}");
        assert_eq!(img.get_pixel(30, 0).0[0], 0);
    }
}
