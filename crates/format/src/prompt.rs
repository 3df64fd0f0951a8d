//! Prompts of the planning and gaze tasks.
//!
//! What it is: the user messages of App. A.3.2 (planning) and App. A.2.2 (gaze), word for
//! word as the paper prints them, plus the two ablation prompts the paper describes but
//! does not print (Text-2D and text-CoT) and the multi-focus prompt beyond the paper (their
//! wording is ours and says so below).
//! `<image>` ([`IMAGE_PLACEHOLDER`]) marks where the chat template puts the image; the
//! line breaks are those of the paper's box.
//! What it is not: the chat template (system/user/assistant markers belong to the model crate).

use crate::command::DrivingCommand;
use crate::ego::EgoDynamics;
use crate::variant::Variant;

/// The image placeholder of the paper's prompts.
pub const IMAGE_PLACEHOLDER: &str = "<image>";

/// The part of the planning prompt after `{ego_state_text}` that describes the output
/// (App. A.3.2), shared by every planning variant.
const ANSWER_INSTRUCTIONS: &str = "For the content in <answer></answer>, Only generate the predicted future waypoints in pure text format:\n\
[x_1, y_1, heading_1], [x_2, y_2, heading_2], ..., [x_8, y_8, heading_8].\n\
Output exactly 8 waypoints in the format [x, y, heading], with numbers in decimal form and exactly 2 digits after the decimal point. Separate waypoints using comma. Do not include extra text, brackets, or invalid values. The output must strictly follow this structure.";

/// The planning user message (App. A.3.2) for `command` and `ego`. FocusDrive and the
/// learned reference-ID control share the paper's printed prompt (their completions are the
/// same text); Text-2D and text-CoT have prompts of ours.
pub fn planning_prompt(command: DrivingCommand, ego: &EgoDynamics, variant: Variant) -> String {
    let head = format!(
        "{IMAGE_PLACEHOLDER} is the front view. Command: {}. {}\n",
        command.text(),
        ego.text()
    );
    let reasoning = match variant {
        Variant::FocusDrive | Variant::LearnedId => "Before the trajectory, output a required <plan>Ego should ...</plan> inside <think></think>. When a safety-critical object needs attention, prepend <focus>Ego should focus on the object <|VRT_n|>.</focus> with exactly one VRT reference. Do not emit a focus slot otherwise. Output the predicted trajectory in <answer></answer>.\n",
        // Ours: the paper says Text-2D "expresses the selected location as ordinary text
        // coordinates" and does not print its prompt.
        Variant::Text2d => "Before the trajectory, output a required <plan>Ego should ...</plan> inside <think></think>. When a safety-critical object needs attention, prepend <focus>Ego should focus on the object at (x, y).</focus> with its normalised image location, x and y in [0, 1] with 2 decimals. Do not emit a focus slot otherwise. Output the predicted trajectory in <answer></answer>.\n",
        // Ours, beyond the paper: FocusDrive's instruction with one span per object, the most
        // critical first; the count is the labels' (the world's `max_foci`), not the prompt's.
        Variant::MultiFocus => "Before the trajectory, output a required <plan>Ego should ...</plan> inside <think></think>. When safety-critical objects need attention, prepend one <focus>Ego should focus on the object <|VRT_n|>.</focus> for each, the most critical first, each with exactly one VRT reference. Do not emit a focus slot otherwise. Output the predicted trajectory in <answer></answer>.\n",
        // Ours: the text-CoT baseline reasons in language only, with no focus slot.
        Variant::TextCot => "Before the trajectory, output a required <plan>Ego should ...</plan> inside <think></think>. Output the predicted trajectory in <answer></answer>.\n",
    };
    format!("{head}{reasoning}{ANSWER_INSTRUCTIONS}")
}

/// The gaze user message (App. A.2.2) for a scenario description `scene`.
pub fn gaze_prompt(scene: &str) -> String {
    format!(
        "{IMAGE_PLACEHOLDER} is the front view. {scene} You are the driver. Locate your primary attention focus: when a safety-critical object needs attention, output <focus>Ego should focus on the object <|VRT_n|>.</focus> with exactly one VRT reference, then output the attention explanation inside <plan></plan>."
    )
}

/// The reference warm-up user message (ours: the paper describes the warm-up target but
/// prints no prompt).
pub fn warmup_prompt() -> String {
    format!(
        "{IMAGE_PLACEHOLDER} is the front view. Describe the relevant objects, each with its relative position and one VRT reference <|VRT_n|>."
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planning_prompt_matches_paper_box() {
        let ego = EgoDynamics {
            vx: 5.0,
            vy: 0.0,
            ax: -0.5,
            ay: 0.0,
        };
        let p = planning_prompt(DrivingCommand::GoStraight, &ego, Variant::FocusDrive);
        let expected = "<image> is the front view. Command: go straight. Velocity: 5.00 m/s forward, 0.00 m/s left. Acceleration: -0.50 m/s^2 forward, 0.00 m/s^2 left.
Before the trajectory, output a required <plan>Ego should ...</plan> inside <think></think>. When a safety-critical object needs attention, prepend <focus>Ego should focus on the object <|VRT_n|>.</focus> with exactly one VRT reference. Do not emit a focus slot otherwise. Output the predicted trajectory in <answer></answer>.
For the content in <answer></answer>, Only generate the predicted future waypoints in pure text format:
[x_1, y_1, heading_1], [x_2, y_2, heading_2], ..., [x_8, y_8, heading_8].
Output exactly 8 waypoints in the format [x, y, heading], with numbers in decimal form and exactly 2 digits after the decimal point. Separate waypoints using comma. Do not include extra text, brackets, or invalid values. The output must strictly follow this structure.";
        assert_eq!(p, expected);
        let learned = planning_prompt(DrivingCommand::GoStraight, &ego, Variant::LearnedId);
        assert_eq!(learned, expected);
        let multi = planning_prompt(DrivingCommand::GoStraight, &ego, Variant::MultiFocus);
        assert_eq!(
            multi,
            expected.replace(
                "When a safety-critical object needs attention, prepend <focus>Ego should focus on the object <|VRT_n|>.</focus> with exactly one VRT reference.",
                "When safety-critical objects need attention, prepend one <focus>Ego should focus on the object <|VRT_n|>.</focus> for each, the most critical first, each with exactly one VRT reference."
            )
        );
        assert_ne!(multi, expected);
    }

    #[test]
    fn gaze_prompt_matches_paper_box() {
        assert_eq!(
            gaze_prompt("A rainy urban street."),
            "<image> is the front view. A rainy urban street. You are the driver. Locate your primary attention focus: when a safety-critical object needs attention, output <focus>Ego should focus on the object <|VRT_n|>.</focus> with exactly one VRT reference, then output the attention explanation inside <plan></plan>."
        );
    }
}
