//! The four completion formats of the paper's planner and its ablations, and one beyond the
//! paper, as one enum.
//!
//! What it is: FocusDrive (a focus span with a `<|VRT_n|>` reference whose input embedding is
//! the image's patch prototype), the learned reference-ID control (the same text; the
//! reference's input embedding is a learned row shared across images, App. A.3.2 "Learned
//! reference-ID control"), Text-2D (the focus location as normalised text coordinates) and the
//! text-CoT baseline (plan and waypoints only). Paper Sec. 4.3, Tables 4–5. Beyond the paper,
//! multi-focus: FocusDrive's spans and references, but as many spans as the sample has ordered
//! focus labels (the paper's closing "future work will examine whether multiple explicit
//! references help in more complex interactions"); K, the most spans, is a setting of the
//! labels (the world's `max_foci`, default 2), and single focus stays the paper's default. Every part of the
//! system that depends on the format — the prompt, the completion, whether the model has a
//! reference head, how a reference embeds — asks this enum.
//! What it is not: the prompt or completion text themselves ([`crate::prompt`],
//! [`crate::completion`]).

use serde::{Deserialize, Serialize};

/// Which planner (or gaze model) format a model is trained and run with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// FocusDrive: optional focus span with one `<|VRT_n|>` reference embedded as its patch
    /// prototype (PaDT).
    #[serde(rename = "focusdrive")]
    FocusDrive,
    /// Learned reference-ID control: FocusDrive's text, but a reference's input embedding is a
    /// learned table row shared across images (its output logit is still prototype-based).
    LearnedId,
    /// Text-2D control: the focus location as normalised text coordinates, no references.
    #[serde(rename = "text_2d")]
    Text2d,
    /// Text-CoT baseline: plan and waypoints, no focus span.
    TextCot,
    /// Multi-focus (beyond the paper): one FocusDrive focus span, with its prototype-embedded
    /// `<|VRT_n|>`, per ordered focus label of the sample, the most relevant first.
    MultiFocus,
}

impl Variant {
    /// Every variant of the paper's tables, in their order (multi-focus is not one of them).
    pub const ALL: [Variant; 4] = [
        Variant::TextCot,
        Variant::Text2d,
        Variant::LearnedId,
        Variant::FocusDrive,
    ];

    /// The variants beyond the paper.
    pub const BEYOND_PAPER: [Variant; 1] = [Variant::MultiFocus];

    /// Whether completions carry `<|VRT_n|>` references (and the model a reference head).
    pub fn has_references(self) -> bool {
        matches!(
            self,
            Variant::FocusDrive | Variant::LearnedId | Variant::MultiFocus
        )
    }

    /// Whether a reference's input embedding is a learned table row.
    pub fn learned_ids(self) -> bool {
        self == Variant::LearnedId
    }

    /// Whether completions may carry a focus span at all (all but text-CoT).
    pub fn has_focus(self) -> bool {
        self != Variant::TextCot
    }

    /// Whether completions may carry more than one focus span (multi-focus).
    pub fn multi_focus(self) -> bool {
        self == Variant::MultiFocus
    }

    /// The name used in files and on the command line (`focusdrive`, `learned-id`, `text-2d`,
    /// `text-cot`, `multi-focus`).
    pub fn name(self) -> &'static str {
        match self {
            Variant::FocusDrive => "focusdrive",
            Variant::LearnedId => "learned-id",
            Variant::Text2d => "text-2d",
            Variant::TextCot => "text-cot",
            Variant::MultiFocus => "multi-focus",
        }
    }

    /// The row label of the paper's tables.
    pub fn label(self) -> &'static str {
        match self {
            Variant::FocusDrive => "FocusDrive",
            Variant::LearnedId => "Learned reference-ID",
            Variant::Text2d => "Text-2D",
            Variant::TextCot => "Text CoT",
            Variant::MultiFocus => "Multi-focus",
        }
    }
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serde_names_are_stable() {
        let names: Vec<String> = Variant::ALL
            .iter()
            .map(|v| serde_json::to_string(v).unwrap())
            .collect();
        assert_eq!(
            names,
            [
                "\"text_cot\"",
                "\"text_2d\"",
                "\"learned_id\"",
                "\"focusdrive\""
            ]
        );
        for v in Variant::ALL {
            let back: Variant = serde_json::from_str(&serde_json::to_string(&v).unwrap()).unwrap();
            assert_eq!(back, v);
        }
        let multi = Variant::MultiFocus;
        assert_eq!(serde_json::to_string(&multi).unwrap(), "\"multi_focus\"");
        assert_eq!(
            (multi.name(), multi.label()),
            ("multi-focus", "Multi-focus")
        );
        let back: Variant = serde_json::from_str("\"multi_focus\"").unwrap();
        assert_eq!(back, multi);
        assert!(
            !Variant::ALL.contains(&multi),
            "the paper's tables stay four rows"
        );
    }

    #[test]
    fn only_reference_variants_have_references() {
        assert!(Variant::FocusDrive.has_references() && Variant::LearnedId.has_references());
        assert!(!Variant::Text2d.has_references() && !Variant::TextCot.has_references());
        assert!(!Variant::TextCot.has_focus() && Variant::Text2d.has_focus());
        let multi = Variant::MultiFocus;
        assert!(multi.has_references() && multi.has_focus() && !multi.learned_ids());
        assert!(Variant::ALL.iter().all(|v| !v.multi_focus()) && multi.multi_focus());
    }
}
