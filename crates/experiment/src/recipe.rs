//! What an experiment runs: the world, the stages per variant, their budgets and the seeds.
//!
//! What it is: [`Recipe`], a typed description that the runner turns into training runs and
//! evaluations, and its two presets: [`Recipe::demo`] (one seed, the paper's two planners —
//! FocusDrive and the text-CoT baseline — through SFT and GRPO, and the gaze model) and
//! [`Recipe::reproduce`] (three seeds, every Table 5 variant as well). For every seed both the
//! world and the training runs are seeded with it. The budgets are demo budgets (tiny models
//! trained from noise for a few hundred steps), not the paper's; the GRPO rules (G's sampling
//! temperature 1.1, β, k3, the std < 0.05 skip, advantages, no clipping) are the library's
//! presets ([`focusdrive_train::plan::GrpoSettings`]), and a report says so.
//! What it is not: a hyper-parameter search: the budgets were set by hand from validation
//! runs (never from navtest), and a recipe never changes them between seeds.

use crate::error::{ExperimentError, Result};
use focusdrive_format::Variant;
use focusdrive_model::qwen3vl::{TinySpec, MAX_NEW_TOKENS};
use focusdrive_train::plan::MAX_GROUP;
use focusdrive_train::MAX_BATCH_SIZE;
use serde::{Deserialize, Serialize};

/// Text widths of a recipe's planner base.
const PLANNER_HIDDEN: std::ops::RangeInclusive<usize> = 8..=1024;
/// Decoder layers of a recipe's planner base.
const PLANNER_LAYERS: std::ops::RangeInclusive<usize> = 1..=16;

/// The synthetic world of each seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSettings {
    /// Scenes per seed (every `test_every`-th goes to navtest).
    pub scenes: u64,
    /// Every n-th scene goes to navtest.
    pub test_every: u64,
    /// Share of the scenes written as logs of consecutive frames (their later frames have a
    /// previous frame, so EPDMS's extended comfort EC is measured on them).
    pub log_share: f64,
    /// Frames per log.
    pub log_frames: usize,
}

/// The gaze stage (Table 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GazeStage {
    /// Epochs over the training frames.
    pub epochs: u64,
    /// Frames per optimiser step.
    pub batch_size: usize,
    /// The VLM's learning rate.
    pub lr_vlm: f64,
    /// The adapter's learning rate.
    pub lr_adapter: f64,
}

/// One planner of Tables 2–5: a completion format, whether it starts from its reference
/// warm-up, and whether GRPO follows its SFT.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerSpec {
    /// The report row of its SFT stage (its RFT row replaces `SFT` by `RFT`).
    pub row: String,
    /// The completion format.
    pub variant: Variant,
    /// Start from the reference warm-up (FocusDrive's for FocusDrive and Text-2D, the learned
    /// ID's own for the learned-ID control, as App. A.3.3 says).
    pub warmup: bool,
    /// Run GRPO from the SFT model.
    pub grpo: bool,
}

impl PlannerSpec {
    fn new(row: &str, variant: Variant, warmup: bool, grpo: bool) -> Self {
        Self {
            row: row.into(),
            variant,
            warmup,
            grpo,
        }
    }

    /// The report row of its RFT stage.
    pub fn rft_row(&self) -> String {
        self.row.replace("SFT", "RFT")
    }

    /// The folder-name part of this planner (`focusdrive-warmup`, `text-cot`, …).
    pub fn slug(&self) -> String {
        let mut s = self.variant.to_string().replace('_', "-");
        if self.warmup {
            s.push_str("-warmup");
        }
        s
    }
}

/// The planning stages (Tables 2–5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanStages {
    /// The planners, in the order they run.
    pub planners: Vec<PlannerSpec>,
    /// Reference warm-up epochs.
    pub warmup_epochs: u64,
    /// Planning SFT epochs.
    pub sft_epochs: u64,
    /// Text width of the planners' fresh tiny Qwen3-VL (the base every warm-up and SFT starts
    /// from; its vision tower and vocabulary are [`TinySpec`]'s defaults).
    pub planner_hidden: usize,
    /// Text decoder layers of that base.
    pub planner_layers: usize,
    /// The warm-up's and SFT's learning rate.
    pub lr: f64,
    /// The planners' frame size (the world's frames resized).
    pub frame: [u32; 2],
    /// Generated-token limit of the evaluations and the GRPO rollouts.
    pub max_new_tokens: usize,
    /// GRPO steps.
    pub grpo_steps: u64,
    /// Scenes (groups) per GRPO step, their losses averaged.
    pub grpo_scenes_per_step: usize,
    /// GRPO completions per scene G.
    pub grpo_group: usize,
    /// GRPO's learning rate.
    pub grpo_lr: f64,
    /// Training scenes decoded greedily before and after GRPO.
    pub grpo_eval_scenes: usize,
}

/// Everything an experiment runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recipe {
    /// `demo`, `reproduce`, or a user's name.
    pub name: String,
    /// The seeds: world `seed` and training seed `seed` for each.
    pub seeds: Vec<u64>,
    /// The world of each seed.
    pub world: WorldSettings,
    /// The gaze stage (`None`: no Table 1).
    pub gaze: Option<GazeStage>,
    /// The planning stages (`None`: no Tables 2–5).
    pub plan: Option<PlanStages>,
    /// Test frames and scenes drawn as overlays (first seed only).
    pub overlays: usize,
    /// Bootstrap replicates of the paired differences.
    pub bootstrap_replicates: usize,
}

impl Recipe {
    /// `focusdrive demo`: one seed, 200 single-frame scenes (40 navtest), the gaze model,
    /// FocusDrive and text CoT through SFT and GRPO.
    pub fn demo() -> Self {
        Self {
            name: "demo".into(),
            seeds: vec![0],
            // Single frames: in the world with logs the demo's SFT planners write degenerate
            // waypoints (history comfort 0 on every scene; docs/experiments.md), so the demo keeps
            // the world its figures have always come from; `reproduce` writes logs (EC measured).
            world: WorldSettings {
                scenes: 200,
                test_every: 5,
                log_share: 0.0,
                log_frames: 4,
            },
            gaze: Some(GazeStage {
                epochs: 3,
                batch_size: 1,
                lr_vlm: 1e-3,
                lr_adapter: 3e-3,
            }),
            plan: Some(PlanStages {
                planners: vec![
                    PlannerSpec::new(
                        crate::claims::rows::TEXT_COT_SFT,
                        Variant::TextCot,
                        false,
                        true,
                    ),
                    PlannerSpec::new(
                        crate::claims::rows::FOCUSDRIVE_SFT,
                        Variant::FocusDrive,
                        true,
                        true,
                    ),
                ],
                warmup_epochs: 1,
                sft_epochs: 2,
                planner_hidden: TinySpec::default().hidden,
                planner_layers: TinySpec::default().layers,
                lr: 1e-3,
                frame: [256, 144],
                max_new_tokens: 256,
                // Chosen on validation worlds (other world seeds, never navtest): at the old
                // 16 steps of one scene at lr 1e-4 GRPO lost 4.0 validation PDMS and the focus
                // spans; 32 steps of 2 scenes at 3e-5 were about neutral (docs/planner.md).
                grpo_steps: 32,
                grpo_scenes_per_step: 2,
                grpo_group: 8,
                grpo_lr: 3e-5,
                grpo_eval_scenes: 16,
            }),
            overlays: 4,
            bootstrap_replicates: 2000,
        }
    }

    /// `focusdrive reproduce`: three seeds of the demo's settings with every Table 5 variant (and
    /// multi-focus references, beyond the paper, from FocusDrive's warm-up), on
    /// worlds of 400 scenes with logs (a quarter of the scenes, so EC is measured) (80 navtest scenes per seed, 240 paired scenes per difference: the
    /// demo's 40 give paired intervals about ±2 EPDMS points wide, and the width shrinks with
    /// the square root of the scenes).
    pub fn reproduce() -> Self {
        use crate::claims::rows::*;
        let mut r = Self::demo();
        r.name = "reproduce".into();
        r.seeds = vec![0, 1, 2];
        r.world.scenes = 400;
        r.world.log_share = 0.25;
        if let Some(plan) = &mut r.plan {
            plan.planners = vec![
                PlannerSpec::new(TEXT_COT_SFT, Variant::TextCot, false, true),
                PlannerSpec::new(FOCUSDRIVE_SFT, Variant::FocusDrive, true, true),
                PlannerSpec::new(FOCUSDRIVE_NO_WARMUP, Variant::FocusDrive, false, false),
                PlannerSpec::new(TEXT_2D, Variant::Text2d, false, false),
                PlannerSpec::new(TEXT_2D_WARMUP, Variant::Text2d, true, false),
                PlannerSpec::new(LEARNED_ID, Variant::LearnedId, true, false),
                PlannerSpec::new(MULTI_FOCUS, Variant::MultiFocus, true, false),
            ];
        }
        r
    }

    /// Checks every setting before any work, naming the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &'static str, value: String, expected: &'static str| {
            Err(ExperimentError::Setting {
                field,
                value,
                expected,
            })
        };
        if self.seeds.is_empty() {
            return bad("seeds", "[]".into(), "at least one seed");
        }
        let mut seen = std::collections::BTreeSet::new();
        if let Some(s) = self.seeds.iter().find(|s| !seen.insert(**s)) {
            return bad("seeds", s.to_string(), "distinct seeds");
        }
        if !(5..=focusdrive_world::dataset::MAX_SCENES).contains(&self.world.scenes) {
            return bad(
                "world.scenes",
                self.world.scenes.to_string(),
                "at least 5 (so that navtest has a scene) and at most the world's limit",
            );
        }
        if self.world.test_every < 2 {
            return bad(
                "world.test_every",
                self.world.test_every.to_string(),
                "at least 2 (both splits need scenes)",
            );
        }
        if !(0.0..=1.0).contains(&self.world.log_share) {
            return bad(
                "world.log_share",
                self.world.log_share.to_string(),
                "in [0, 1]",
            );
        }
        if self.gaze.is_none() && self.plan.is_none() {
            return bad("gaze", "none".into(), "a gaze or a planning stage");
        }
        if let Some(g) = &self.gaze {
            if g.batch_size > MAX_BATCH_SIZE {
                return too_large("gaze.batch_size", g.batch_size, MAX_BATCH_SIZE);
            }
            if g.epochs == 0 || g.batch_size == 0 {
                return bad(
                    "gaze.epochs",
                    format!("{} (batch {})", g.epochs, g.batch_size),
                    "epochs and batch size of at least 1",
                );
            }
            positive_lr("gaze.lr_vlm", g.lr_vlm)?;
            positive_lr("gaze.lr_adapter", g.lr_adapter)?;
        }
        if let Some(p) = &self.plan {
            if p.planners.is_empty() {
                return bad("plan.planners", "[]".into(), "at least one planner");
            }
            let mut rows = std::collections::BTreeSet::new();
            for spec in &p.planners {
                if !rows.insert(spec.row.clone()) {
                    return bad("plan.planners", spec.row.clone(), "distinct rows");
                }
                if spec.grpo && !spec.row.contains("SFT") {
                    return bad(
                        "plan.planners.row",
                        spec.row.clone(),
                        "a row name with `SFT` (its RFT row replaces it)",
                    );
                }
            }
            for (field, v) in [
                ("plan.warmup_epochs", p.warmup_epochs),
                ("plan.sft_epochs", p.sft_epochs),
                ("plan.grpo_steps", p.grpo_steps),
            ] {
                if v == 0 {
                    return bad(field, "0".into(), "at least 1");
                }
            }
            if p.max_new_tokens == 0 || p.grpo_eval_scenes == 0 {
                return bad(
                    "plan.max_new_tokens",
                    format!("{} (eval scenes {})", p.max_new_tokens, p.grpo_eval_scenes),
                    "at least 1",
                );
            }
            if p.grpo_scenes_per_step == 0 {
                return bad("plan.grpo_scenes_per_step", "0".into(), "at least 1");
            }
            if p.grpo_group < 2 {
                return bad(
                    "plan.grpo_group",
                    p.grpo_group.to_string(),
                    "at least 2 (advantages need a group)",
                );
            }
            // The counts that size allocations, bounded here as well so that a recipe over a
            // bound is refused before its first stage, not when the stage that uses it starts.
            for (field, v, max) in [
                ("plan.max_new_tokens", p.max_new_tokens, MAX_NEW_TOKENS),
                ("plan.grpo_group", p.grpo_group, MAX_GROUP),
            ] {
                if v > max {
                    return too_large(field, v, max);
                }
            }
            for (field, v, range) in [
                ("plan.planner_hidden", p.planner_hidden, PLANNER_HIDDEN),
                ("plan.planner_layers", p.planner_layers, PLANNER_LAYERS),
            ] {
                if !range.contains(&v) {
                    return bad(
                        field,
                        v.to_string(),
                        "within the planner sizes a CPU run trains (width 8..=1024, 1..=16 layers)",
                    );
                }
            }
            positive_lr("plan.lr", p.lr)?;
            positive_lr("plan.grpo_lr", p.grpo_lr)?;
        }
        Ok(())
    }
}

fn positive_lr(field: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ExperimentError::Setting {
            field,
            value: v.to_string(),
            expected: "a finite learning rate > 0",
        })
    }
}

fn too_large(field: &'static str, v: usize, max: usize) -> Result<()> {
    Err(ExperimentError::Setting {
        field,
        value: format!("{v} (the library's bound is {max})"),
        expected: "a count within the bound of the stage that uses it",
    })
}
