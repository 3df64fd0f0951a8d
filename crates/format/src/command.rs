//! The NAVSIM navigation command.
//!
//! What it is: the four-way `driving_command` one-hot of NAVSIM and its prompt text.
//! The index order is `[turn left, go straight, turn right, unknown]`, as Curious-VLA
//! reads it (`../shared/spec/gaze-metrics-and-data.md` §4.3).
//! What it is not: a route planner; the command reflects the route only.

use crate::error::FormatError;
use serde::{Deserialize, Serialize};

/// A navigation command, in NAVSIM's one-hot index order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DrivingCommand {
    /// One-hot index 0.
    TurnLeft,
    /// One-hot index 1.
    GoStraight,
    /// One-hot index 2.
    TurnRight,
    /// One-hot index 3 (usable for filtering).
    Unknown,
}

impl DrivingCommand {
    /// All commands in one-hot index order.
    pub const ALL: [DrivingCommand; 4] = [
        DrivingCommand::TurnLeft,
        DrivingCommand::GoStraight,
        DrivingCommand::TurnRight,
        DrivingCommand::Unknown,
    ];

    /// The prompt text filled into `{COMMAND}`.
    pub fn text(self) -> &'static str {
        match self {
            DrivingCommand::TurnLeft => "turn left",
            DrivingCommand::GoStraight => "go straight",
            DrivingCommand::TurnRight => "turn right",
            DrivingCommand::Unknown => "unknown",
        }
    }

    /// The index of this command in the one-hot vector.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The command of one-hot index `i`.
    pub fn from_index(i: usize) -> Result<Self, FormatError> {
        Self::ALL
            .get(i)
            .copied()
            .ok_or(FormatError::CommandIndex { index: i })
    }

    /// The one-hot vector of this command.
    pub fn one_hot(self) -> [u8; 4] {
        let mut v = [0; 4];
        v[self.index()] = 1;
        v
    }

    /// Reads NAVSIM's one-hot `driving_command` (any numeric type).
    ///
    /// Quirk of the reference: NAVSIM stores the one-hot as ints; an all-zero or
    /// multi-hot vector is not a command and is rejected here rather than guessed.
    pub fn from_one_hot(v: &[f64]) -> Result<Self, FormatError> {
        let hot: Vec<usize> = v
            .iter()
            .enumerate()
            .filter(|(_, x)| **x != 0.0)
            .map(|(i, _)| i)
            .collect();
        match (v.len(), hot.as_slice()) {
            (4, [i]) => Self::from_index(*i),
            _ => Err(FormatError::OneHot { values: v.to_vec() }),
        }
    }

    /// Parses the prompt text of a command (`"turn left"`, …).
    pub fn from_text(s: &str) -> Result<Self, FormatError> {
        Self::ALL
            .into_iter()
            .find(|c| c.text() == s)
            .ok_or_else(|| FormatError::CommandText {
                text: s.to_string(),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_hot_order_is_navsim() {
        assert_eq!(
            DrivingCommand::from_one_hot(&[0.0, 0.0, 1.0, 0.0]).ok(),
            Some(DrivingCommand::TurnRight)
        );
        assert_eq!(
            DrivingCommand::from_one_hot(&[1.0, 0.0, 0.0, 0.0]).ok(),
            Some(DrivingCommand::TurnLeft)
        );
        assert!(DrivingCommand::from_one_hot(&[0.0; 4]).is_err());
        assert!(DrivingCommand::from_one_hot(&[1.0, 1.0, 0.0, 0.0]).is_err());
        assert!(DrivingCommand::from_one_hot(&[1.0]).is_err());
    }

    #[test]
    fn text_round_trip() {
        for c in DrivingCommand::ALL {
            assert_eq!(DrivingCommand::from_text(c.text()).ok(), Some(c));
            assert_eq!(DrivingCommand::from_index(c.index()).ok(), Some(c));
        }
    }
}
