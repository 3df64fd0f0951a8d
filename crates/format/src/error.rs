//! Errors of the text protocol.

use thiserror::Error;

/// What went wrong while formatting or parsing FocusDrive text.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FormatError {
    /// A command index outside `0..4`.
    #[error("driving command index {index} out of range; expected 0 (turn left), 1 (go straight), 2 (turn right) or 3 (unknown)")]
    CommandIndex {
        /// The index seen.
        index: usize,
    },
    /// A `driving_command` that is not a 4-element one-hot.
    #[error("driving command {values:?} is not a 4-element one-hot vector [turn left, go straight, turn right, unknown]")]
    OneHot {
        /// The values seen.
        values: Vec<f64>,
    },
    /// An unknown command text.
    #[error("unknown driving command `{text}`; expected one of `turn left`, `go straight`, `turn right`, `unknown`")]
    CommandText {
        /// The text seen.
        text: String,
    },
    /// A completion without an `<answer>` span.
    #[error("completion has no `<answer>` span")]
    MissingAnswer,
    /// An `<answer>` span in which not one `[x, y, heading]` waypoint could be read.
    #[error("`<answer>` holds no complete `[x, y, heading]` waypoint: `{answer}`")]
    NoWaypoint {
        /// The answer text (truncated to 120 characters).
        answer: String,
    },
    /// An image too small or too elongated for the Qwen-VL processor.
    #[error("image {width}x{height} cannot be processed: {reason}")]
    ImageSize {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// Why (the processor's rule).
        reason: &'static str,
    },
    /// A location or box outside the image.
    #[error(
        "location ({x}, {y}) lies outside the image; expected normalised coordinates in [0, 1]"
    )]
    Location {
        /// Normalised x seen.
        x: f64,
        /// Normalised y seen.
        y: f64,
    },
    /// A cell index outside the grid.
    #[error("cell {cell} outside a {rows}x{cols} grid")]
    Cell {
        /// The cell seen.
        cell: u32,
        /// Grid rows.
        rows: u32,
        /// Grid columns.
        cols: u32,
    },
    /// A trajectory with too few poses for a meta-action.
    #[error("meta-action needs at least 2 future poses, got {count}")]
    ShortTrajectory {
        /// Number of poses seen.
        count: usize,
    },
}
