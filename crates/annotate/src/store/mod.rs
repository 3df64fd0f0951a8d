//! The annotation database: SQLite in WAL mode with versioned migrations.
//!
//! What it is: one [`Store`] per connection over a file holding the screened scenes and
//! their candidates, the review items (one per scene and pass) with their optimistic
//! versions, the annotators (token hashes only), login sessions and the append-only audit
//! log. The schema lives in `migrations/NNNN_*.sql` (compiled in) and is applied in order
//! inside a transaction; `PRAGMA user_version` records the last one applied, and a database
//! from a newer build is refused rather than guessed at. `PRAGMA application_id`
//! ([`APPLICATION_ID`]) marks the file as ours: another application's SQLite file, or one
//! with tables but no schema of ours, is refused ([`AnnotateError::NotOurs`]) before anything
//! is written to it. The `settings` table records the data root the database was screened
//! from ([`Store::write_screening`] refuses a second one).
//!
//! Durability: WAL with `synchronous = FULL`, so a change is on disk when its transaction
//! commits and a killed server loses nothing it acknowledged (the fault test checks this
//! with SIGKILL). Writers wait up to [`BUSY_TIMEOUT_MS`] for each other.
//! What it is not: a connection pool (the server keeps one writer and a few readers).

mod accounts;
mod labels;
mod review;
mod screening;

pub use accounts::{Annotator, Session};
pub use labels::{AcceptedLabel, ReviewedFocus, ReviewedPair, SceneOutcome};
pub use review::{
    Activity, AuditEntry, Decision, FocusChoice, ItemState, ItemStatus, ItemView, Progress, Queue,
    QueueEntry, DEFAULT_MAX_FOCI, MAX_DESCRIPTION_CHARS,
};
pub use screening::{SceneFacts, SceneImage, ScreenCounts, ScreenedScene, StoredCandidate};

use crate::error::AnnotateError;
use rusqlite::{Connection, OpenFlags, OptionalExtension};
use std::path::{Path, PathBuf};

/// How long a writer waits for another one, ms.
pub const BUSY_TIMEOUT_MS: u64 = 5000;

/// The schema migrations, oldest first: (version, SQL).
const MIGRATIONS: &[(i64, &str)] = &[
    (1, include_str!("../../migrations/0001_initial.sql")),
    (
        2,
        include_str!("../../migrations/0002_blind_roles_root.sql"),
    ),
    (3, include_str!("../../migrations/0003_extra_foci.sql")),
];

/// `PRAGMA application_id` of our databases (`FDAA`), set by migration 2.
pub const APPLICATION_ID: i64 = 0x4644_4141;

/// The tables of schema version 1: a version-1 database (from before the file mark) must
/// hold them all.
const VERSION_1_TABLES: [&str; 8] = [
    "scenes",
    "candidates",
    "annotators",
    "sessions",
    "items",
    "audit",
    "skips",
    "screen_runs",
];

/// The newest schema version this build knows.
pub const SCHEMA_VERSION: i64 = MIGRATIONS[MIGRATIONS.len() - 1].0;

/// One connection to an annotation database.
#[derive(Debug)]
pub struct Store {
    path: PathBuf,
    conn: Connection,
}

impl Store {
    /// Opens `path`, creating the file if needed, and brings its schema up to date.
    pub fn open_or_create(path: &Path) -> Result<Store, AnnotateError> {
        Self::open_with(
            path,
            OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_CREATE,
        )
    }

    /// Opens an existing database and brings its schema up to date; a missing file is
    /// [`AnnotateError::MissingDatabase`].
    pub fn open_existing(path: &Path) -> Result<Store, AnnotateError> {
        if !path.is_file() {
            return Err(AnnotateError::MissingDatabase {
                path: path.to_path_buf(),
            });
        }
        Self::open_with(path, OpenFlags::SQLITE_OPEN_READ_WRITE)
    }

    fn open_with(path: &Path, flags: OpenFlags) -> Result<Store, AnnotateError> {
        let conn = Connection::open_with_flags(path, flags | OpenFlags::SQLITE_OPEN_NO_MUTEX)
            .map_err(|e| db_err(path, e))?;
        let mut store = Store {
            path: path.to_path_buf(),
            conn,
        };
        // Read-only checks first: nothing (not even the journal mode) changes in a file that
        // is not ours or is too new.
        let found = store.schema_version()?;
        store.check_ours(found)?;
        store.configure()?;
        store.migrate()?;
        Ok(store)
    }

    /// The database file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn configure(&self) -> Result<(), AnnotateError> {
        self.conn
            .busy_timeout(std::time::Duration::from_millis(BUSY_TIMEOUT_MS))
            .map_err(|e| self.err(e))?;
        let mode: String = self
            .conn
            .query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))
            .map_err(|e| self.err(e))?;
        if !mode.eq_ignore_ascii_case("wal") {
            return Err(AnnotateError::Corrupt {
                path: self.path.clone(),
                table: "sqlite_master",
                problem: format!("cannot switch to WAL journaling (journal mode is `{mode}`)"),
            });
        }
        self.conn
            .execute_batch("PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON;")
            .map_err(|e| self.err(e))
    }

    /// The schema version of the open database.
    pub fn schema_version(&self) -> Result<i64, AnnotateError> {
        self.conn
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .map_err(|e| self.err(e))
    }

    /// Refuses a database from a newer build, and a SQLite file that is not an annotation
    /// database: another application's mark, or tables without our schema version (or a
    /// version-1 schema missing a table).
    fn check_ours(&self, found: i64) -> Result<(), AnnotateError> {
        if found > SCHEMA_VERSION {
            return Err(AnnotateError::SchemaTooNew {
                path: self.path.clone(),
                found,
                supported: SCHEMA_VERSION,
            });
        }
        let not_ours = |problem: String| AnnotateError::NotOurs {
            path: self.path.clone(),
            problem,
        };
        let application_id: i64 = self
            .conn
            .query_row("PRAGMA application_id", [], |r| r.get(0))
            .map_err(|e| self.err(e))?;
        if application_id != 0 && application_id != APPLICATION_ID {
            return Err(not_ours(format!(
                "its application id is {application_id:#x}, ours is {APPLICATION_ID:#x}"
            )));
        }
        let tables: Vec<String> = self.query_all(
            "sqlite_master",
            "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%' ORDER BY name",
            [],
            |r| r.get(0),
        )?;
        if found == 0 && !tables.is_empty() {
            return Err(not_ours(format!(
                "it holds tables ({}) but no annotation schema version",
                tables.join(", ")
            )));
        }
        if found == 1 && application_id == 0 {
            if let Some(missing) = VERSION_1_TABLES
                .iter()
                .find(|t| !tables.iter().any(|x| x == *t))
            {
                return Err(not_ours(format!(
                    "it says schema version 1 but has no `{missing}` table"
                )));
            }
        }
        Ok(())
    }

    fn migrate(&mut self) -> Result<(), AnnotateError> {
        let found = self.schema_version()?;
        for &(version, sql) in MIGRATIONS.iter().filter(|(v, _)| *v > found) {
            let path = self.path.clone();
            let tx = self.conn.transaction().map_err(|e| db_err(&path, e))?;
            tx.execute_batch(sql).map_err(|e| db_err(&path, e))?;
            // PRAGMA takes no parameters; the version is one of our constants.
            tx.execute_batch(&format!("PRAGMA user_version = {version}"))
                .map_err(|e| db_err(&path, e))?;
            tx.commit().map_err(|e| db_err(&path, e))?;
            tracing::info!(path = %path.display(), version, "applied migration");
        }
        Ok(())
    }

    /// SQLite's own consistency check: `ok` or the problems it lists.
    pub fn integrity_check(&self) -> Result<String, AnnotateError> {
        self.conn
            .query_row("PRAGMA integrity_check", [], |r| r.get(0))
            .map_err(|e| self.err(e))
    }

    /// Runs `sql` with `params` and reads every row with `map`; a value that does not
    /// convert is [`AnnotateError::Corrupt`] in `table`.
    fn query_all<T>(
        &self,
        table: &'static str,
        sql: &str,
        params: impl rusqlite::Params,
        map: impl FnMut(&rusqlite::Row) -> rusqlite::Result<T>,
    ) -> Result<Vec<T>, AnnotateError> {
        let mut stmt = self.conn.prepare_cached(sql).map_err(|e| self.err(e))?;
        let rows = stmt
            .query_map(params, map)
            .map_err(|e| self.err(e))?
            .collect::<Result<Vec<_>, _>>();
        rows.map_err(|e| match e {
            rusqlite::Error::FromSqlConversionFailure(..) => self.corrupt(table, e.to_string()),
            e => self.err(e),
        })
    }

    /// Records `root` (canonicalised) as the database's data root, or refuses it when the
    /// database was screened from another one ([`AnnotateError::OtherDataRoot`]); runs inside
    /// the caller's transaction when given one.
    pub(crate) fn claim_data_root_in(
        path: &Path,
        conn: &Connection,
        root: &Path,
    ) -> Result<(), AnnotateError> {
        let canonical = std::fs::canonicalize(root).map_err(|e| AnnotateError::io(root, e))?;
        let text = canonical.to_string_lossy().into_owned();
        let recorded: Option<String> = conn
            .query_row(
                "SELECT value FROM settings WHERE key = 'data_root'",
                [],
                |r| r.get(0),
            )
            .optional()
            .map_err(|e| db_err(path, e))?;
        match recorded {
            Some(r) if r == text => Ok(()),
            Some(r) => Err(AnnotateError::OtherDataRoot {
                path: path.to_path_buf(),
                recorded: r.into(),
                given: canonical,
            }),
            None => conn
                .execute(
                    "INSERT INTO settings (key, value) VALUES ('data_root', ?1)",
                    [&text],
                )
                .map(|_| ())
                .map_err(|e| db_err(path, e)),
        }
    }

    /// The data root the database was screened from (`None` before the first screening).
    pub fn data_root(&self) -> Result<Option<PathBuf>, AnnotateError> {
        self.conn
            .query_row(
                "SELECT value FROM settings WHERE key = 'data_root'",
                [],
                |r| r.get::<_, String>(0),
            )
            .optional()
            .map(|v| v.map(PathBuf::from))
            .map_err(|e| self.err(e))
    }

    fn err(&self, e: rusqlite::Error) -> AnnotateError {
        db_err(&self.path, e)
    }

    fn corrupt(&self, table: &'static str, problem: String) -> AnnotateError {
        AnnotateError::Corrupt {
            path: self.path.clone(),
            table,
            problem,
        }
    }
}

fn db_err(path: &Path, source: rusqlite::Error) -> AnnotateError {
    AnnotateError::Database {
        path: path.to_path_buf(),
        source,
    }
}

/// Lower-case hex of bytes.
pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Hex SHA-256 of a secret.
pub(crate) fn sha256_hex(secret: &str) -> String {
    use sha2::Digest;
    hex(&sha2::Sha256::digest(secret.as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn migrations_apply_once_and_newer_schemas_are_refused() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("ann.sqlite");
        let store = Store::open_or_create(&path).expect("creates");
        assert_eq!(store.schema_version().unwrap(), SCHEMA_VERSION);
        drop(store);
        // Opening again applies nothing and keeps the version.
        let store = Store::open_existing(&path).expect("reopens");
        assert_eq!(store.schema_version().unwrap(), SCHEMA_VERSION);
        store
            .conn
            .execute_batch(&format!("PRAGMA user_version = {}", SCHEMA_VERSION + 1))
            .unwrap();
        drop(store);
        match Store::open_existing(&path) {
            Err(AnnotateError::SchemaTooNew { found, .. }) => assert_eq!(found, SCHEMA_VERSION + 1),
            other => panic!("expected SchemaTooNew, got {other:?}"),
        }
        match Store::open_existing(&dir.path().join("typo.sqlite")) {
            Err(AnnotateError::MissingDatabase { .. }) => {}
            other => panic!("expected MissingDatabase, got {other:?}"),
        }
    }

    #[test]
    fn sha256_of_abc() {
        // FIPS 180-2 test vector.
        assert_eq!(
            sha256_hex("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
