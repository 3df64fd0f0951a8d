//! Drawing for FocusDrive's pictures: the raster kernels, the bitmap font, chart panels and
//! the gaze colour map with its colour bar, on `image::RgbImage`.
//!
//! What it is: the one drawing crate of the workspace. [`raster`] fills polygons and draws
//! lines and rectangles; [`font`] prints text in the public-domain 8×8 bitmap font of the
//! `font8x8` crate; [`chart`] stacks titled panels (lines, bars with intervals, histograms)
//! in a grid, for training logs and the experiment report; [`colour`] holds the blue → green
//! → red colour map of gaze overlays, alpha blending and the colour bar. The world's camera
//! renderer and plots, the gaze overlays of `focusdrive-train`, the annotation statistics
//! chart and the report's pictures are drawn with it.
//! What it is not: a plotting or vector-graphics library (no anti-aliasing, no text layout,
//! no log scales, no system fonts), and it knows nothing of scenes or gaze maps.
//!
//! ```
//! use focusdrive_draw::chart::{render, LinePlot, Panel, PanelKind, Series, PALETTE};
//! let line = Series { label: "loss".into(), points: vec![(1.0, 2.0), (2.0, 1.5)], colour: PALETTE[0] };
//! let img = render(&[Panel { title: "loss".into(), kind: PanelKind::Lines(LinePlot::steps(vec![line], "loss")) }], 1);
//! assert_eq!(img.dimensions(), (480, 260));
//! ```
#![deny(missing_docs)]

pub mod chart;
pub mod colour;
pub mod font;
pub mod raster;
