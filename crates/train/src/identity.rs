//! What a run is: content hashes of its data and base model, and the first difference between
//! two run identities.
//!
//! What it is: a resumed run must continue the same run — the same data, the same base model,
//! the same settings that change its result. A run records [`files_identity`] of the files its
//! task reads (relative paths, sizes and BLAKE3 content hashes, combined in path order) and of
//! its base model directory, with its settings; [`first_difference`] names the field whose value
//! differs (`old → new`) when a resume is refused. Beside the combined hash a files identity
//! records its root and every file (`root`, `per_file`: [`FileRecord`]); these are not compared
//! (a moved data folder with the same content is the same run, and identities recorded before
//! per-file records still match), but when the combined hash differs [`data_change`] names each
//! file added, removed or changed ([`DataChange`]).
//! What it is not: a cache — every resume hashes the files again (in parallel); on the synthetic
//! world this takes milliseconds, on NAVSIM navtrain it reads every image once.

use crate::error::{Result, TrainError};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// The keys of a files identity that are recorded but not compared.
const RECORDS: [&str; 2] = ["root", "per_file"];

/// One file of a files identity: its path relative to the root, its size and its BLAKE3 hash.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileRecord {
    /// The path relative to the identity's root (`/`-separated).
    pub path: String,
    /// The size in bytes.
    pub bytes: u64,
    /// The BLAKE3 hash of the content (64 hex digits).
    pub blake3: String,
}

impl std::fmt::Display for FileRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} B, {}", self.bytes, short_hash(&self.blake3))
    }
}

/// The identity of a set of files under `root`: `{"files", "bytes", "blake3", "root",
/// "per_file"}`, where the hash covers every file's path relative to `root`, its size and its
/// content hash, in path order, and `per_file` lists the same per file ([`FileRecord`]).
pub fn files_identity(root: &Path, files: &[PathBuf]) -> Result<Value> {
    let mut rel: Vec<(String, &PathBuf)> = files
        .iter()
        .map(|f| {
            let r = f.strip_prefix(root).unwrap_or(f);
            (r.to_string_lossy().replace('\\', "/"), f)
        })
        .collect();
    rel.sort();
    rel.dedup_by(|a, b| a.0 == b.0);
    let hashed: Vec<(u64, blake3::Hash)> = rel
        .par_iter()
        .map(|(_, path)| {
            let bytes = std::fs::read(path).map_err(|e| TrainError::io(path, e))?;
            Ok((bytes.len() as u64, blake3::hash(&bytes)))
        })
        .collect::<Result<_>>()?;
    let mut all = blake3::Hasher::new();
    let mut total = 0u64;
    let mut per_file = Vec::with_capacity(rel.len());
    for ((name, _), (len, hash)) in rel.iter().zip(&hashed) {
        all.update(name.as_bytes());
        all.update(&[0]);
        all.update(&len.to_le_bytes());
        all.update(hash.as_bytes());
        total += len;
        per_file.push(FileRecord {
            path: name.clone(),
            bytes: *len,
            blake3: hash.to_hex().to_string(),
        });
    }
    let root = std::path::absolute(root).unwrap_or_else(|_| root.to_path_buf());
    Ok(json!({
        "files": rel.len(),
        "bytes": total,
        "blake3": all.finalize().to_hex().to_string(),
        "root": root.to_string_lossy(),
        "per_file": per_file,
    }))
}

/// The identity of a model directory: every regular file directly inside it (config files,
/// tokenizer, weights, `focusdrive.json`).
pub fn dir_identity(dir: &Path) -> Result<Value> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| TrainError::io(dir, e))? {
        let entry = entry.map_err(|e| TrainError::io(dir, e))?;
        let path = entry.path();
        let hidden = entry.file_name().to_string_lossy().starts_with('.');
        if path.is_file() && !hidden {
            files.push(path);
        }
    }
    files_identity(dir, &files)
}

/// One difference between two identities: the JSON path and both values.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Difference {
    /// Dotted path of the field, e.g. `run.batch_size` or `data.blake3`.
    pub field: String,
    /// Its value in the recorded run (`absent` when missing).
    pub old: String,
    /// Its value now.
    pub new: String,
}

impl std::fmt::Display for Difference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}`: {} → {}", self.field, self.old, self.new)
    }
}

/// Every leaf field whose value differs between `old` and `new`, in key order.
pub fn differences(old: &Value, new: &Value) -> Vec<Difference> {
    let mut out = Vec::new();
    walk("", old, new, &mut out);
    out
}

/// The first of [`differences`], if any.
pub fn first_difference(old: &Value, new: &Value) -> Option<Difference> {
    differences(old, new).into_iter().next()
}

fn short(v: Option<&Value>) -> String {
    match v {
        None => "absent".into(),
        Some(v) => {
            let s = v.to_string();
            if s.chars().count() > 80 {
                format!("{}…", s.chars().take(80).collect::<String>())
            } else {
                s
            }
        }
    }
}

fn walk(path: &str, old: &Value, new: &Value, out: &mut Vec<Difference>) {
    let join = |k: &str| {
        if path.is_empty() {
            k.to_string()
        } else {
            format!("{path}.{k}")
        }
    };
    match (old, new) {
        (Value::Object(a), Value::Object(b)) => {
            let records = is_files_identity(a) && is_files_identity(b);
            let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                if records && RECORDS.contains(&k.as_str()) {
                    continue;
                }
                match (a.get(k), b.get(k)) {
                    (Some(x), Some(y)) => walk(&join(k), x, y, out),
                    (x, y) => out.push(Difference {
                        field: join(k),
                        old: short(x),
                        new: short(y),
                    }),
                }
            }
        }
        (a, b) if a != b => out.push(Difference {
            field: if path.is_empty() {
                ".".into()
            } else {
                path.into()
            },
            old: short(Some(a)),
            new: short(Some(b)),
        }),
        _ => {}
    }
}

/// Whether `map` is a files identity (the combined keys of [`files_identity`]).
fn is_files_identity(map: &serde_json::Map<String, Value>) -> bool {
    ["files", "bytes", "blake3"]
        .iter()
        .all(|k| map.contains_key(*k))
}

/// The first 12 hex digits of a hash.
fn short_hash(hash: &str) -> &str {
    hash.get(..12).unwrap_or(hash)
}

/// A files identity as recorded: the combined values, and the records that are not compared.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FilesIdentity {
    /// The number of files.
    pub files: usize,
    /// Their total size in bytes.
    pub bytes: u64,
    /// The combined hash (see [`files_identity`]).
    pub blake3: String,
    /// The folder the paths are relative to (absent in identities recorded before it was).
    #[serde(default)]
    pub root: Option<String>,
    /// Every file (absent in identities recorded before per-file records).
    #[serde(default)]
    pub per_file: Option<Vec<FileRecord>>,
}

impl FilesIdentity {
    fn summary(&self) -> String {
        format!(
            "{} files, {} B, {}",
            self.files,
            self.bytes,
            short_hash(&self.blake3)
        )
    }
}

/// One file that differs between two files identities.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FileChange {
    /// A file the recorded identity lacks.
    Added(FileRecord),
    /// A recorded file that is gone.
    Removed(FileRecord),
    /// A file whose size or content differs.
    Changed {
        /// As recorded.
        old: FileRecord,
        /// As now.
        new: FileRecord,
    },
}

impl FileChange {
    /// The file's path relative to its root.
    pub fn path(&self) -> &str {
        match self {
            Self::Added(r) | Self::Removed(r) | Self::Changed { new: r, .. } => &r.path,
        }
    }
}

impl std::fmt::Display for FileChange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Added(r) => write!(f, "{} added ({r})", r.path),
            Self::Removed(r) => write!(f, "{} removed (was {r})", r.path),
            Self::Changed { old, new } => write!(f, "{} changed ({old} → {new})", new.path),
        }
    }
}

/// The files of a run's data (or model) that differ from what its identity recorded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DataChange {
    /// Dotted path of the files identity, e.g. `settings.train.files`.
    pub field: String,
    /// As recorded.
    pub old: FilesIdentity,
    /// As now.
    pub new: FilesIdentity,
    /// Each file added, removed or changed, in path order; `None` when the recorded identity
    /// predates per-file records.
    pub files: Option<Vec<FileChange>>,
}

/// How many changed files a message lists.
const LISTED: usize = 8;

impl std::fmt::Display for DataChange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}`", self.field)?;
        match (&self.old.root, &self.new.root) {
            (Some(a), Some(b)) if a != b => write!(f, " (root {a} → {b})")?,
            (_, Some(b)) => write!(f, " (under {b})")?,
            _ => {}
        }
        let Some(files) = &self.files else {
            return write!(
                f,
                ": {} → {}; the run predates per-file records, so the file that changed is not known",
                self.old.summary(),
                self.new.summary()
            );
        };
        if files.is_empty() {
            return write!(
                f,
                ": {} → {}, though no recorded file differs",
                self.old.summary(),
                self.new.summary()
            );
        }
        let listed: Vec<String> = files.iter().take(LISTED).map(|c| c.to_string()).collect();
        write!(f, ": {}", listed.join("; "))?;
        if files.len() > LISTED {
            write!(f, "; and {} more", files.len() - LISTED)?;
        }
        Ok(())
    }
}

/// The files identity at `field` of `identity` (a dotted path), when there is one.
fn files_at(identity: &Value, field: &str) -> Option<FilesIdentity> {
    let mut v = identity;
    for key in field.split('.') {
        v = v.get(key)?;
    }
    serde_json::from_value(v.clone()).ok()
}

/// The file-by-file difference between two files identities (added, removed, changed, in path
/// order; `None` when `old` has no per-file records).
fn file_changes(old: &FilesIdentity, new: &FilesIdentity) -> Option<Vec<FileChange>> {
    use std::collections::BTreeMap;
    let by_path = |records: &[FileRecord]| -> BTreeMap<String, FileRecord> {
        records
            .iter()
            .map(|r| (r.path.clone(), r.clone()))
            .collect()
    };
    let old = by_path(old.per_file.as_deref()?);
    let new = by_path(new.per_file.as_deref().unwrap_or_default());
    let mut paths: Vec<&String> = old.keys().chain(new.keys()).collect();
    paths.sort();
    paths.dedup();
    Some(
        paths
            .into_iter()
            .filter_map(|p| match (old.get(p), new.get(p)) {
                (Some(a), Some(b)) if a == b => None,
                (Some(a), Some(b)) => Some(FileChange::Changed {
                    old: a.clone(),
                    new: b.clone(),
                }),
                (Some(a), None) => Some(FileChange::Removed(a.clone())),
                (None, Some(b)) => Some(FileChange::Added(b.clone())),
                (None, None) => None,
            })
            .collect(),
    )
}

/// When `diff` (a difference between `old` and `new`) lies in a files identity — its combined
/// hash, size or count — the files that changed there.
pub fn data_change(old: &Value, new: &Value, diff: &Difference) -> Option<DataChange> {
    let (field, leaf) = diff.field.rsplit_once('.').unwrap_or(("", &diff.field));
    if field.is_empty() || !["files", "bytes", "blake3"].contains(&leaf) {
        return None;
    }
    let (old, new) = (files_at(old, field)?, files_at(new, field)?);
    Some(DataChange {
        field: field.to_string(),
        files: file_changes(&old, &new),
        old,
        new,
    })
}

/// The change between the files identity recorded at `field` of `recorded` and `now` (a
/// [`files_identity`]), when the recorded one exists and its combined hash differs.
pub fn recorded_data_change(recorded: &Value, field: &str, now: &Value) -> Option<DataChange> {
    let old = files_at(recorded, field)?;
    let new: FilesIdentity = serde_json::from_value(now.clone()).ok()?;
    (old.blake3 != new.blake3 || old.bytes != new.bytes || old.files != new.files).then(|| {
        DataChange {
            field: field.to_string(),
            files: file_changes(&old, &new),
            old,
            new,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_the_differing_leaf() {
        let old = json!({"run": {"batch_size": 1, "seed": 0}, "data": {"blake3": "aa"}});
        let new = json!({"run": {"batch_size": 2, "seed": 0}, "data": {"blake3": "aa"}, "x": 1});
        let d = differences(&old, &new);
        assert_eq!(d.len(), 2);
        assert_eq!(d[0].to_string(), "`run.batch_size`: 1 → 2");
        assert_eq!(d[1].field, "x");
        assert_eq!(d[1].old, "absent");
        assert_eq!(first_difference(&old, &old), None);
    }

    #[test]
    fn content_changes_change_the_identity() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.txt");
        std::fs::write(&a, "one").unwrap();
        let first = files_identity(dir.path(), std::slice::from_ref(&a)).unwrap();
        assert_eq!(first["files"], 1);
        std::fs::write(&a, "two").unwrap();
        let second = files_identity(dir.path(), std::slice::from_ref(&a)).unwrap();
        assert_ne!(first["blake3"], second["blake3"]);
        assert_eq!(first["bytes"], second["bytes"]);
    }

    #[test]
    fn records_are_not_compared_and_name_the_changed_file() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.txt"), dir.path().join("b.txt"));
        std::fs::write(&a, "one").unwrap();
        std::fs::write(&b, "two").unwrap();
        let first = files_identity(dir.path(), &[a.clone(), b.clone()]).unwrap();
        let per_file = first["per_file"].as_array().unwrap();
        assert_eq!(per_file.len(), 2);
        assert_eq!(per_file[0]["path"], "a.txt");
        assert_eq!(per_file[0]["bytes"], 3);
        // An identity recorded before per-file records (and another root) is the same one.
        let mut old = json!({"data": first.clone()});
        old["data"].as_object_mut().unwrap().remove("per_file");
        old["data"]["root"] = json!("elsewhere");
        assert_eq!(
            first_difference(&old, &json!({"data": first.clone()})),
            None
        );
        // A changed file is named with both sizes and hashes; an old record says it predates.
        std::fs::write(&b, "three").unwrap();
        let now = json!({"data": files_identity(dir.path(), &[a, b]).unwrap()});
        let was = json!({"data": first});
        let diff = first_difference(&was, &now).unwrap();
        assert_eq!(diff.field, "data.blake3");
        let change = data_change(&was, &now, &diff).unwrap();
        let files = change.files.clone().unwrap();
        assert_eq!(files.len(), 1);
        match &files[0] {
            FileChange::Changed { old, new } => {
                assert_eq!((old.path.as_str(), old.bytes, new.bytes), ("b.txt", 3, 5));
                assert_eq!(old.blake3, blake3::hash(b"two").to_hex().to_string());
                assert_eq!(new.blake3, blake3::hash(b"three").to_hex().to_string());
            }
            other => panic!("{other:?}"),
        }
        let text = change.to_string();
        assert!(text.contains("b.txt changed (3 B, "), "{text}");
        assert!(text.contains(" → 5 B, "), "{text}");
        let unrecorded = data_change(&old, &now, &diff).unwrap();
        assert_eq!(unrecorded.files, None);
        assert!(unrecorded.to_string().contains("predates per-file records"));
    }
}
