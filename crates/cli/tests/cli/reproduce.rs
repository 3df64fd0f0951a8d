//! `focusdrive reproduce` killed (SIGKILL) once a stage has finished and started again with the
//! same flags: the finished runs are reused (their checkpoints untouched, the log says the
//! training runs resume at their last step) and `report.json` equals the one of an
//! uninterrupted run in another folder, timings aside.

use crate::common::{ok, read_json, s};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime};

/// Two seeds, a tiny world and budgets: per seed the world, FocusDrive's reference warm-up, its
/// SFT run and that run's plan evaluation.
const FLAGS: &[&str] = &[
    "--seeds",
    "2",
    "--scenes",
    "10",
    "--planner-sft-only",
    "--warmup-epochs",
    "1",
    "--sft-epochs",
    "1",
    "--max-new-tokens",
    "40",
    "--overlays",
    "1",
];

/// The stage line the kill waits for: seed 0's evaluation begins, so its SFT run has finished.
const KILL_AT: &str = "seed 0: eval sft focusdrive-warmup";

/// The runs of seed 0 finished before the kill.
const FINISHED: [&str; 2] = ["warmup-focusdrive", "sft-focusdrive-warmup"];

/// Longest wait for the kill's stage line.
const KILL_DEADLINE: Duration = Duration::from_secs(300);

fn reproduce(out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_focusdrive"));
    c.args([
        "reproduce",
        "--log",
        "focusdrive_train=info",
        "--out",
        s(out),
    ])
    .args(FLAGS);
    c
}

/// Runs `reproduce` into `out` and kills it once a line of its stderr contains `line`; returns
/// the stderr read until then.
fn killed_at(out: &Path, line: &str) -> String {
    let mut child = reproduce(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the focusdrive binary runs");
    let stderr = child.stderr.take().expect("stderr");
    let (tx, rx) = mpsc::channel();
    let reader = std::thread::spawn(move || {
        for l in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(l).is_err() {
                break;
            }
        }
    });
    let started = Instant::now();
    let mut seen = String::new();
    loop {
        let left = KILL_DEADLINE.saturating_sub(started.elapsed());
        match rx.recv_timeout(left) {
            Ok(l) => {
                seen.push_str(&l);
                seen.push('\n');
                if l.contains(line) {
                    break;
                }
            }
            Err(e) => {
                let _ = child.kill();
                let _ = child.wait();
                panic!("no line `{line}` ({e:?}) after {KILL_DEADLINE:?}; stderr:\n{seen}");
            }
        }
    }
    child.kill().expect("SIGKILL");
    let status = child.wait().expect("wait");
    drop(rx);
    reader.join().expect("stderr reader");
    assert_eq!(
        std::os::unix::process::ExitStatusExt::signal(&status),
        Some(9),
        "{status:?}"
    );
    seen
}

/// Every file under `dir` with its modification time and bytes.
fn files(dir: &Path) -> BTreeMap<PathBuf, (SystemTime, Vec<u8>)> {
    let mut out = BTreeMap::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let p = e.expect("entry").path();
            if p.is_dir() {
                todo.push(p);
            } else {
                let m = std::fs::metadata(&p)
                    .and_then(|m| m.modified())
                    .expect("mtime");
                out.insert(p.clone(), (m, std::fs::read(&p).expect("read")));
            }
        }
    }
    out
}

/// A run folder's checkpoints (`checkpoint-<step>/`), their files with times and bytes.
fn checkpoints(run: &Path) -> BTreeMap<PathBuf, (SystemTime, Vec<u8>)> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(run).unwrap_or_else(|e| panic!("{}: {e}", run.display())) {
        let p = e.expect("entry").path();
        if p.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("checkpoint-"))
        {
            out.extend(files(&p));
        }
    }
    assert!(!out.is_empty(), "{}: no checkpoint", run.display());
    out
}

/// The report without its timings (`seconds`, which no two runs share).
fn without_timings(v: serde_json::Value) -> serde_json::Value {
    match v {
        serde_json::Value::Object(map) => map
            .into_iter()
            .filter(|(k, _)| k != "seconds")
            .map(|(k, x)| (k, without_timings(x)))
            .collect(),
        serde_json::Value::Array(items) => items.into_iter().map(without_timings).collect(),
        other => other,
    }
}

#[test]
fn reproduce_killed_after_a_stage_resumes_reusing_finished_runs_to_the_same_report() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (straight, resumed) = (tmp.path().join("straight"), tmp.path().join("resumed"));
    ok(&reproduce(&straight).output().expect("runs"));

    let before_kill = killed_at(&resumed, KILL_AT);
    assert!(
        !resumed.join("report.json").exists(),
        "killed before the report"
    );
    let plan = resumed.join("seed-0/plan");
    let kept: Vec<_> = FINISHED
        .iter()
        .map(|run| checkpoints(&plan.join(run)))
        .collect();
    let world = files(&resumed.join("seed-0/world"));

    let again = reproduce(&resumed).output().expect("runs");
    ok(&again);
    let log = String::from_utf8_lossy(&again.stderr);
    for (run, kept) in FINISHED.iter().zip(&kept) {
        assert!(
            &checkpoints(&plan.join(run)) == kept,
            "{run}: a finished run's checkpoint was written again"
        );
        let dir = plan.join(run).display().to_string();
        assert!(
            log.lines()
                .any(|l| l.contains("resuming") && l.contains(&dir)),
            "{run} is not reported resumed; stderr:\n{log}\nbefore the kill:\n{before_kill}"
        );
    }
    assert!(
        files(&resumed.join("seed-0/world")) == world,
        "the world was written again"
    );
    assert_eq!(
        without_timings(read_json(&resumed.join("report.json"))),
        without_timings(read_json(&straight.join("report.json"))),
        "the resumed report differs from the uninterrupted one"
    );
}
