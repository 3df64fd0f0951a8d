//! The FocusDrive gaze model's task (paper Sec. 3.4, App. A.2): data, encoding, loss,
//! inference and the Table-1 evaluation.
//!
//! Read in order: [`data`] (W3DA frames → examples) → [`example`] (token layout, reference
//! choice) → [`task`] (the loss and parameter groups of the training loop) → [`predict`]
//! (heatmap, explanation) → [`eval`] (Table 1 rows, centre-bias baseline); [`overlay`] draws
//! the maps for people.

pub mod data;
pub mod eval;
pub mod example;
pub mod overlay;
pub mod predict;
pub mod task;

pub use data::{
    list_frames, load_example, scan_frames, FrameScan, GazeExample, GazeFrame, GazeSource,
};
pub use eval::{
    centre_bias, evaluate, evaluate_with, table_row, EvalReport, FrameScores, Predictor,
};
pub use example::{encode_example, tokenizer_corpus, EncodedGaze};
pub use overlay::{gaze_levels, gaze_overlay, OverlayScale};
pub use predict::{explain, predict};
pub use task::{GazeEvalSet, GazeLossTerms, GazeSettings, GazeTask};
