//! The embedded synthetic driving world of FocusDrive: roads, traffic, a front camera,
//! gaze maps, PDM scenes and focus labels, all deterministic from a seed.
//!
//! Reference: the data FocusDrive trains and is scored on (`../shared/paper/focusdrive.tex`
//! Sec. 3.2 and App. A.3.1), NAVSIM's planning inputs and frames
//! (`../shared/spec/gaze-metrics-and-data.md` §4), the PDM scene format
//! (`../shared/spec/pdm-scene-format.md`) and the risk screen of §5. It stands in for
//! NAVSIM and W3DA so that everything runs on a laptop without downloads.
//!
//! Overview, in pipeline order:
//! * [`scenario::generate`] samples a [`scenario::World`] — a [`road::RoadMap`] (straight,
//!   curve or signalised intersection with lane connectors), a [`lights::SignalPlan`], the
//!   [`actor::Actor`]s and the ego's route;
//! * [`sim::simulate`] drives everyone at 10 Hz (IDM car following, red lights, yielding);
//! * [`camera::Camera`] projects exactly and [`render::render`] draws the front view;
//! * [`risk`] screens objects (TTC, driving safety field, traffic control) and
//!   [`gaze::gaze_map`] draws the ground-truth gaze;
//! * [`pdm_closed`] and [`pdm_export`] build the PDM scene that `focusdrive-pdm` scores;
//! * [`scene::generate_scene`] bundles all outputs as a `focusdrive-data` sample, and
//!   [`scene::generate_log`] does so for consecutive frames 0.5 s apart of one world;
//! * [`dataset::write_world`] writes a whole dataset from a [`dataset::WorldConfig`]
//!   (planning splits and W3DA gaze split, atomically), failing with a [`WorldError`];
//! * [`plot`] draws bird's-eye plots and camera overlays for people.
//!
//! ```
//! use focusdrive_world::scene::{generate_scene, SceneOptions};
//! let s = generate_scene(42, SceneOptions { width: 128, height: 72 });
//! assert_eq!(s.sample.future.len(), 8);
//! assert_eq!(s.pdm.token, s.sample.token);
//! assert_eq!((s.image.width(), s.gaze.height()), (128, 72));
//! ```
#![deny(missing_docs)]
#![warn(unreachable_pub)]

pub mod actor;
pub mod camera;
pub mod dataset;
pub mod describe;
mod error;
pub mod gaze;
pub mod geometry;
pub mod lights;
pub mod pdm_closed;
pub mod pdm_export;
pub mod plan_plot;
pub mod plot;
pub mod render;
pub mod risk;
pub mod road;
pub mod scenario;
pub mod scene;
pub mod sim;

pub use error::WorldError;
