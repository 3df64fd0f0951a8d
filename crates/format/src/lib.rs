//! The FocusDrive text protocol: prompts, completions, visual references, waypoint text,
//! meta-actions and patch grids.
//!
//! Reference: the paper's appendix (`../shared/paper/focusdrive.tex`, App. A.1 patch
//! mapping, A.2.2 gaze formats, A.3.2 planning formats), NAVSIM's command order and frames
//! (`../shared/spec/gaze-metrics-and-data.md` §4) and Qwen3-VL's `smart_resize`
//! (`../shared/spec/qwen3vl-padt.md` §2).
//!
//! Overview:
//! * [`DrivingCommand`] and [`EgoDynamics`] fill the planning prompt ([`planning_prompt`]);
//!   [`gaze_prompt`] is the gaze task's user message;
//! * [`PlanningCompletion`] (with an optional [`Focus`], and for multi-focus further ones) is
//!   the planning target; the gaze, warm-up, Text-2D and text-CoT targets sit beside it in
//!   [`completion`];
//! * [`parse_planning`] reads any text back, never panicking, padding short answers
//!   ([`parse_foci`] reads every focus span);
//! * [`MetaAction`] labels a future trajectory with a speed and a direction action;
//! * [`PatchGrid`] maps locations and boxes to merged cells (`<|VRT_n|>`) and back.
//!
//! ```
//! use focusdrive_format::*;
//! let grid = PatchGrid::for_image(1920, 1080).unwrap();
//! assert_eq!((grid.rows, grid.cols), (34, 60));
//! let cell = grid.cell_of_normalised(0.5, 0.5).unwrap();
//! let future: Vec<Waypoint> = (1..=8).map(|k| Waypoint::new(4.0 * k as f64, 0.0, 0.0)).collect();
//! let plan = MetaAction::from_future(&future).unwrap().plan_text();
//! let completion = PlanningCompletion {
//!     focus: Some(Focus { description: "red traffic light".into(), target: FocusTarget::Reference(cell) }),
//!     extra_foci: Vec::new(),
//!     plan,
//!     waypoints: future.clone(),
//! };
//! let parsed = parse_planning(&completion.text()).unwrap();
//! assert_eq!(parsed.waypoints, future);
//! assert_eq!(parsed.focus.unwrap().target, Some(FocusTarget::Reference(cell)));
//! ```
#![deny(missing_docs)]

pub mod command;
pub mod completion;
pub mod ego;
pub mod error;
pub mod grid;
pub mod meta_action;
pub mod parse;
pub mod prompt;
pub mod variant;
pub mod vrt;
pub mod waypoint;

pub use command::DrivingCommand;
pub use completion::{
    gaze_completion, warmup_completion, Focus, FocusTarget, PlanningCompletion, WarmupObject,
    GAZE_SCAFFOLD,
};
pub use ego::EgoDynamics;
pub use error::FormatError;
pub use grid::{PatchGrid, PixelBox};
pub use meta_action::{DirectionAction, MetaAction, SpeedAction};
pub use parse::{
    parse_foci, parse_focus, parse_planning, parse_warmup, parse_waypoints, ParsedCompletion,
    ParsedFocus,
};
pub use prompt::{gaze_prompt, planning_prompt, warmup_prompt};
pub use variant::Variant;
pub use vrt::{find_vrt, vrt_token};
pub use waypoint::{waypoints_text, Waypoint, NUM_WAYPOINTS};
