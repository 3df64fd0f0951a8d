//! Readers and writers of FocusDrive's on-disk data: the planning layout shared by the
//! NAVSIM exporter and the synthetic world, and the W3DA gaze layout.
//!
//! Reference: NAVSIM's inputs as a planner sees them (`../shared/spec/gaze-metrics-and-data.md`
//! §4), W3DA's loader (§3.1) and the PDM scene format (`../shared/spec/pdm-scene-format.md`).
//!
//! Overview:
//! * [`PlanningSample`] is one token: image, command, ego status, history, future, labels;
//! * [`layout`] names the files of a split folder and reads one back ([`read_split`]),
//!   pairing samples with their PDM scenes (`focusdrive-pdm`'s [`Scene`](focusdrive_pdm::scene::Scene));
//! * [`w3da`] writes and reads the W3DA folder layout for gaze maps;
//! * [`focus`] lists the focus categories and reads, writes and applies reviewed focus
//!   labels (`focus_labels.jsonl`).
//!
//! ```
//! use focusdrive_data::layout::{parse_samples, samples_to_jsonl};
//! use focusdrive_data::sample::*;
//! use focusdrive_format::Waypoint;
//! let s = PlanningSample {
//!     token: "a1".into(), log_name: "log".into(), timestamp_us: 0,
//!     image: "images/a1.png".into(), image_width: 512, image_height: 288, intrinsics: None,
//!     driving_command: [0, 1, 0, 0], ego: EgoStatus { vx: 5.0, vy: 0.0, ax: 0.0, ay: 0.0 },
//!     history: vec![HistoryPose { t: 0.0, x: 0.0, y: 0.0, heading: 0.0 }],
//!     future: (1..=8).map(|k| Waypoint::new(2.5 * k as f64, 0.0, 0.0)).collect(),
//!     meta_action: None, focus: None, extra_foci: vec![], objects: vec![],
//! };
//! let back = parse_samples(&samples_to_jsonl(&[s.clone()]), "samples.jsonl".as_ref()).unwrap();
//! assert_eq!(back, vec![s]);
//! ```
#![deny(missing_docs)]

pub mod error;
pub mod focus;
pub mod layout;
pub mod sample;
pub mod w3da;

pub use error::DataError;
pub use layout::{read_split, Split};
pub use sample::PlanningSample;
