//! Integration tests of focusdrive-metrics: golden cases from LLada's code (`golden`), map reading
//! (`io`) and Pillow's resize (`resize`), properties (`properties`) and the printed table (`table`).

mod common;
mod golden;
mod io;
mod properties;
mod resize;
mod table;
