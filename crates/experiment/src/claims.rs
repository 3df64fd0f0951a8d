//! The paper's claims as testable comparisons, and their verdicts.
//!
//! What it is: one [`ClaimSpec`] per comparison the paper draws in its planning tables
//! (Tables 4 and 5, Sec. 4) and its gaze table (Table 1 against the centre-bias baseline that
//! every saliency benchmark reports), each naming the two report rows it compares, the metric
//! and the paper's difference; [`verdict`] reads the paired interval of our difference: it
//! *holds* when the whole 95 % interval is above 0, is *reversed* when it is below 0, and is
//! *not resolved* when it contains 0 (or when there is no interval, e.g. one scene).
//! What it is not: a significance test with multiple-comparison correction; each row stands
//! alone, as the paper's table rows do.

use crate::stats::Interval;
use serde::{Deserialize, Serialize};

/// What our interval says about a claim.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The whole interval is on the paper's side of 0.
    Holds,
    /// The whole interval is on the other side.
    Reversed,
    /// The interval contains 0, or there is none.
    NotResolved,
}

impl Verdict {
    /// The word printed in the claims table.
    pub fn word(self) -> &'static str {
        match self {
            Verdict::Holds => "holds",
            Verdict::Reversed => "reversed",
            Verdict::NotResolved => "not resolved",
        }
    }
}

/// The verdict on "the difference is > 0" from its interval.
pub fn verdict(diff: &Interval) -> Verdict {
    if !diff.has_interval() {
        Verdict::NotResolved
    } else if diff.lo > 0.0 {
        Verdict::Holds
    } else if diff.hi < 0.0 {
        Verdict::Reversed
    } else {
        Verdict::NotResolved
    }
}

/// Which per-scene score a claim compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// PDMS (NAVSIM v1.1), per scene.
    Pdms,
    /// EPDMS (NAVSIM v2), per scene.
    Epdms,
    /// Gaze CC, per test frame.
    GazeCc,
}

impl Metric {
    /// The column name printed.
    pub fn label(self) -> &'static str {
        match self {
            Metric::Pdms => "PDMS",
            Metric::Epdms => "EPDMS",
            Metric::GazeCc => "CC",
        }
    }
}

/// One claim: `better` beats `worse` on `metric` by `paper` points (the paper's tables, in
/// per cent; `None` where the paper gives no number).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClaimSpec {
    /// What the paper says, in words.
    pub claim: String,
    /// The report row expected to be higher.
    pub better: String,
    /// The report row expected to be lower.
    pub worse: String,
    /// The compared score.
    pub metric: Metric,
    /// The paper's difference in points (scores × 100).
    pub paper: Option<f64>,
}

fn claim(claim: &str, better: &str, worse: &str, metric: Metric, paper: f64) -> ClaimSpec {
    ClaimSpec {
        claim: claim.into(),
        better: better.into(),
        worse: worse.into(),
        metric,
        paper: Some(paper),
    }
}

/// The report rows' names (shared with the runner).
pub mod rows {
    /// Text-CoT SFT.
    pub const TEXT_COT_SFT: &str = "Text CoT SFT";
    /// Text-CoT RFT.
    pub const TEXT_COT_RFT: &str = "Text CoT RFT";
    /// FocusDrive (warm-up → SFT).
    pub const FOCUSDRIVE_SFT: &str = "FocusDrive SFT";
    /// FocusDrive (warm-up → SFT → GRPO).
    pub const FOCUSDRIVE_RFT: &str = "FocusDrive RFT";
    /// FocusDrive SFT without the reference warm-up.
    pub const FOCUSDRIVE_NO_WARMUP: &str = "FocusDrive, no warm-up, SFT";
    /// Text-2D SFT from the base model.
    pub const TEXT_2D: &str = "Text-2D SFT";
    /// Text-2D SFT from the reference warm-up.
    pub const TEXT_2D_WARMUP: &str = "Text-2D, warm-up, SFT";
    /// Learned reference-ID (its own warm-up → SFT).
    pub const LEARNED_ID: &str = "Learned ID, warm-up, SFT";
    /// Multi-focus references (beyond the paper), from FocusDrive's warm-up.
    pub const MULTI_FOCUS: &str = "Multi-focus, warm-up, SFT";
    /// The gaze model.
    pub const GAZE_MODEL: &str = "FocusDrive gaze";
    /// The centre-bias baseline.
    pub const CENTRE_BIAS: &str = "Centre bias";
}

/// Every claim of the paper that a report can test, in the order printed; a claim whose rows
/// the report lacks (a recipe without those variants) is left out by the runner.
pub fn paper_claims() -> Vec<ClaimSpec> {
    use rows::*;
    let mut all = Vec::new();
    for (metric, sft, rft, fd_gain, cot_gain) in [
        (Metric::Pdms, 1.3, 0.9, 2.2, 2.6),
        (Metric::Epdms, 1.4, 1.0, 2.0, 2.4),
    ] {
        all.push(claim(
            "FocusDrive > text CoT (SFT, Table 4)",
            FOCUSDRIVE_SFT,
            TEXT_COT_SFT,
            metric,
            sft,
        ));
        all.push(claim(
            "FocusDrive > text CoT (RFT, Table 4)",
            FOCUSDRIVE_RFT,
            TEXT_COT_RFT,
            metric,
            rft,
        ));
        all.push(claim(
            "RFT > SFT, FocusDrive (Tables 2–4)",
            FOCUSDRIVE_RFT,
            FOCUSDRIVE_SFT,
            metric,
            fd_gain,
        ));
        all.push(claim(
            "RFT > SFT, text CoT (Table 4)",
            TEXT_COT_RFT,
            TEXT_COT_SFT,
            metric,
            cot_gain,
        ));
    }
    for (metric, no_warm, warm, warmup, proto, text2d) in [
        (Metric::Pdms, 0.4, 0.6, 0.3, 0.3, 0.6),
        (Metric::Epdms, 0.4, 0.6, 0.2, 0.3, 0.8),
    ] {
        all.push(claim(
            "patch references > Text-2D, no warm-up (Table 5)",
            FOCUSDRIVE_NO_WARMUP,
            TEXT_2D,
            metric,
            no_warm,
        ));
        all.push(claim(
            "patch references > Text-2D, with warm-up (Table 5)",
            FOCUSDRIVE_SFT,
            TEXT_2D_WARMUP,
            metric,
            warm,
        ));
        all.push(claim(
            "reference warm-up helps FocusDrive (Table 5)",
            FOCUSDRIVE_SFT,
            FOCUSDRIVE_NO_WARMUP,
            metric,
            warmup,
        ));
        all.push(claim(
            "patch prototype > learned reference ID (Table 5)",
            FOCUSDRIVE_SFT,
            LEARNED_ID,
            metric,
            proto,
        ));
        all.push(claim(
            "Text-2D > text CoT (Sec. 4, Table 5 vs 4)",
            TEXT_2D,
            TEXT_COT_SFT,
            metric,
            text2d,
        ));
    }
    for metric in [Metric::Pdms, Metric::Epdms] {
        all.push(ClaimSpec {
            claim: "multi-focus > single focus (beyond the paper)".into(),
            better: MULTI_FOCUS.into(),
            worse: FOCUSDRIVE_SFT.into(),
            metric,
            paper: None,
        });
    }
    all.push(ClaimSpec {
        claim: "gaze model > centre bias (Table 1)".into(),
        better: GAZE_MODEL.into(),
        worse: CENTRE_BIAS.into(),
        metric: Metric::GazeCc,
        paper: None,
    });
    all
}
