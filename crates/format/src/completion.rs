//! Assistant completions: planning, gaze, reference warm-up and the ablation variants.
//!
//! What it is: the target texts of App. A.3.2 (planning), App. A.2.2 (gaze) and the
//! warm-up / Text-2D / text-CoT targets that Sec. 3.4.1 and App. A.3.3 describe:
//!
//! * planning: `<think>[<focus>Ego should focus on the {description} <|VRT_j|>.</focus>]<plan>{plan}</plan></think>\n<answer>{waypoints}</answer>`;
//! * Text-2D: the focus as `Ego should focus on the {description} at ({x}, {y}).` with
//!   normalised image coordinates, 2 decimals (wording ours; the paper prints none);
//! * text-CoT: the same completion without a focus span;
//! * multi-focus (beyond the paper): the planning completion with one FocusDrive span per
//!   focus, most relevant first, back to back:
//!   `<think><focus>… <|VRT_i|>.</focus><focus>… <|VRT_j|>.</focus><plan>…` (wording ours: each
//!   span is the paper's, so single focus reads exactly as FocusDrive);
//! * gaze training: `<think><focus>Ego should focus on the safety-critical object <|VRT_j|>.</focus><plan>{explanation}</plan></think>`,
//!   and the test scaffold, which ends with a space;
//! * warm-up: objects `There is a {description}, {relative position} <|VRT_k|>.` joined by
//!   spaces, no plan, no waypoints (wording ours; the paper says only that each warm-up
//!   completion holds several descriptions with relative position and their references).
//!
//! What it is not: the parser ([`crate::parse`]) or the chat template.

use crate::vrt::vrt_token;
use crate::waypoint::{fmt2, waypoints_text, Waypoint};
use serde::{Deserialize, Serialize};

/// The gaze test scaffold (App. A.2.2); it ends with a space, right before the reference.
pub const GAZE_SCAFFOLD: &str = "<think><focus>Ego should focus on the safety-critical object ";

/// Where a focus span points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FocusTarget {
    /// A visual-reference token: the merged-cell index, row-major.
    Reference(u32),
    /// Text-2D: normalised image coordinates (0 left / top, 1 right / bottom).
    Text2D {
        /// Normalised x.
        x: f64,
        /// Normalised y.
        y: f64,
    },
}

/// A focus span: what the ego attends to and where it is in the image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Focus {
    /// The object description, e.g. `red traffic light` (printed after "focus on the ").
    pub description: String,
    /// Where it is.
    pub target: FocusTarget,
}

impl Focus {
    /// The `<focus>…</focus>` span.
    pub fn text(&self) -> String {
        let target = match self.target {
            FocusTarget::Reference(j) => format!(" {}", vrt_token(j)),
            FocusTarget::Text2D { x, y } => format!(" at ({}, {})", fmt2(x), fmt2(y)),
        };
        format!(
            "<focus>Ego should focus on the {}{target}.</focus>",
            self.description
        )
    }
}

/// A planning completion: optional focus (multi-focus: further foci after it), the plan
/// sentence and the waypoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanningCompletion {
    /// The focus span, when the scene is focus-annotated (never for text-CoT); with
    /// multi-focus the most relevant one.
    pub focus: Option<Focus>,
    /// Multi-focus only: the further focus spans, in order, after [`Self::focus`] (empty for
    /// every single-focus variant, and then not serialised).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra_foci: Vec<Focus>,
    /// The plan sentence, e.g. `Ego should slow down and go straight.`
    pub plan: String,
    /// Ego-frame waypoints (normally 8).
    pub waypoints: Vec<Waypoint>,
}

impl PlanningCompletion {
    /// Every focus in order: [`Self::focus`], then [`Self::extra_foci`].
    pub fn foci(&self) -> impl Iterator<Item = &Focus> {
        self.focus.iter().chain(&self.extra_foci)
    }

    /// The completion text, its focus spans in [`Self::foci`] order.
    pub fn text(&self) -> String {
        let focus: String = self.foci().map(Focus::text).collect();
        format!(
            "<think>{focus}<plan>{}</plan></think>\n<answer>{}</answer>",
            self.plan,
            waypoints_text(&self.waypoints)
        )
    }

    /// The text-CoT baseline target: the same plan and waypoints, no focus span.
    pub fn text_cot(&self) -> String {
        Self {
            focus: None,
            extra_foci: Vec::new(),
            ..self.clone()
        }
        .text()
    }
}

/// The gaze training completion (App. A.2.2) with reference `cell` and `explanation`.
pub fn gaze_completion(cell: u32, explanation: &str) -> String {
    format!(
        "<think><focus>Ego should focus on the safety-critical object {}.</focus><plan>{explanation}</plan></think>",
        vrt_token(cell)
    )
}

/// One object of a warm-up completion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WarmupObject {
    /// What it is, e.g. `white car` (no comma: the comma ends the description).
    pub description: String,
    /// Where it is relative to the ego, e.g. `ahead in the ego lane, 18 m away`.
    pub relative_position: String,
    /// Its merged-cell reference.
    pub reference: u32,
}

/// The reference warm-up completion: every object with its relative position and reference.
pub fn warmup_completion(objects: &[WarmupObject]) -> String {
    objects
        .iter()
        .map(|o| {
            format!(
                "There is a {}, {} {}.",
                o.description,
                o.relative_position,
                vrt_token(o.reference)
            )
        })
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planning_completion_text() {
        let c = PlanningCompletion {
            focus: Some(Focus {
                description: "red traffic light".into(),
                target: FocusTarget::Reference(812),
            }),
            extra_foci: Vec::new(),
            plan: "Ego should slow down and go straight.".into(),
            waypoints: vec![
                Waypoint::new(2.5, 0.0, 0.0),
                Waypoint::new(4.75, -0.125, -0.02),
            ],
        };
        assert_eq!(
            c.text(),
            "<think><focus>Ego should focus on the red traffic light <|VRT_812|>.</focus><plan>Ego should slow down and go straight.</plan></think>\n<answer>[2.50, 0.00, 0.00], [4.75, -0.12, -0.02]</answer>"
        );
        assert_eq!(
            c.text_cot(),
            "<think><plan>Ego should slow down and go straight.</plan></think>\n<answer>[2.50, 0.00, 0.00], [4.75, -0.12, -0.02]</answer>"
        );
    }

    #[test]
    fn multi_focus_text() {
        let span = |description: &str, j| Focus {
            description: description.into(),
            target: FocusTarget::Reference(j),
        };
        let mut c = PlanningCompletion {
            focus: Some(span("red traffic light", 812)),
            extra_foci: vec![span("white car", 40)],
            plan: "Ego should stop.".into(),
            waypoints: vec![Waypoint::new(1.0, 0.0, 0.0)],
        };
        assert_eq!(
            c.text(),
            "<think><focus>Ego should focus on the red traffic light <|VRT_812|>.</focus><focus>Ego should focus on the white car <|VRT_40|>.</focus><plan>Ego should stop.</plan></think>\n<answer>[1.00, 0.00, 0.00]</answer>"
        );
        assert_eq!(
            c.text_cot(),
            "<think><plan>Ego should stop.</plan></think>\n<answer>[1.00, 0.00, 0.00]</answer>"
        );
        c.extra_foci.clear();
        assert_eq!(
            c.text(),
            "<think><focus>Ego should focus on the red traffic light <|VRT_812|>.</focus><plan>Ego should stop.</plan></think>\n<answer>[1.00, 0.00, 0.00]</answer>",
            "one focus reads as FocusDrive"
        );
    }

    #[test]
    fn gaze_texts() {
        assert_eq!(
            gaze_completion(5, "A pedestrian crosses."),
            "<think><focus>Ego should focus on the safety-critical object <|VRT_5|>.</focus><plan>A pedestrian crosses.</plan></think>"
        );
        assert!(GAZE_SCAFFOLD.ends_with("object "));
        assert!(gaze_completion(5, "x").starts_with(GAZE_SCAFFOLD));
    }

    #[test]
    fn text2d_focus() {
        let f = Focus {
            description: "cyclist".into(),
            target: FocusTarget::Text2D { x: 0.5, y: 0.255 },
        };
        assert_eq!(
            f.text(),
            "<focus>Ego should focus on the cyclist at (0.50, 0.26).</focus>"
        );
    }
}
