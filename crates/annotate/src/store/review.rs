//! Review items: the queue, decisions with optimistic versions, undo, skip, the audit log.
//!
//! An item is one scene in one pass. Its state (pending / accepted with a cell, category
//! and description, then up to K − 1 further foci in order / rejected) carries a version that every change increments; a change
//! names the version it was based on and is refused with the current state when another
//! change came first ([`ReviewError::Conflict`]), so two annotators never overwrite each
//! other unseen. Each change, and each skip, is one row of the append-only audit log with
//! the state before and after, written in the same transaction as the change. Undo
//! restores the state before the item's last change, as a new change, and only for the
//! annotator who made it. Double review is blind: whoever decided one pass of a scene
//! cannot decide the other, and the queue does not offer it to them; and until both passes
//! are decided, no annotator reads (item, history, audit log) or changes a pass that another
//! annotator decided ([`Store::check_blind`], [`Store::audit_for`]) — a conflict would
//! otherwise send its state back. Admins ([`Annotator::admin`]) and the export see all.

use super::screening::{candidate_row, SceneFacts, StoredCandidate, CANDIDATE_COLUMNS};
use super::{Annotator, Store};
use crate::error::{AnnotateError, ReviewError};
use focusdrive_data::sample::FocusCategory;
use rusqlite::{params, Connection, OptionalExtension, TransactionBehavior};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Longest description, characters.
pub const MAX_DESCRIPTION_CHARS: usize = 200;

/// Most reviewed foci per item by default (K: the first focus and one further one), as the
/// multi-focus variant's default.
pub const DEFAULT_MAX_FOCI: usize = 2;

/// Where an item stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ItemStatus {
    /// Not decided.
    Pending,
    /// A focus was selected.
    Accepted,
    /// The scene has no focus (every candidate removed).
    Rejected,
}

impl ItemStatus {
    fn name(self) -> &'static str {
        match self {
            ItemStatus::Pending => "pending",
            ItemStatus::Accepted => "accepted",
            ItemStatus::Rejected => "rejected",
        }
    }

    fn from_name(s: &str) -> Option<Self> {
        [
            ItemStatus::Pending,
            ItemStatus::Accepted,
            ItemStatus::Rejected,
        ]
        .into_iter()
        .find(|x| x.name() == s)
    }
}

/// The reviewable state of an item (what the audit log records before and after a change).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ItemState {
    /// Pending, accepted or rejected.
    pub status: ItemStatus,
    /// The candidate the focus came from (none: the annotator marked an unproposed object).
    pub candidate_id: Option<i64>,
    /// Selected cell on the sample's grid (row-major).
    pub cell: Option<u32>,
    /// Category.
    pub category: Option<FocusCategory>,
    /// Description, e.g. `white car`.
    pub description: Option<String>,
    /// The further foci of an accepted item, in order (absent from the JSON when empty, so
    /// single-focus states and audit rows from before schema version 3 read and write as
    /// they did).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra_foci: Vec<FocusChoice>,
    /// Who decided (annotator id).
    pub decided_by: Option<i64>,
    /// When (UTC, RFC 3339).
    pub decided_at: Option<String>,
}

/// One further focus of an accepted item: what the first focus holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FocusChoice {
    /// The candidate it came from (none: the annotator marked an unproposed object).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub candidate_id: Option<i64>,
    /// Selected cell on the sample's grid (row-major).
    pub cell: u32,
    /// Category.
    pub category: FocusCategory,
    /// Description (trimmed; 1–200 characters, no control characters).
    pub description: String,
}

impl ItemState {
    fn pending() -> Self {
        Self {
            status: ItemStatus::Pending,
            candidate_id: None,
            cell: None,
            category: None,
            description: None,
            extra_foci: Vec::new(),
            decided_by: None,
            decided_at: None,
        }
    }
}

/// A decision on an item.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// The scene's focus is this.
    Accept {
        /// The candidate it came from, if any.
        candidate_id: Option<i64>,
        /// The selected cell.
        cell: u32,
        /// Category.
        category: FocusCategory,
        /// Description (trimmed; 1–200 characters, no control characters).
        description: String,
        /// Further foci, in order (at most K − 1), each checked as the first one.
        extra_foci: Vec<FocusChoice>,
    },
    /// The scene has no focus.
    Reject,
}

/// An item with everything the review page shows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ItemView {
    /// Scene token.
    pub token: String,
    /// Pass (1, or 2 for the second review).
    pub pass: u8,
    /// How many passes the scene has.
    pub passes: u8,
    /// Version (0 before the first change).
    pub version: i64,
    /// State.
    #[serde(flatten)]
    pub state: ItemState,
    /// Name of who decided.
    pub decided_by_name: Option<String>,
    /// The split.
    pub split: String,
    /// Image, grid, recorded plan and path.
    #[serde(flatten)]
    pub scene: SceneFacts,
    /// The active candidates, and the chosen one if it is no longer active.
    pub candidates: Vec<StoredCandidate>,
}

/// One row of the queue.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QueueEntry {
    /// Scene token.
    pub token: String,
    /// Pass.
    pub pass: u8,
    /// Best candidate score.
    pub priority: f64,
    /// This annotator skipped it before.
    pub skipped: bool,
}

/// Counts for the progress counter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Progress {
    /// Items in the database.
    pub items: i64,
    /// Items decided (accepted or rejected).
    pub decided: i64,
    /// Items this annotator decided.
    pub mine: i64,
    /// Items this annotator may still decide.
    pub open_for_me: i64,
}

/// An annotator's queue.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Queue {
    /// Counts.
    pub progress: Progress,
    /// Pending items this annotator may decide: not skipped first, then by priority.
    pub entries: Vec<QueueEntry>,
}

/// One row of the audit log.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AuditEntry {
    /// Sequence number.
    pub id: i64,
    /// When (UTC).
    pub at: String,
    /// Annotator id.
    pub annotator_id: i64,
    /// Annotator name.
    pub annotator: String,
    /// Scene token.
    pub token: String,
    /// Pass.
    pub pass: u8,
    /// `accept`, `reject`, `undo` or `skip`.
    pub action: String,
    /// Version before.
    pub version_before: i64,
    /// Version after.
    pub version_after: i64,
    /// State before.
    pub before: ItemState,
    /// State after.
    pub after: ItemState,
}

/// What one annotator did.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Activity {
    /// Annotator name.
    pub annotator: String,
    /// Accept decisions.
    pub accepts: i64,
    /// Reject decisions.
    pub rejects: i64,
    /// Undos.
    pub undos: i64,
    /// Skips.
    pub skips: i64,
}

/// SQL that is true when annotator `?{who}` may read pass `{pass}` of scene `{token}` under
/// blind double review: the scene has one pass, or both of its passes are decided, or no
/// other annotator ever decided this pass.
fn visible_sql(token: &str, pass: &str, who: &str) -> String {
    format!(
        "((SELECT COUNT(*) FROM items o WHERE o.token = {token}) < 2 \
         OR (SELECT COUNT(*) FROM items d WHERE d.token = {token} AND d.status <> 'pending') = 2 \
         OR NOT EXISTS (SELECT 1 FROM audit x WHERE x.token = {token} AND x.pass = {pass} \
         AND x.annotator_id <> {who} AND x.action IN ('accept', 'reject')))"
    )
}

/// [`Store::check_blind`] on a connection (or transaction).
fn check_blind_in(
    path: &Path,
    conn: &Connection,
    annotator: &Annotator,
    token: &str,
    pass: u8,
) -> Result<(), ReviewError> {
    if annotator.admin {
        return Ok(());
    }
    let visible: bool = conn
        .query_row(
            &format!("SELECT {}", visible_sql("?1", "?2", "?3")),
            params![token, pass, annotator.id],
            |r| r.get(0),
        )
        .map_err(|e| ReviewError::Store(super::db_err(path, e)))?;
    if visible {
        Ok(())
    } else {
        Err(ReviewError::Blind {
            token: token.into(),
            pass,
        })
    }
}

struct ItemRow {
    version: i64,
    state: ItemState,
}

fn corrupt(store_path: &Path, table: &'static str, problem: String) -> ReviewError {
    ReviewError::Store(AnnotateError::Corrupt {
        path: store_path.to_path_buf(),
        table,
        problem,
    })
}

/// The columns of an item's state, in the order [`state_at`] reads them.
pub(super) const STATE_COLUMNS: &str =
    "status, candidate_id, cell, category, description, decided_by, decided_at, extra_foci";

/// Reads the [`STATE_COLUMNS`] of a row starting at column `first`.
pub(super) fn state_at(r: &rusqlite::Row, first: usize) -> rusqlite::Result<ItemState> {
    let bad = |i: usize, what: String| {
        rusqlite::Error::FromSqlConversionFailure(i, rusqlite::types::Type::Text, what.into())
    };
    let status: String = r.get(first)?;
    let category: Option<String> = r.get(first + 3)?;
    let extra_foci: String = r.get(first + 7)?;
    Ok(ItemState {
        status: ItemStatus::from_name(&status)
            .ok_or_else(|| bad(first, format!("unknown status `{status}`")))?,
        candidate_id: r.get(first + 1)?,
        cell: r.get(first + 2)?,
        category: match category {
            Some(c) => Some(
                FocusCategory::from_name(&c)
                    .ok_or_else(|| bad(first + 3, format!("unknown category `{c}`")))?,
            ),
            None => None,
        },
        description: r.get(first + 4)?,
        extra_foci: serde_json::from_str(&extra_foci)
            .map_err(|e| bad(first + 7, format!("extra_foci `{extra_foci}`: {e}")))?,
        decided_by: r.get(first + 5)?,
        decided_at: r.get(first + 6)?,
    })
}

fn item_row(conn: &Connection, token: &str, pass: u8) -> rusqlite::Result<Option<ItemRow>> {
    conn.query_row(
        &format!("SELECT version, {STATE_COLUMNS} FROM items WHERE token = ?1 AND pass = ?2"),
        params![token, pass],
        |r| {
            Ok(ItemRow {
                version: r.get(0)?,
                state: state_at(r, 1)?,
            })
        },
    )
    .optional()
}

fn now(conn: &Connection) -> rusqlite::Result<String> {
    conn.query_row("SELECT strftime('%Y-%m-%dT%H:%M:%fZ', 'now')", [], |r| {
        r.get(0)
    })
}

fn state_json(s: &ItemState) -> String {
    // Plain data: serialisation cannot fail.
    serde_json::to_string(s).unwrap_or_default()
}

fn write_state(
    conn: &Connection,
    token: &str,
    pass: u8,
    version: i64,
    s: &ItemState,
) -> rusqlite::Result<()> {
    conn.execute(
        "UPDATE items SET version = ?3, status = ?4, candidate_id = ?5, cell = ?6, category = ?7, \
         description = ?8, decided_by = ?9, decided_at = ?10, extra_foci = ?11 WHERE token = ?1 AND pass = ?2",
        params![
            token,
            pass,
            version,
            s.status.name(),
            s.candidate_id,
            s.cell,
            s.category.map(FocusCategory::name),
            s.description,
            s.decided_by,
            s.decided_at,
            // Plain data: serialisation cannot fail.
            serde_json::to_string(&s.extra_foci).unwrap_or_default()
        ],
    )?;
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn append_audit(
    conn: &Connection,
    annotator_id: i64,
    token: &str,
    pass: u8,
    action: &str,
    (version_before, version_after): (i64, i64),
    before: &ItemState,
    after: &ItemState,
) -> rusqlite::Result<()> {
    conn.execute(
        "INSERT INTO audit (annotator_id, token, pass, action, version_before, version_after, state_before, state_after) \
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
        params![
            annotator_id,
            token,
            pass,
            action,
            version_before,
            version_after,
            state_json(before),
            state_json(after)
        ],
    )?;
    Ok(())
}

const AUDIT_COLUMNS: &str = "a.id, a.at, a.annotator_id, n.name, a.token, a.pass, a.action, \
     a.version_before, a.version_after, a.state_before, a.state_after";

fn audit_row(r: &rusqlite::Row) -> rusqlite::Result<AuditEntry> {
    let parse = |i: usize, text: String| {
        serde_json::from_str::<ItemState>(&text).map_err(|e| {
            rusqlite::Error::FromSqlConversionFailure(i, rusqlite::types::Type::Text, e.into())
        })
    };
    Ok(AuditEntry {
        id: r.get(0)?,
        at: r.get(1)?,
        annotator_id: r.get(2)?,
        annotator: r.get(3)?,
        token: r.get(4)?,
        pass: r.get(5)?,
        action: r.get(6)?,
        version_before: r.get(7)?,
        version_after: r.get(8)?,
        before: parse(9, r.get(9)?)?,
        after: parse(10, r.get(10)?)?,
    })
}

/// The trimmed description, or what is wrong with it.
fn check_description(text: &str) -> Result<String, String> {
    let t = text.trim();
    if t.is_empty() {
        return Err("must not be empty".into());
    }
    if t.chars().count() > MAX_DESCRIPTION_CHARS {
        return Err(format!(
            "must be at most {MAX_DESCRIPTION_CHARS} characters, got {}",
            t.chars().count()
        ));
    }
    if t.chars().any(char::is_control) {
        return Err("must not contain control characters".into());
    }
    Ok(t.to_string())
}

fn load_item(
    path: &Path,
    conn: &Connection,
    token: &str,
    pass: u8,
) -> Result<ItemRow, ReviewError> {
    match item_row(conn, token, pass) {
        Ok(Some(row)) => Ok(row),
        Ok(None) => Err(ReviewError::NotFound {
            token: token.into(),
            pass,
        }),
        Err(e @ rusqlite::Error::FromSqlConversionFailure(..)) => {
            Err(corrupt(path, "items", e.to_string()))
        }
        Err(e) => Err(ReviewError::Store(super::db_err(path, e))),
    }
}

fn view_in(path: &Path, conn: &Connection, token: &str, pass: u8) -> Result<ItemView, ReviewError> {
    let row = load_item(path, conn, token, pass)?;
    let db = |e| ReviewError::Store(super::db_err(path, e));
    let scene = conn
            .query_row(
                "SELECT split, image_width, image_height, grid_rows, grid_cols, speed_action, plan, ego_path, \
                 (SELECT COUNT(*) FROM items WHERE token = ?1) FROM scenes WHERE token = ?1",
                [token],
                |r| {
                    Ok((
                        r.get::<_, String>(0)?,
                        r.get(1)?,
                        r.get(2)?,
                        r.get(3)?,
                        r.get(4)?,
                        r.get(5)?,
                        r.get(6)?,
                        r.get::<_, String>(7)?,
                        r.get::<_, u8>(8)?,
                    ))
                },
            )
            .map_err(db)?;
    let ego_path: Vec<[f64; 2]> = serde_json::from_str(&scene.7)
        .map_err(|e| corrupt(path, "scenes", format!("ego_path of `{token}`: {e}")))?;
    let decided_by_name = match row.state.decided_by {
        Some(id) => conn
            .query_row("SELECT name FROM annotators WHERE id = ?1", [id], |r| {
                r.get(0)
            })
            .optional()
            .map_err(db)?,
        None => None,
    };
    let mut stmt = conn
            .prepare_cached(&format!(
                "SELECT {CANDIDATE_COLUMNS} FROM candidates WHERE token = ?1 AND (active = 1 OR id IS ?2) \
                 ORDER BY score DESC, id"
            ))
            .map_err(db)?;
    let candidates = stmt
        .query_map(params![token, row.state.candidate_id], candidate_row)
        .map_err(db)?
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| corrupt(path, "candidates", e.to_string()))?;
    Ok(ItemView {
        token: token.into(),
        pass,
        passes: scene.8,
        version: row.version,
        state: row.state,
        decided_by_name,
        split: scene.0,
        scene: SceneFacts {
            image_width: scene.1,
            image_height: scene.2,
            grid_rows: scene.3,
            grid_cols: scene.4,
            speed_action: scene.5,
            plan: scene.6,
            ego_path,
        },
        candidates,
    })
}

fn conflict_or_missing(
    path: &Path,
    conn: &Connection,
    token: &str,
    pass: u8,
    expected: i64,
) -> Result<ItemRow, ReviewError> {
    let row = load_item(path, conn, token, pass)?;
    if row.version != expected {
        return Err(ReviewError::Conflict {
            expected,
            current: Box::new(view_in(path, conn, token, pass)?),
        });
    }
    Ok(row)
}

/// The state a decision leads to, after its checks: the annotator did not decide the other
/// pass, an accept names at most `max_foci` foci, and each of them passes [`checked_focus`].
fn decided_state(
    path: &Path,
    tx: &Connection,
    annotator_id: i64,
    (token, pass): (&str, u8),
    decision: Decision,
    max_foci: usize,
) -> Result<(&'static str, ItemState), ReviewError> {
    let db = |e| ReviewError::Store(super::db_err(path, e));
    let other_pass = 3 - pass;
    let decided_other: bool = tx
        .query_row(
            "SELECT EXISTS (SELECT 1 FROM audit WHERE token = ?1 AND pass = ?2 AND annotator_id = ?3 \
             AND action IN ('accept', 'reject'))",
            params![token, other_pass, annotator_id],
            |r| r.get(0),
        )
        .map_err(db)?;
    if decided_other {
        return Err(ReviewError::OtherPass {
            token: token.into(),
            other_pass,
        });
    }
    let decided = ItemState {
        decided_by: Some(annotator_id),
        decided_at: Some(now(tx).map_err(db)?),
        ..ItemState::pending()
    };
    let Decision::Accept {
        candidate_id,
        cell,
        category,
        description,
        extra_foci,
    } = decision
    else {
        return Ok((
            "reject",
            ItemState {
                status: ItemStatus::Rejected,
                ..decided
            },
        ));
    };
    if extra_foci.len() + 1 > max_foci {
        return Err(ReviewError::TooManyFoci {
            token: token.into(),
            pass,
            given: extra_foci.len() + 1,
            max_foci,
        });
    }
    let (rows, cols): (u32, u32) = tx
        .query_row(
            "SELECT grid_rows, grid_cols FROM scenes WHERE token = ?1",
            [token],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .map_err(db)?;
    let first = FocusChoice {
        candidate_id,
        cell,
        category,
        description,
    };
    let first = checked_focus(path, tx, token, (rows, cols), first, |field, problem| {
        ReviewError::Invalid { field, problem }
    })?;
    let extra_foci = extra_foci
        .into_iter()
        .enumerate()
        .map(|(index, focus)| {
            checked_focus(path, tx, token, (rows, cols), focus, |field, problem| {
                ReviewError::InvalidExtraFocus {
                    token: token.into(),
                    pass,
                    index,
                    field,
                    problem,
                }
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((
        "accept",
        ItemState {
            status: ItemStatus::Accepted,
            candidate_id: first.candidate_id,
            cell: Some(first.cell),
            category: Some(first.category),
            description: Some(first.description),
            extra_foci,
            ..decided
        },
    ))
}

/// One focus of a decision after its checks (the cell is on the `rows`×`cols` grid, the
/// candidate belongs to the scene, the description is valid), its description trimmed; a
/// field that fails is `invalid(field, problem)`.
fn checked_focus(
    path: &Path,
    tx: &Connection,
    token: &str,
    (rows, cols): (u32, u32),
    focus: FocusChoice,
    invalid: impl Fn(&'static str, String) -> ReviewError,
) -> Result<FocusChoice, ReviewError> {
    if focus.cell >= rows * cols {
        return Err(invalid(
            "cell",
            format!(
                "cell {} is outside the {rows}×{cols} grid (cells 0 … {})",
                focus.cell,
                rows * cols - 1
            ),
        ));
    }
    if let Some(id) = focus.candidate_id {
        let belongs: bool = tx
            .query_row(
                "SELECT EXISTS (SELECT 1 FROM candidates WHERE id = ?1 AND token = ?2)",
                params![id, token],
                |r| r.get(0),
            )
            .map_err(|e| ReviewError::Store(super::db_err(path, e)))?;
        if !belongs {
            return Err(invalid(
                "candidate_id",
                format!("candidate {id} is not a candidate of scene `{token}`"),
            ));
        }
    }
    let description =
        check_description(&focus.description).map_err(|p| invalid("description", p))?;
    Ok(FocusChoice {
        description,
        ..focus
    })
}

impl Store {
    /// The item of `token` and `pass` as the review page shows it (every pass: the callers
    /// for an annotator check [`Store::check_blind`] first).
    pub fn item(&self, token: &str, pass: u8) -> Result<ItemView, ReviewError> {
        view_in(&self.path, &self.conn, token, pass)
    }

    /// Refuses ([`ReviewError::Blind`]) to show or change pass `pass` of a double-reviewed
    /// scene to a (non-admin) annotator while the scene's other pass is open and another
    /// annotator decided this one: what one reviewer chose stays hidden from whoever may
    /// still review the other pass.
    pub fn check_blind(
        &self,
        annotator: &Annotator,
        token: &str,
        pass: u8,
    ) -> Result<(), ReviewError> {
        check_blind_in(&self.path, &self.conn, annotator, token, pass)
    }

    /// One change of an item in one transaction: the version check, then `next` (which
    /// validates and returns the action and the new state), the write and its audit entry.
    fn change(
        &mut self,
        annotator: &Annotator,
        token: &str,
        pass: u8,
        expected_version: i64,
        next: impl FnOnce(
            &Path,
            &Connection,
            &ItemRow,
        ) -> Result<(&'static str, ItemState), ReviewError>,
    ) -> Result<ItemView, ReviewError> {
        let path = self.path.clone();
        let db = |e| ReviewError::Store(super::db_err(&path, e));
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(db)?;
        check_blind_in(&path, &tx, annotator, token, pass)?;
        let row = conflict_or_missing(&path, &tx, token, pass, expected_version)?;
        let (action, after) = next(&path, &tx, &row)?;
        let version = row.version + 1;
        write_state(&tx, token, pass, version, &after).map_err(db)?;
        append_audit(
            &tx,
            annotator.id,
            token,
            pass,
            action,
            (row.version, version),
            &row.state,
            &after,
        )
        .map_err(db)?;
        tx.commit().map_err(db)?;
        self.item(token, pass)
    }

    /// Records a decision on an item at `expected_version`; an accept may name up to
    /// `max_foci` foci (K: the first and `max_foci − 1` further ones; see
    /// [`DEFAULT_MAX_FOCI`]).
    pub fn decide(
        &mut self,
        annotator: &Annotator,
        token: &str,
        pass: u8,
        expected_version: i64,
        decision: Decision,
        max_foci: usize,
    ) -> Result<ItemView, ReviewError> {
        let id = annotator.id;
        self.change(annotator, token, pass, expected_version, |path, tx, _| {
            decided_state(path, tx, id, (token, pass), decision, max_foci)
        })
    }

    /// Undoes the item's last change (which must be this annotator's) at `expected_version`.
    pub fn undo(
        &mut self,
        annotator: &Annotator,
        token: &str,
        pass: u8,
        expected_version: i64,
    ) -> Result<ItemView, ReviewError> {
        let id = annotator.id;
        self.change(annotator, token, pass, expected_version, |path, tx, row| {
            let last = tx
                .query_row(
                    &format!(
                        "SELECT {AUDIT_COLUMNS} FROM audit a JOIN annotators n ON n.id = a.annotator_id \
                         WHERE a.token = ?1 AND a.pass = ?2 AND a.action <> 'skip' ORDER BY a.id DESC LIMIT 1"
                    ),
                    params![token, pass],
                    audit_row,
                )
                .optional()
                .map_err(|e| corrupt(path, "audit", e.to_string()))?
                .ok_or_else(|| ReviewError::NothingToUndo {
                    token: token.into(),
                    pass,
                })?;
            if last.version_after != row.version {
                return Err(corrupt(
                    path,
                    "audit",
                    format!(
                        "the last change of `{token}` pass {pass} left version {}, the item is at {}",
                        last.version_after, row.version
                    ),
                ));
            }
            if last.annotator_id != id {
                return Err(ReviewError::NotYourChange {
                    token: token.into(),
                    pass,
                    by: last.annotator,
                });
            }
            Ok(("undo", last.before))
        })
    }

    /// Moves an item to the end of this annotator's queue (logged, state unchanged).
    pub fn skip(
        &mut self,
        annotator: &Annotator,
        token: &str,
        pass: u8,
    ) -> Result<(), ReviewError> {
        let path = self.path.clone();
        let db = |e| ReviewError::Store(super::db_err(&path, e));
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(db)?;
        let row = load_item(&path, &tx, token, pass)?;
        tx.execute(
            "INSERT OR IGNORE INTO skips (token, pass, annotator_id) VALUES (?1, ?2, ?3)",
            params![token, pass, annotator.id],
        )
        .map_err(db)?;
        append_audit(
            &tx,
            annotator.id,
            token,
            pass,
            "skip",
            (row.version, row.version),
            &row.state,
            &row.state,
        )
        .map_err(db)?;
        tx.commit().map_err(db)
    }

    /// The queue of an annotator: up to `limit` pending items it may decide.
    pub fn queue(&self, annotator: &Annotator, limit: usize) -> Result<Queue, AnnotateError> {
        let open =
            "i.status = 'pending' AND NOT EXISTS (SELECT 1 FROM audit a WHERE a.token = i.token \
             AND a.pass <> i.pass AND a.annotator_id = ?1 AND a.action IN ('accept', 'reject'))";
        let (items, decided, mine): (i64, i64, i64) = self
            .conn
            .query_row(
                "SELECT COUNT(*), COALESCE(SUM(status <> 'pending'), 0), COALESCE(SUM(decided_by = ?1), 0) FROM items",
                [annotator.id],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
            .map_err(|e| self.err(e))?;
        let open_for_me: i64 = self
            .conn
            .query_row(
                &format!("SELECT COUNT(*) FROM items i WHERE {open}"),
                [annotator.id],
                |r| r.get(0),
            )
            .map_err(|e| self.err(e))?;
        let entries = self.query_all(
            "items",
            &format!(
                "SELECT i.token, i.pass, i.priority, EXISTS (SELECT 1 FROM skips s WHERE s.token = i.token \
                 AND s.pass = i.pass AND s.annotator_id = ?1) AS skipped FROM items i WHERE {open} \
                 ORDER BY skipped, i.priority DESC, i.token, i.pass LIMIT ?2"
            ),
            params![annotator.id, limit as i64],
            |r| {
                Ok(QueueEntry {
                    token: r.get(0)?,
                    pass: r.get(1)?,
                    priority: r.get(2)?,
                    skipped: r.get(3)?,
                })
            },
        )?;
        Ok(Queue {
            progress: Progress {
                items,
                decided,
                mine,
                open_for_me,
            },
            entries,
        })
    }

    /// Per annotator: how many accepts, rejects, undos and skips the audit log holds.
    pub fn activity(&self) -> Result<Vec<Activity>, AnnotateError> {
        self.query_all(
            "audit",
            "SELECT n.name, COALESCE(SUM(a.action = 'accept'), 0), COALESCE(SUM(a.action = 'reject'), 0), \
             COALESCE(SUM(a.action = 'undo'), 0), COALESCE(SUM(a.action = 'skip'), 0) \
             FROM annotators n LEFT JOIN audit a ON a.annotator_id = n.id GROUP BY n.id ORDER BY n.name",
            [],
            |r| {
                Ok(Activity {
                    annotator: r.get(0)?,
                    accepts: r.get(1)?,
                    rejects: r.get(2)?,
                    undos: r.get(3)?,
                    skips: r.get(4)?,
                })
            },
        )
    }

    /// Audit entries with id greater than `after`, oldest first, at most `limit`.
    pub fn audit(&self, after: i64, limit: usize) -> Result<Vec<AuditEntry>, AnnotateError> {
        self.audit_where("a.id > ?1", params![after, limit as i64])
    }

    /// [`Store::audit`] as `annotator` may read it: an admin reads everything, an annotator
    /// not the entries of passes blind double review hides from them ([`Store::check_blind`]).
    pub fn audit_for(
        &self,
        annotator: &Annotator,
        after: i64,
        limit: usize,
    ) -> Result<Vec<AuditEntry>, AnnotateError> {
        if annotator.admin {
            return self.audit(after, limit);
        }
        self.audit_where(
            &format!("a.id > ?1 AND {}", visible_sql("a.token", "a.pass", "?2")),
            params![after, annotator.id, limit as i64],
        )
    }

    /// The audit entries of one item, oldest first.
    pub fn item_history(&self, token: &str, pass: u8) -> Result<Vec<AuditEntry>, AnnotateError> {
        self.audit_where(
            "a.token = ?1 AND a.pass = ?2",
            params![token, pass, i64::MAX],
        )
    }

    fn audit_where(
        &self,
        condition: &str,
        values: &[&dyn rusqlite::ToSql],
    ) -> Result<Vec<AuditEntry>, AnnotateError> {
        let limit_param = values.len();
        self.query_all(
            "audit",
            &format!(
                "SELECT {AUDIT_COLUMNS} FROM audit a JOIN annotators n ON n.id = a.annotator_id \
                 WHERE {condition} ORDER BY a.id LIMIT ?{limit_param}"
            ),
            values,
            audit_row,
        )
    }
}
