//! The FocusDrive gaze model and its training (paper Sec. 3.4, App. A.2).
//!
//! Read in order: [`data`] (W3DA frames → examples) → [`example`] (token layout, reference
//! choice) → [`model`] (Qwen3-VL + references + adapter, loss, prediction, export) →
//! [`train`] (the loop) → [`eval`] (Table 1 rows, centre-bias baseline).

pub mod data;
pub mod eval;
pub mod example;
pub mod model;
pub mod train;

pub use data::{list_frames, load_example, GazeExample, GazeFrame, GazeSource};
pub use eval::{
    centre_bias, evaluate, evaluate_with, table_row, EvalReport, FrameScores, Predictor,
};
pub use example::{encode_example, tokenizer_corpus, EncodedExample};
pub use model::{GazeModel, GazeModelConfig, LossTerms, CONFIG_FILE};
pub use train::{train_gaze, GazeTrainConfig, StepReport, TrainSummary};
