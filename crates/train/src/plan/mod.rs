//! The planning half of FocusDrive (paper Sec. 3.4, App. A.3): reference warm-up, planning SFT,
//! inference and NAVSIM evaluation.
//!
//! Read in order: [`data`] (a planning split) → [`encode`] (prompts and target completions per
//! variant) → [`task`] (warm-up and SFT as tasks of the one loop) → [`predict`] (greedy decoding
//! and parsing) → [`eval`] (PDMS / EPDMS tables in process) → [`grpo`] (reinforcement
//! fine-tuning with the PDMS reward, one more task of the loop).

pub mod data;
pub mod displacement;
pub mod encode;
pub mod eval;
pub mod grpo;
pub mod predict;
pub mod task;

pub use data::PlanSet;
pub use displacement::{displacement, Displacement};
pub use eval::{evaluate_plans, render_table, score_predictions, MethodRow, PlanEval, Rates};
pub use grpo::{
    Completion, GrpoEval, GrpoReport, GrpoSettings, GrpoTask, PdmReward, Reward, MAX_GROUP,
};
pub use predict::{predict, predict_image, DecodeSettings, ParseOutcome, PlanPrediction};
pub use task::{LmKind, LmReport, LmSettings, PlanEvalSet, PlanTask};
