//! Integration tests of focusdrive-draw: pictures drawn from fixed inputs (`cases`) equal, pixel
//! for pixel, the PNGs in `tests/fixtures`, which the same inputs drew with the code before it
//! moved into this crate (world's `raster` and `chart`, train's gaze colour bar, at commit
//! 6e91d9b): the raster kernels and the font (`raster`), chart panels (`chart`), the colour
//! bar (`colour`).

mod cases;
mod chart;
mod colour;
mod common;
mod raster;
