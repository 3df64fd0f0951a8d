//! NAVSIM's PDM scorer — PDMS (v1.1) and EPDMS (v2) — in Rust, exact to the upstream scorer.
//!
//! Reference: `../shared/spec/navsim-pdm.md` (the port spec of navsim `main` at `0a380a9` and
//! `v1.1` at `3e8291b`, nuplan-devkit `e924167`), scenes as in
//! `../shared/spec/pdm-scene-format.md`; checked against the upstream scorers' outputs in
//! `../shared/golden/pdm/` (every sub-score exact, EP / aggregates / states within 1e-9).
//!
//! # Overview
//! - [`scene`]: the PDM scene model (serde types, validating JSONL reader with line/field errors,
//!   writer) and trajectory lines.
//! - [`geometry`]: SE2 poses, polygons and polylines with shapely's semantics (usable on their own).
//! - [`sampling`]: a submitted trajectory's time sampling (NAVSIM's `TrajectorySampling`,
//!   default 8 poses at 0.5 s), checked against its length.
//! - [`interpolate`] → `lqr` + [`bicycle`] → [`simulate`]: trajectory to 41 reference poses,
//!   LQR tracking and kinematic bicycle, 40 steps at 0.1 s.
//! - [`prepare`]: per-scene structures built once ([`prepare::PreparedScene`]).
//! - [`metrics`], [`comfort`], [`savgol`]: the sub-metrics of one simulated proposal.
//! - [`score`]: [`score::Scorer`] — EP normalisation, human filter, PDMS / EPDMS; it caches the
//!   PDM-Closed and human baselines per scene, so each further proposal costs one simulation.
//! - [`dataset`]: parallel scoring of a dataset, extended-comfort pairing, result lines and table.
//! - [`baseline`]: constant-velocity, PDM-Closed and human reference trajectories.
//!
//! All public types are `Send + Sync`; score many proposals of one scene from many threads.
//!
//! # Example
//! ```
//! use focusdrive_pdm::geometry::{Point2, Se2};
//! use focusdrive_pdm::metrics::Version;
//! use focusdrive_pdm::prepare::PreparedScene;
//! use focusdrive_pdm::scene::*;
//! use focusdrive_pdm::score::{ScoreOptions, Scorer};
//!
//! let strip = |y0: f64, y1: f64| vec![
//!     Point2::new(-100.0, y0), Point2::new(300.0, y0), Point2::new(300.0, y1), Point2::new(-100.0, y1),
//! ];
//! let scene = Scene {
//!     token: "demo".into(),
//!     log_name: "log".into(),
//!     timestamp_us: 1_000_000,
//!     scene_type: SceneType::Synthetic,
//!     ego: EgoState { x: 0.0, y: 0.0, heading: 0.0, vx: 10.0, vy: 0.0, ax: 0.0, ay: 0.0,
//!                     steering_angle: 0.0, steering_rate: 0.0, yaw_rate: 0.0, yaw_accel: 0.0 },
//!     pdm_closed: (0..41).map(|k| Se2::new(k as f64, 0.0, 0.0)).collect(),
//!     human: None,
//!     history: vec![],
//!     centerline: vec![Point2::new(-100.0, 0.0), Point2::new(300.0, 0.0)],
//!     route_lane_ids: vec!["lane_0".into()],
//!     map: vec![
//!         MapPolygon { token: "rb".into(), layer: MapLayer::Roadblock, polygon: strip(-5.25, 5.25) },
//!         MapPolygon { token: "lane_0".into(), layer: MapLayer::Lane, polygon: strip(-1.75, 1.75) },
//!     ],
//!     frames: vec![Frame::default(); 41],
//! };
//! scene.validate().expect("a valid scene");
//! let scorer = Scorer::new(PreparedScene::new(scene).expect("valid"));
//! let cv: Vec<Se2> = (1..=8).map(|k| Se2::new(5.0 * k as f64, 0.0, 0.0)).collect();
//! let r = scorer.score(&cv, ScoreOptions::new(Version::V2)).expect("scored");
//! assert_eq!((r.scores.nc, r.scores.dac, r.scores.ttc), (1.0, 1.0, 1.0));
//! assert!(r.score > 0.99);
//! ```
#![deny(missing_docs)]
#![warn(unreachable_pub)]

pub mod baseline;
pub mod bicycle;
pub mod comfort;
pub mod dataset;
pub mod geometry;
pub mod interpolate;
pub(crate) mod lqr;
pub mod metrics;
pub mod prepare;
pub mod sampling;
pub mod savgol;
pub mod scene;
pub mod score;
pub mod simulate;
pub mod vehicle;

#[cfg(test)]
mod tests {
    fn assert_send_sync<T: Send + Sync>() {}

    #[test]
    fn public_types_are_send_and_sync() {
        assert_send_sync::<crate::score::Scorer>();
        assert_send_sync::<crate::prepare::PreparedScene>();
        assert_send_sync::<crate::score::ScoreResult>();
        assert_send_sync::<crate::scene::Scene>();
    }
}
