//! Reading the review back: the outcome of every screened scene and the double-reviewed pairs.
//!
//! A scene's label is the decision of its first pass, or of its second pass while the first
//! is undecided (the second pass exists to measure agreement, not to overrule); scenes that
//! were screened without candidates, or never decided, have no label. A label holds the
//! deciding pass's foci in the order the reviewer gave them.

use super::review::{state_at, ItemState, ItemStatus, STATE_COLUMNS};
use super::screening::{candidate_row, StoredCandidate, CANDIDATE_COLUMNS};
use super::Store;
use crate::error::AnnotateError;
use focusdrive_data::sample::FocusCategory;
use rusqlite::OptionalExtension;
use std::collections::HashMap;

/// One reviewed focus of an accepted label.
#[derive(Debug, Clone, PartialEq)]
pub struct ReviewedFocus {
    /// Selected cell on the sample's grid.
    pub cell: u32,
    /// Category.
    pub category: FocusCategory,
    /// Description.
    pub description: String,
    /// The candidate it came from (none: marked by the annotator).
    pub candidate: Option<StoredCandidate>,
}

/// An accepted focus label.
#[derive(Debug, Clone, PartialEq)]
pub struct AcceptedLabel {
    /// The pass whose decision it is.
    pub pass: u8,
    /// The first focus (what the statistics and agreement count).
    pub focus: ReviewedFocus,
    /// The further foci, in the reviewer's order.
    pub extra_foci: Vec<ReviewedFocus>,
    /// Who decided.
    pub decided_by: String,
}

/// What became of one screened scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneOutcome {
    /// Sample token.
    pub token: String,
    /// Grid of the sample's image: rows.
    pub grid_rows: u32,
    /// Grid of the sample's image: columns.
    pub grid_cols: u32,
    /// Meta-action speed of the recorded future.
    pub speed_action: Option<String>,
    /// The scene had review items (screening proposed candidates).
    pub queued: bool,
    /// A pass was decided.
    pub decided: bool,
    /// The label, when the deciding pass accepted.
    pub label: Option<AcceptedLabel>,
}

/// A scene whose two passes were both decided.
#[derive(Debug, Clone, PartialEq)]
pub struct ReviewedPair {
    /// Sample token.
    pub token: String,
    /// Grid columns (for cell distances).
    pub grid_cols: u32,
    /// Pass 1.
    pub first: ItemState,
    /// Pass 2.
    pub second: ItemState,
}

/// A screened scene with the states of its passes (index 0: pass 1).
struct ScenePasses {
    token: String,
    grid_rows: u32,
    grid_cols: u32,
    speed_action: Option<String>,
    passes: [Option<ItemState>; 2],
}

impl Store {
    /// Every scene of `split` with its passes, in token order (one query).
    fn scene_passes(&self, split: &str) -> Result<Vec<ScenePasses>, AnnotateError> {
        self.require_split(split)?;
        let rows = self.query_all(
            "items",
            &format!(
                "SELECT s.token, s.grid_rows, s.grid_cols, s.speed_action, i.pass, {STATE_COLUMNS} \
                 FROM scenes s LEFT JOIN items i ON i.token = s.token WHERE s.split = ?1 ORDER BY s.token, i.pass"
            ),
            [split],
            |r| {
                let pass: Option<u8> = r.get(4)?;
                let state = match pass {
                    Some(_) => Some(state_at(r, 5)?),
                    None => None,
                };
                Ok((
                    r.get::<_, String>(0)?,
                    r.get::<_, u32>(1)?,
                    r.get::<_, u32>(2)?,
                    r.get::<_, Option<String>>(3)?,
                    pass,
                    state,
                ))
            },
        )?;
        let mut out: Vec<ScenePasses> = Vec::new();
        for (token, grid_rows, grid_cols, speed_action, pass, state) in rows {
            if out.last().is_none_or(|s| s.token != token) {
                out.push(ScenePasses {
                    token,
                    grid_rows,
                    grid_cols,
                    speed_action,
                    passes: [None, None],
                });
            }
            if let (Some(p @ 1..=2), Some(last)) = (pass, out.last_mut()) {
                last.passes[p as usize - 1] = state;
            }
        }
        Ok(out)
    }

    fn candidate_by_id(&self, id: i64) -> Result<Option<StoredCandidate>, AnnotateError> {
        self.conn
            .query_row(
                &format!("SELECT {CANDIDATE_COLUMNS} FROM candidates WHERE id = ?1"),
                [id],
                candidate_row,
            )
            .optional()
            .map_err(|e| self.corrupt("candidates", e.to_string()))
    }

    /// The outcome of every scene screened into `split`, in token order.
    pub fn scene_outcomes(&self, split: &str) -> Result<Vec<SceneOutcome>, AnnotateError> {
        let names: HashMap<i64, String> = self
            .annotators()?
            .into_iter()
            .map(|a| (a.id, a.name))
            .collect();
        let mut out = Vec::new();
        for scene in self.scene_passes(split)? {
            let token = scene.token;
            let deciding = scene.passes.iter().enumerate().find_map(|(i, s)| {
                s.as_ref()
                    .filter(|s| s.status != ItemStatus::Pending)
                    .map(|s| (i as u8 + 1, s))
            });
            let label = match deciding {
                Some((pass, s)) if s.status == ItemStatus::Accepted => {
                    let problem = |what: &str| {
                        self.corrupt(
                            "items",
                            format!("accepted item `{token}` pass {pass} has no {what}"),
                        )
                    };
                    let candidate = |id: Option<i64>| match id {
                        Some(id) => self.candidate_by_id(id),
                        None => Ok(None),
                    };
                    Some(AcceptedLabel {
                        pass,
                        focus: ReviewedFocus {
                            cell: s.cell.ok_or_else(|| problem("cell"))?,
                            category: s.category.ok_or_else(|| problem("category"))?,
                            description: s
                                .description
                                .clone()
                                .ok_or_else(|| problem("description"))?,
                            candidate: candidate(s.candidate_id)?,
                        },
                        extra_foci: s
                            .extra_foci
                            .iter()
                            .map(|f| {
                                Ok(ReviewedFocus {
                                    cell: f.cell,
                                    category: f.category,
                                    description: f.description.clone(),
                                    candidate: candidate(f.candidate_id)?,
                                })
                            })
                            .collect::<Result<_, AnnotateError>>()?,
                        decided_by: s
                            .decided_by
                            .and_then(|id| names.get(&id).cloned())
                            .unwrap_or_default(),
                    })
                }
                _ => None,
            };
            out.push(SceneOutcome {
                queued: scene.passes.iter().any(Option::is_some),
                decided: deciding.is_some(),
                label,
                token,
                grid_rows: scene.grid_rows,
                grid_cols: scene.grid_cols,
                speed_action: scene.speed_action,
            });
        }
        Ok(out)
    }

    /// Scenes of `split` whose two passes are both decided, in token order.
    pub fn reviewed_pairs(&self, split: &str) -> Result<Vec<ReviewedPair>, AnnotateError> {
        let decided = |s: &Option<ItemState>| {
            s.as_ref()
                .filter(|s| s.status != ItemStatus::Pending)
                .cloned()
        };
        Ok(self
            .scene_passes(split)?
            .into_iter()
            .filter_map(|scene| {
                Some(ReviewedPair {
                    first: decided(&scene.passes[0])?,
                    second: decided(&scene.passes[1])?,
                    token: scene.token,
                    grid_cols: scene.grid_cols,
                })
            })
            .collect())
    }
}
