//! Integration tests of focusdrive-draw: pictures drawn from fixed inputs (`cases`) equal, pixel
//! for pixel, the PNGs in `tests/fixtures` — the raster kernels and the font (`raster`), chart
//! panels (`chart`), the colour bar (`colour`). The same inputs drew them with the code before
//! it moved into this crate (world's `raster` and `chart`, train's gaze colour bar, at commit
//! 6e91d9b), except `chart_grid.png` and `line_plot.png`, redrawn when line panels' y label
//! moved 3 pixels up, clear of the top tick's label, and smoothed ones gained their `thick:
//! moving mean of N steps` note above the plot (their only changes). `chart` also checks a
//! reference level's row and the moving mean against its raw line by pixel counts on the known
//! layout.

mod cases;
mod chart;
mod colour;
mod common;
mod raster;
