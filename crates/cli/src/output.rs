//! Output helpers shared by all subcommands: output-path checks, atomic file writes, pictures
//! in the format their extension names, progress, and counted nouns.
//!
//! Nothing a user asked for is half-written: every output path is checked before any work
//! starts ([`check_output_file`]), every output file is written to a temporary sibling and
//! renamed into place once complete ([`write_atomic`]; the temporary file is removed when
//! anything fails), and every long job reports its progress ([`Progress`]).

use anyhow::{bail, Context, Result};
use focusdrive_model::qwen3vl::MAX_NEW_TOKENS;
use focusdrive_train::paths::{check_outputs, OutputKind};
use focusdrive_train::TrainError;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::Path;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The folder a file at `path` goes to (`.` for a bare file name).
fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// The nearest existing ancestor of `dir` (itself when it exists).
fn existing_ancestor(dir: &Path) -> Option<&Path> {
    dir.ancestors()
        .find(|a| a.exists() || a.as_os_str().is_empty())
        .map(|a| {
            if a.as_os_str().is_empty() {
                Path::new(".")
            } else {
                a
            }
        })
}

/// Whether we can create files in the existing folder `dir` (tried, not guessed from mode
/// bits, which say nothing for root or ACLs).
fn writable_dir(dir: &Path) -> bool {
    let probe = dir.join(format!(".focusdrive-probe-{}", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            true
        }
        Err(_) => false,
    }
}

/// Checks, before any work, that a file can be written at `path` (named `flag` in errors):
/// it is not a folder, its parent folder exists or can be created, and we may write there.
/// Creates nothing.
pub fn check_output_file(path: &Path, flag: &str) -> Result<()> {
    if path.as_os_str().is_empty() || path.file_name().is_none() {
        bail!("{flag} `{}`: not a file path", path.display());
    }
    if path.is_dir() {
        bail!("{flag} {}: is a folder; give a file path", path.display());
    }
    check_parent(parent_dir(path), path, flag)
}

/// Checks, before any work, that the folder `dir` (named `flag` in errors) is a folder or
/// can be created where it is. Creates nothing; whether it may already hold files is the
/// caller's rule.
pub fn check_output_dir(dir: &Path, flag: &str) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        bail!("{flag} {}: exists and is not a folder", dir.display());
    }
    if dir.is_dir() {
        if !writable_dir(dir) {
            bail!("{flag} {}: folder is not writable", dir.display());
        }
        return Ok(());
    }
    check_parent(parent_dir(dir), dir, flag)
}

fn check_parent(parent: &Path, path: &Path, flag: &str) -> Result<()> {
    let Some(base) = existing_ancestor(parent) else {
        bail!("{flag} {}: no existing parent folder", path.display());
    };
    if !base.is_dir() {
        bail!(
            "{flag} {}: {} is not a folder, so the output cannot be created below it",
            path.display(),
            base.display()
        );
    }
    if !writable_dir(base) {
        bail!(
            "{flag} {}: cannot create files in {}",
            path.display(),
            base.display()
        );
    }
    Ok(())
}

/// Refuses, before any work, an output (`(flag, path)`; `None`: not given) that is one of
/// `inputs` or lies inside one, naming both (`focusdrive_train::paths::check_outputs`, the check
/// the library runs share).
pub fn check_not_input(
    outputs: &[(&'static str, Option<&Path>)],
    inputs: &[(&'static str, &Path)],
) -> Result<()> {
    let outputs: Vec<_> = outputs
        .iter()
        .filter_map(|&(flag, path)| path.map(|p| ((flag, p), OutputKind::Plain)))
        .collect();
    Ok(check_outputs(&outputs, inputs)?)
}

/// A library's refusal of a setting (`field` = value) said with the flag that gave it, from
/// `flags` (`(field, flag)`); any other error as it is.
pub fn setting_error(e: TrainError, flags: &[(&str, &str)]) -> anyhow::Error {
    let flag = |field: &str| {
        flags
            .iter()
            .find(|(f, _)| *f == field)
            .map(|(_, flag)| *flag)
    };
    match &e {
        TrainError::InvalidSetting {
            field,
            value,
            expected,
        } => {
            if let Some(flag) = flag(field) {
                return anyhow::anyhow!("{flag} {value}: {expected}");
            }
        }
        TrainError::Meaningless {
            setting,
            value,
            other,
            other_value,
            reason,
        } => {
            if let (Some(flag), Some(other)) = (flag(setting), flag(other)) {
                let value = value.as_ref().map(|v| format!(" {v}")).unwrap_or_default();
                return anyhow::anyhow!(
                    "{flag}{value} with {other} {other_value}: {reason}; leave out one of them"
                );
            }
        }
        TrainError::TooLarge { field, value, max } => {
            if let Some(flag) = flag(field) {
                return anyhow::anyhow!("{flag} {value}: at most {max}");
            }
        }
        _ => {}
    }
    e.into()
}

/// Checks a generated-token limit given as `flag` before any work: from 1 to the model crate's
/// `MAX_NEW_TOKENS` (the KV cache is allocated for it before the first token).
pub fn check_max_new_tokens(n: usize, flag: &str) -> Result<()> {
    if n == 0 {
        bail!("{flag} 0: at least 1");
    }
    if n > MAX_NEW_TOKENS {
        bail!("{flag} {n}: at most {MAX_NEW_TOKENS} (the KV cache is allocated for it)");
    }
    Ok(())
}

/// Writes `bytes` to `path` atomically: a temporary sibling, synced, then renamed
/// (`focusdrive_train::runs::write_atomic`). On any failure the temporary file is removed and
/// `path` is left as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    if path.is_dir() {
        bail!("{}: is a folder; give a file path", path.display());
    }
    Ok(focusdrive_train::runs::write_atomic(path, bytes)?)
}

/// Checks before any work that `path` (named `flag`) can receive a picture: a file path whose
/// extension names a format we write.
pub fn check_image_output(path: &Path, flag: &str) -> Result<()> {
    focusdrive_imageio::OutputFormat::from_path(path).with_context(|| flag.to_string())?;
    check_output_file(path, flag)
}

/// `n` followed by the noun in the right number: `1 scene`, `2 scenes`.
pub fn counted(n: impl Into<u64>, one: &str, many: &str) -> String {
    let n = n.into();
    format!("{n} {}", if n == 1 { one } else { many })
}

/// Seconds between two progress lines when stderr is not a terminal.
pub const LINE_EVERY: Duration = Duration::from_secs(10);

/// Progress of a long job over a known number of items: a bar on stderr when stderr is a
/// terminal; otherwise one line on stderr every [`LINE_EVERY`] while items complete (items,
/// rate, ETA and the caller's fields), and a closing line. On by default; safe to update from
/// many threads.
pub struct Progress {
    what: String,
    len: u64,
    started: Instant,
    bar: Option<ProgressBar>,
    lines: Mutex<LineState>,
}

struct LineState {
    done: u64,
    fields: String,
    last_line: Instant,
}

fn format_duration(s: f64) -> String {
    if !s.is_finite() {
        return "?".into();
    }
    let s = s.round() as u64;
    match s {
        0..=59 => format!("{s} s"),
        60..=3599 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600) / 60),
    }
}

impl Progress {
    /// Starts the progress of `len` items, called `what` (`scenes`, `steps`).
    pub fn new(len: u64, what: &str) -> Self {
        Self::with_terminal(len, what, std::io::stderr().is_terminal())
    }

    fn with_terminal(len: u64, what: &str, terminal: bool) -> Self {
        let bar = terminal.then(|| {
            let bar = ProgressBar::new(len);
            bar.set_style(
                ProgressStyle::with_template(
                    "{prefix:>10} [{bar:40}] {pos}/{len} {per_sec} ETA {eta} {msg}",
                )
                .expect("static progress template")
                .progress_chars("=> "),
            );
            bar.set_prefix(what.to_string());
            bar
        });
        let now = Instant::now();
        Self {
            what: what.to_string(),
            len,
            started: now,
            bar,
            lines: Mutex::new(LineState {
                done: 0,
                fields: String::new(),
                last_line: now,
            }),
        }
    }

    fn state(&self) -> std::sync::MutexGuard<'_, LineState> {
        // A panic elsewhere cannot leave the counters inconsistent: recover them.
        self.lines.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The one-line report of `done` items so far.
    fn line(&self, done: u64, fields: &str) -> String {
        let elapsed = self.started.elapsed().as_secs_f64();
        let rate = done as f64 / elapsed.max(1e-9);
        let eta = if done == 0 {
            f64::NAN
        } else {
            (self.len.saturating_sub(done)) as f64 / rate
        };
        let pct = if self.len == 0 {
            100.0
        } else {
            100.0 * done as f64 / self.len as f64
        };
        let mut s = format!(
            "{}: {done}/{} ({pct:.0} %), {rate:.2}/s, ETA {}",
            self.what,
            self.len,
            format_duration(eta)
        );
        if !fields.is_empty() {
            s.push_str(", ");
            s.push_str(fields);
        }
        s
    }

    fn update(&self, f: impl FnOnce(&mut LineState)) {
        let mut st = self.state();
        f(&mut st);
        if let Some(bar) = &self.bar {
            bar.set_position(st.done);
            bar.set_message(st.fields.clone());
        } else if st.last_line.elapsed() >= LINE_EVERY && st.done < self.len {
            st.last_line = Instant::now();
            eprintln!("{}", self.line(st.done, &st.fields));
        }
    }

    /// One more item completed.
    pub fn inc(&self) {
        self.update(|st| st.done += 1);
    }

    /// `done` items completed so far (a resumed run starts past 0), with the caller's fields.
    pub fn set_done(&self, done: u64, fields: impl Into<String>) {
        let fields = fields.into();
        self.update(|st| {
            st.done = done;
            st.fields = fields;
        });
    }

    /// Caller fields shown after the counts, e.g. `loss 0.4121`.
    pub fn set_fields(&self, fields: impl Into<String>) {
        let fields = fields.into();
        self.update(|st| st.fields = fields);
    }

    /// Ends the progress: the bar is cleared; without a terminal, a closing line says how
    /// many items took how long (only for jobs that ran past one [`LINE_EVERY`]).
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
            return;
        }
        let elapsed = self.started.elapsed();
        if elapsed >= LINE_EVERY {
            let done = self.state().done;
            eprintln!(
                "{}: {done}/{} done in {}",
                self.what,
                self.len,
                format_duration(elapsed.as_secs_f64())
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counted_nouns() {
        assert_eq!(counted(1u64, "scene", "scenes"), "1 scene");
        assert_eq!(counted(0u64, "scene", "scenes"), "0 scenes");
        assert_eq!(
            counted(2u64, "trajectory", "trajectories"),
            "2 trajectories"
        );
    }

    #[test]
    fn progress_lines_report_rate_and_eta() {
        let p = Progress::with_terminal(100, "scenes", false);
        let line = p.line(0, "");
        assert!(
            line.starts_with("scenes: 0/100 (0 %)") && line.ends_with("ETA ?"),
            "{line}"
        );
        let line = p.line(50, "loss 0.5");
        assert!(line.starts_with("scenes: 50/100 (50 %)"), "{line}");
        assert!(line.ends_with(", loss 0.5"), "{line}");
        assert_eq!(format_duration(75.0), "1 min 15 s");
        assert_eq!(format_duration(7260.0), "2 h 01 min");
    }

    #[test]
    fn a_failed_write_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().expect("tmp");
        let target = dir.path().join("out.json");
        std::fs::create_dir(&target).expect("a folder in the way");
        assert!(write_atomic(&target, b"{}").is_err());
        let left: Vec<_> = std::fs::read_dir(dir.path())
            .expect("list")
            .map(|e| e.expect("entry").file_name())
            .collect();
        assert_eq!(left, vec![std::ffi::OsString::from("out.json")]);
    }

    #[test]
    fn output_checks_create_nothing() {
        let dir = tempfile::tempdir().expect("tmp");
        let deep = dir.path().join("a/b/c.json");
        check_output_file(&deep, "--out").expect("creatable");
        assert!(!dir.path().join("a").exists());
        let file = dir.path().join("f");
        std::fs::write(&file, "x").expect("write");
        let below_a_file = file.join("x.json");
        let err = check_output_file(&below_a_file, "--out").expect_err("below a file");
        assert!(err.to_string().contains("is not a folder"), "{err}");
        let err = check_output_file(dir.path(), "--json").expect_err("a folder");
        assert!(err.to_string().starts_with("--json"), "{err}");
    }
}
