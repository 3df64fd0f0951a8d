//! The bad-input suite: one row per case in `fixtures/bad_input/cases.json` — a command line,
//! the exit code it must end with, a fragment its output must contain, and the files that must
//! not exist afterwards. Every row runs in a fresh temporary folder; after every row no
//! temporary (`*.tmp`) or partial (`.*.partial-*`) file may be left anywhere in it.
//!
//! Placeholders in rows: `{tmp}` (the row's folder), `{fixtures}` (this suite's fixture folder),
//! `{crates}` (the workspace's `crates/` folder). A row may prepare its folder with `setup`
//! steps: `["mkdir", path]`, `["write", path, text]`, `["copy", from, to]` (a file or a folder),
//! `["png", path, width, height, level]` (an 8-bit gray image of one level),
//! `["field", jsonl, line, field, to, prefix]` (writes `prefix` + the JSON of `field` of line
//! `line` of a JSONL file), `["replace", path, from, to]` (text, in place) and
//! `["focusdrive", args…]` (a command that must succeed, e.g. the run a row resumes); `env` sets
//! environment variables of the run (a launch environment); `"once": true` asks that the
//! fragment occur only once (a cause said twice).

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn crates_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("crates/")
        .to_path_buf()
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/bad_input")
}

fn expand(text: &str, tmp: &Path) -> String {
    text.replace("{tmp}", &tmp.display().to_string())
        .replace("{fixtures}", &fixtures().display().to_string())
        .replace("{crates}", &crates_dir().display().to_string())
}

fn strings(v: &Value, tmp: &Path) -> Vec<String> {
    v.as_array()
        .map(|a| {
            a.iter()
                .map(|x| match x {
                    Value::String(s) => expand(s, tmp),
                    other => other.to_string(),
                })
                .collect()
        })
        .unwrap_or_default()
}

fn copy_all(from: &Path, to: &Path) {
    if from.is_dir() {
        std::fs::create_dir_all(to).expect("mkdir");
        for e in std::fs::read_dir(from).expect("list") {
            let e = e.expect("entry");
            copy_all(&e.path(), &to.join(e.file_name()));
        }
    } else {
        if let Some(p) = to.parent() {
            std::fs::create_dir_all(p).expect("mkdir");
        }
        std::fs::copy(from, to).expect("copy");
    }
}

fn setup(step: &[String]) {
    let p = |i: usize| PathBuf::from(&step[i]);
    let parent = |path: &Path| {
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d).expect("mkdir");
        }
    };
    match step[0].as_str() {
        "mkdir" => std::fs::create_dir_all(p(1)).expect("mkdir"),
        "write" => {
            parent(&p(1));
            std::fs::write(p(1), &step[2]).expect("write")
        }
        "copy" => copy_all(&p(1), &p(2)),
        "png" => {
            let n = |i: usize| step[i].parse::<u32>().expect("a number");
            parent(&p(1));
            image::GrayImage::from_pixel(n(2), n(3), image::Luma([n(4) as u8]))
                .save(p(1))
                .expect("png")
        }
        "field" => {
            let text = std::fs::read_to_string(p(1)).expect("jsonl");
            let line = text
                .lines()
                .nth(step[2].parse().expect("a line index"))
                .expect("the line");
            let v: Value = serde_json::from_str(line).expect("JSON");
            parent(&p(4));
            std::fs::write(p(4), format!("{}{}\n", step[5], v[&step[3]])).expect("write")
        }
        "replace" => {
            let text = std::fs::read_to_string(p(1)).expect("read");
            assert!(text.contains(&step[2]), "{}: no `{}`", step[1], step[2]);
            std::fs::write(p(1), text.replace(&step[2], &step[3])).expect("write")
        }
        "focusdrive" => {
            let out = Command::new(env!("CARGO_BIN_EXE_focusdrive"))
                .args(&step[1..])
                .env("RUST_LOG", "warn")
                .output()
                .expect("focusdrive runs");
            assert!(
                out.status.success(),
                "setup `focusdrive {}` failed: {}",
                step[1..].join(" "),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        other => panic!("unknown setup step `{other}`"),
    }
}

/// Files left by an interrupted or failed write.
fn leftovers(dir: &Path, found: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if name.ends_with(".tmp") || name.contains(".partial-") || name.contains(".old-") {
            found.push(path.clone());
        }
        if path.is_dir() {
            leftovers(&path, found);
        }
    }
}

#[test]
fn every_bad_input_is_refused_clearly_and_leaves_nothing_behind() {
    let text = std::fs::read_to_string(fixtures().join("cases.json")).expect("cases.json");
    let cases: Vec<Value> = serde_json::from_str(&text).expect("cases.json parses");
    assert!(cases.len() >= 20, "only {} cases", cases.len());
    let mut failures = Vec::new();
    for case in &cases {
        let name = case["name"].as_str().expect("name");
        let tmp = tempfile::tempdir().expect("tmp");
        for step in case["setup"].as_array().into_iter().flatten() {
            setup(&strings(step, tmp.path()));
        }
        let args = strings(&case["args"], tmp.path());
        let mut command = Command::new(env!("CARGO_BIN_EXE_focusdrive"));
        for (var, value) in case["env"].as_object().into_iter().flatten() {
            command.env(var, value.as_str().expect("env values are strings"));
        }
        let out = command
            .args(&args)
            .env("RUST_LOG", "warn")
            .output()
            .expect("focusdrive runs");
        let said = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        let code = case["code"].as_i64().expect("code") as i32;
        let fragment = expand(case["message"].as_str().expect("message"), tmp.path());
        let mut problems = Vec::new();
        if out.status.code() != Some(code) {
            problems.push(format!("exit {:?}, expected {code}", out.status.code()));
        }
        if !said.contains(&fragment) {
            problems.push(format!("output lacks `{fragment}`"));
        }
        if case["once"].as_bool() == Some(true) && said.matches(&fragment).count() > 1 {
            problems.push(format!("output says `{fragment}` more than once"));
        }
        for p in strings(&case["absent"], tmp.path()) {
            if Path::new(&p).exists() {
                problems.push(format!("{p} exists"));
            }
        }
        for p in strings(&case["present"], tmp.path()) {
            if !Path::new(&p).exists() {
                problems.push(format!("{p} is gone"));
            }
        }
        let mut left = Vec::new();
        leftovers(tmp.path(), &mut left);
        if !left.is_empty() {
            problems.push(format!("left behind: {left:?}"));
        }
        if !problems.is_empty() {
            failures.push(format!(
                "{name}: {}\n  focusdrive {}\n  said: {said}",
                problems.join("; "),
                args.join(" ")
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

/// Every count flag that sizes an allocation names its upper bound in its help, and the bound
/// is the owning library's constant.
#[test]
fn bounded_flags_name_their_bound_in_the_help() {
    use focusdrive_model::gaze::MAX_ADAPTER_CHANNELS;
    use focusdrive_model::qwen3vl::MAX_NEW_TOKENS;
    use focusdrive_train::plan::MAX_GROUP;
    use focusdrive_train::{MAX_BATCH_SIZE, MAX_GRAD_ACCUM};
    let help = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_focusdrive"))
            .args(args)
            .arg("--help")
            .output()
            .expect("focusdrive runs");
        assert!(out.status.success(), "{args:?} --help");
        String::from_utf8_lossy(&out.stdout)
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ")
    };
    let tokens = format!("1 to {MAX_NEW_TOKENS}");
    for (args, bounds) in [
        (
            &["plan", "sft"][..],
            vec![
                format!("at most {MAX_BATCH_SIZE}"),
                format!("at most {MAX_GRAD_ACCUM}"),
                tokens.clone(),
            ],
        ),
        (
            &["plan", "grpo"],
            vec![format!("from 2 to {MAX_GROUP}"), tokens.clone()],
        ),
        (&["plan", "predict"], vec![tokens.clone()]),
        (&["plan", "eval"], vec![tokens.clone()]),
        (&["chat"], vec![tokens.clone()]),
        (&["annotate", "screen"], vec![tokens.clone()]),
        (
            &["gaze", "predict"],
            vec![format!("N from 1 to {MAX_NEW_TOKENS}")],
        ),
        (
            &["gaze", "train"],
            vec![
                format!("at most {MAX_ADAPTER_CHANNELS}"),
                format!("at most {MAX_BATCH_SIZE}"),
            ],
        ),
    ] {
        let text = help(args);
        for bound in bounds {
            assert!(text.contains(&bound), "{args:?} --help lacks `{bound}`");
        }
    }
}
