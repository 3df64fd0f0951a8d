//! Integration tests of focusdrive-world: the world and its scenes (`world`), the written dataset
//! (`dataset`) and EPDMS on consecutive log frames (`epdms`).

mod dataset;
mod epdms;
mod world;
