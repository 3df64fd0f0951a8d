//! Annotator accounts and login sessions.
//!
//! An account is a name and the SHA-256 of its access token. Tokens are 256 random bits
//! from the operating system, shown once when created (`focusdrive annotate user add`) and
//! never stored: with that much entropy a plain hash is enough (a slow password hash only
//! helps secrets people choose). A login turns a token into a session: a second random
//! value for the cookie (also stored hashed) and a CSRF token the page sends back with
//! every write.

use super::{db_err, hex, sha256_hex, Store};
use crate::error::AnnotateError;
use rand::RngCore;
use rusqlite::{params, OptionalExtension};
use serde::Serialize;
use std::time::{SystemTime, UNIX_EPOCH};

/// Prefix of access tokens (so that a leaked one is recognisable).
pub const TOKEN_PREFIX: &str = "fda_";
/// Longest annotator name, characters.
pub const MAX_NAME_CHARS: usize = 64;

/// An annotator account.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Annotator {
    /// Row id (what items and the audit log refer to).
    pub id: i64,
    /// Unique name.
    pub name: String,
    /// When the account was created (UTC, RFC 3339).
    pub created_at: String,
    /// Disabled accounts can neither log in nor write.
    pub disabled: bool,
    /// Admins read every pass of every item and the whole audit log; annotators only what
    /// blind double review allows ([`Store::may_read`]).
    pub admin: bool,
}

/// A new login session.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Session {
    /// The cookie value (stored hashed).
    pub cookie: String,
    /// The CSRF token the page must send with writes.
    pub csrf: String,
    /// Expiry, unix seconds.
    pub expires_at: i64,
}

fn random_secret() -> String {
    let mut bytes = [0u8; 32];
    rand::rngs::OsRng.fill_bytes(&mut bytes);
    hex(&bytes)
}

fn now_unix() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64)
}

fn check_name(name: &str) -> Result<(), AnnotateError> {
    let problem = if name.trim().is_empty() {
        Some("must not be empty".to_string())
    } else if name.trim() != name {
        Some("must not start or end with spaces".to_string())
    } else if name.chars().count() > MAX_NAME_CHARS {
        Some(format!("must be at most {MAX_NAME_CHARS} characters"))
    } else if name.chars().any(char::is_control) {
        Some("must not contain control characters".to_string())
    } else {
        None
    };
    match problem {
        Some(problem) => Err(AnnotateError::Annotator {
            name: name.to_string(),
            problem,
        }),
        None => Ok(()),
    }
}

const ANNOTATOR_COLUMNS: &str = "id, name, created_at, disabled, admin";

fn annotator_row(r: &rusqlite::Row) -> rusqlite::Result<Annotator> {
    Ok(Annotator {
        id: r.get(0)?,
        name: r.get(1)?,
        created_at: r.get(2)?,
        disabled: r.get(3)?,
        admin: r.get(4)?,
    })
}

impl Store {
    /// Creates an account; returns it and its access token (shown once, stored hashed).
    pub fn add_annotator(&self, name: &str) -> Result<(Annotator, String), AnnotateError> {
        check_name(name)?;
        if self.annotator_by_name(name)?.is_some() {
            return Err(AnnotateError::Annotator {
                name: name.into(),
                problem: "already exists (use `user rotate` for a new token)".into(),
            });
        }
        let token = format!("{TOKEN_PREFIX}{}", random_secret());
        self.conn
            .execute(
                "INSERT INTO annotators (name, token_sha256) VALUES (?1, ?2)",
                params![name, sha256_hex(&token)],
            )
            .map_err(|e| self.err(e))?;
        let annotator = self.known_annotator(name)?;
        Ok((annotator, token))
    }

    fn known_annotator(&self, name: &str) -> Result<Annotator, AnnotateError> {
        self.annotator_by_name(name)?
            .ok_or_else(|| AnnotateError::Annotator {
                name: name.into(),
                problem: "no such annotator".into(),
            })
    }

    /// The account of `name`, if any.
    pub fn annotator_by_name(&self, name: &str) -> Result<Option<Annotator>, AnnotateError> {
        self.conn
            .query_row(
                &format!("SELECT {ANNOTATOR_COLUMNS} FROM annotators WHERE name = ?1"),
                [name],
                annotator_row,
            )
            .optional()
            .map_err(|e| self.err(e))
    }

    /// Every account, by name.
    pub fn annotators(&self) -> Result<Vec<Annotator>, AnnotateError> {
        self.query_all(
            "annotators",
            &format!("SELECT {ANNOTATOR_COLUMNS} FROM annotators ORDER BY name"),
            [],
            annotator_row,
        )
    }

    /// Replaces the token of `name` (the old one and its sessions stop working) and returns
    /// the new token.
    pub fn rotate_token(&self, name: &str) -> Result<String, AnnotateError> {
        let annotator = self.known_annotator(name)?;
        let token = format!("{TOKEN_PREFIX}{}", random_secret());
        self.conn
            .execute(
                "UPDATE annotators SET token_sha256 = ?1 WHERE id = ?2",
                params![sha256_hex(&token), annotator.id],
            )
            .map_err(|e| self.err(e))?;
        self.drop_sessions(annotator.id)?;
        Ok(token)
    }

    /// Disables or re-enables `name`; disabling also ends its sessions.
    pub fn set_disabled(&self, name: &str, disabled: bool) -> Result<Annotator, AnnotateError> {
        let annotator = self.known_annotator(name)?;
        self.conn
            .execute(
                "UPDATE annotators SET disabled = ?1 WHERE id = ?2",
                params![disabled, annotator.id],
            )
            .map_err(|e| self.err(e))?;
        if disabled {
            self.drop_sessions(annotator.id)?;
        }
        self.known_annotator(name)
    }

    /// Makes `name` an admin (or an annotator again).
    pub fn set_admin(&self, name: &str, admin: bool) -> Result<Annotator, AnnotateError> {
        let annotator = self.known_annotator(name)?;
        self.conn
            .execute(
                "UPDATE annotators SET admin = ?1 WHERE id = ?2",
                params![admin, annotator.id],
            )
            .map_err(|e| self.err(e))?;
        self.known_annotator(name)
    }

    fn drop_sessions(&self, annotator_id: i64) -> Result<(), AnnotateError> {
        self.conn
            .execute(
                "DELETE FROM sessions WHERE annotator_id = ?1",
                [annotator_id],
            )
            .map(|_| ())
            .map_err(|e| self.err(e))
    }

    /// The enabled account whose token this is.
    pub fn authenticate(&self, token: &str) -> Result<Option<Annotator>, AnnotateError> {
        self.conn
            .query_row(
                &format!(
                    "SELECT {ANNOTATOR_COLUMNS} FROM annotators WHERE token_sha256 = ?1 AND disabled = 0"
                ),
                [sha256_hex(token)],
                annotator_row,
            )
            .optional()
            .map_err(|e| self.err(e))
    }

    /// Starts a session of `ttl_s` seconds for an annotator.
    pub fn create_session(&self, annotator_id: i64, ttl_s: i64) -> Result<Session, AnnotateError> {
        let session = Session {
            cookie: random_secret(),
            csrf: random_secret(),
            expires_at: now_unix() + ttl_s,
        };
        self.conn
            .execute("DELETE FROM sessions WHERE expires_at <= ?1", [now_unix()])
            .map_err(|e| self.err(e))?;
        self.conn
            .execute(
                "INSERT INTO sessions (id_sha256, annotator_id, csrf, expires_at) VALUES (?1, ?2, ?3, ?4)",
                params![sha256_hex(&session.cookie), annotator_id, session.csrf, session.expires_at],
            )
            .map_err(|e| self.err(e))?;
        Ok(session)
    }

    /// The annotator and CSRF token of a live session cookie.
    pub fn session(&self, cookie: &str) -> Result<Option<(Annotator, String)>, AnnotateError> {
        self.conn
            .query_row(
                "SELECT a.id, a.name, a.created_at, a.disabled, a.admin, s.csrf FROM sessions s \
                 JOIN annotators a ON a.id = s.annotator_id \
                 WHERE s.id_sha256 = ?1 AND s.expires_at > ?2 AND a.disabled = 0",
                params![sha256_hex(cookie), now_unix()],
                |r| Ok((annotator_row(r)?, r.get(5)?)),
            )
            .optional()
            .map_err(|e| self.err(e))
    }

    /// Ends a session.
    pub fn end_session(&self, cookie: &str) -> Result<(), AnnotateError> {
        self.conn
            .execute(
                "DELETE FROM sessions WHERE id_sha256 = ?1",
                [sha256_hex(cookie)],
            )
            .map(|_| ())
            .map_err(|e| db_err(&self.path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_hashed_rotated_and_disabled() {
        let dir = tempfile::tempdir().expect("tempdir");
        let store = Store::open_or_create(&dir.path().join("a.sqlite")).expect("opens");
        let (alice, token) = store.add_annotator("alice").expect("adds");
        assert!(token.starts_with(TOKEN_PREFIX) && token.len() == TOKEN_PREFIX.len() + 64);
        let stored: String = store
            .conn
            .query_row("SELECT token_sha256 FROM annotators", [], |r| r.get(0))
            .unwrap();
        assert_ne!(stored, token);
        assert_eq!(store.authenticate(&token).unwrap(), Some(alice.clone()));
        assert_eq!(store.authenticate("fda_wrong").unwrap(), None);
        assert!(matches!(
            store.add_annotator("alice"),
            Err(AnnotateError::Annotator { .. })
        ));
        assert!(matches!(
            store.add_annotator(" bob"),
            Err(AnnotateError::Annotator { .. })
        ));
        let session = store.create_session(alice.id, 60).unwrap();
        assert!(store.session(&session.cookie).unwrap().is_some());
        let new_token = store.rotate_token("alice").unwrap();
        assert_eq!(store.authenticate(&token).unwrap(), None);
        assert!(
            store.session(&session.cookie).unwrap().is_none(),
            "rotation ends sessions"
        );
        store.set_disabled("alice", true).unwrap();
        assert_eq!(store.authenticate(&new_token).unwrap(), None);
        let expired = store.create_session(alice.id, -1).unwrap();
        store.set_disabled("alice", false).unwrap();
        assert!(store.session(&expired.cookie).unwrap().is_none());
    }
}
