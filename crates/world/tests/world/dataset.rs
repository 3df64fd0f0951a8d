//! The dataset writer: logs of consecutive frames that the scorer pairs for extended comfort,
//! splits that keep a log together, determinism, and output folders that are never a mix.

use focusdrive_data::layout::{read_split, SAMPLES_FILE};
use focusdrive_pdm::dataset::{score_all, summarize};
use focusdrive_pdm::metrics::Version;
use focusdrive_pdm::prepare::PreparedScene;
use focusdrive_pdm::score::{ScoreOptions, Scorer};
use focusdrive_world::dataset::{check_output, is_log, write_world, Existing, Split, WorldConfig};
use focusdrive_world::WorldError;
use std::collections::HashMap;
use std::path::Path;

fn small(scenes: u64) -> WorldConfig {
    WorldConfig {
        scenes,
        seed: 20,
        width: 64,
        height: 36,
        ..WorldConfig::default()
    }
}

fn write(cfg: &WorldConfig, out: &Path) -> focusdrive_world::dataset::WorldSummary {
    write_world(cfg, out, Existing::Refuse, &|_| {}).expect("writes")
}

/// K = `max_foci`: navtrain samples keep at most K foci (the first K of the scene's ordered
/// ones), K = 1 writes no `extra_foci` at all, and navtest none.
#[test]
fn max_foci_caps_the_written_foci() {
    let dir = tempfile::tempdir().expect("tmp");
    let read = |k: usize| {
        let cfg = WorldConfig {
            max_foci: k,
            width: 512,
            height: 288,
            test_every: 4,
            ..small(24)
        };
        let out = dir.path().join(format!("k{k}"));
        let summary = write(&cfg, &out);
        let train = read_split(&summary.split_dir(Split::Train)).expect("reads");
        let test = read_split(&summary.split_dir(Split::Test)).expect("reads");
        assert!(test.samples.iter().all(|s| s.foci().count() == 0));
        let text = std::fs::read_to_string(summary.split_dir(Split::Train).join(SAMPLES_FILE))
            .expect("samples");
        (train.samples, text.contains("extra_foci"))
    };
    let (one, one_has_key) = read(1);
    let (three, _) = read(3);
    assert!(!one_has_key, "K = 1 writes single-focus files");
    let mut extra = 0;
    for (a, b) in one.iter().zip(&three) {
        assert_eq!(a.token, b.token);
        assert_eq!(
            a.focus, b.focus,
            "{}: the first focus does not depend on K",
            a.token
        );
        assert!(b.extra_foci.len() <= 2);
        extra += b.extra_foci.len();
    }
    assert!(extra > 0, "K = 3 wrote no extra focus on 18 scenes");
}

/// Issue #10: on a world of logs the scorer measures EC (it was always null), and the logged
/// human, who drives one consistent plan, scores a high EC.
#[test]
fn logs_give_a_measured_extended_comfort_and_the_human_drives_comfortably() {
    let dir = tempfile::tempdir().expect("tmp");
    let cfg = WorldConfig {
        log_share: 1.0,
        log_frames: 4,
        test_every: 0,
        ..small(6)
    };
    let summary = write(&cfg, &dir.path().join("w"));
    let train = &summary.splits[Split::Train.index()];
    assert_eq!((train.scenes, train.logs, train.frames), (6, 6, 24));
    let split = read_split(&summary.split_dir(Split::Train)).expect("reads back");
    let scorers: Vec<Scorer> = split
        .scenes
        .iter()
        .map(|s| Scorer::new(PreparedScene::new(s.clone()).expect("prepares")))
        .collect();
    let human: Vec<Vec<_>> = split
        .scenes
        .iter()
        .map(|s| s.human.clone().expect("a human trajectory"))
        .collect();
    let trajectories: Vec<Option<&[_]>> = human.iter().map(|h| Some(h.as_slice())).collect();
    let rows = score_all(&scorers, &trajectories, ScoreOptions::new(Version::V2));
    let table = summarize(&rows, Version::V2);
    assert_eq!(table.failed, 0);
    let (_, ec, n) = table
        .means
        .iter()
        .find(|(c, _, _)| *c == "ec")
        .copied()
        .expect("an ec column");
    // Every frame but the first of each log has a previous frame 0.5 s before it.
    assert_eq!(n, 6 * 3, "EC measured on {n} tokens");
    // The human keeps one plan from frame to frame; a hard brake can still fail EC (0.957 on
    // the README's 100 scenes).
    assert!(ec >= 0.85, "human EC {ec}");
    // Frames of a log share its name and step by 0.5 s.
    let mut by_log: HashMap<&str, Vec<i64>> = HashMap::new();
    for s in &split.samples {
        by_log.entry(&s.log_name).or_default().push(s.timestamp_us);
    }
    assert_eq!(by_log.len(), 6);
    for stamps in by_log.values() {
        assert!(
            stamps.windows(2).all(|w| w[1] - w[0] == 500_000),
            "{stamps:?}"
        );
    }
}

#[test]
fn a_log_stays_in_one_split() {
    let dir = tempfile::tempdir().expect("tmp");
    let cfg = WorldConfig {
        log_share: 0.5,
        log_frames: 3,
        test_every: 2,
        ..small(8)
    };
    let summary = write(&cfg, &dir.path().join("w"));
    let logs = (20..28).filter(|&s| is_log(s, 0.5)).count() as u64;
    assert_eq!(summary.splits[0].logs + summary.splits[1].logs, logs);
    assert!(logs > 0 && logs < 8, "seeds 20..28 give {logs} logs");
    let mut split_of_log: HashMap<String, &str> = HashMap::new();
    for name in ["navtrain", "navtest"] {
        let split = read_split(&dir.path().join("w").join(name)).expect("reads");
        for s in &split.samples {
            let seen = split_of_log.entry(s.log_name.clone()).or_insert(name);
            assert_eq!(*seen, name, "log {} in two splits", s.log_name);
        }
    }
    let frames: u64 = summary.splits.iter().map(|s| s.frames).sum();
    assert_eq!(frames, 8 + 2 * logs);
}

#[test]
fn the_same_config_writes_the_same_bytes() {
    let dir = tempfile::tempdir().expect("tmp");
    let cfg = WorldConfig {
        log_share: 0.5,
        ..small(5)
    };
    write(&cfg, &dir.path().join("a"));
    write(&cfg, &dir.path().join("b"));
    for f in [
        "navtrain/samples.jsonl",
        "navtrain/pdm_scenes.jsonl",
        "navtest/samples.jsonl",
    ] {
        assert_eq!(
            std::fs::read(dir.path().join("a").join(f)).expect("a"),
            std::fs::read(dir.path().join("b").join(f)).expect("b"),
            "{f}"
        );
    }
}

/// Issue #12: a non-empty output folder was extended, so the dataset was a mix of two runs.
#[test]
fn a_full_folder_is_refused_or_replaced_whole() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("w");
    write(&small(3), &out);
    let err = write_world(&small(2), &out, Existing::Refuse, &|_| {}).expect_err("refused");
    assert!(
        matches!(err, WorldError::NotEmpty { entries: 2, .. }),
        "{err:?}"
    );
    std::fs::write(out.join("stale.txt"), "old").expect("write");
    let cfg = WorldConfig {
        test_every: 0,
        ..small(2)
    };
    let summary = write_world(&cfg, &out, Existing::Replace, &|_| {}).expect("replaced");
    assert_eq!(summary.splits[0].scenes, 2);
    assert!(!out.join("stale.txt").exists() && !out.join("navtest").exists());
    let samples = std::fs::read_to_string(out.join("navtrain").join(SAMPLES_FILE)).expect("read");
    assert_eq!(samples.lines().count() as u64, summary.splits[0].frames);
    // Nothing but the dataset is left beside it.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .expect("list")
        .map(|e| e.expect("entry").file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("w")]);
}

/// Issue #12: settings are refused before anything is written (a seed overflow left a
/// half-written world; 100000×100000 aborted on allocation).
#[test]
fn bad_settings_are_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("w");
    // (config, field named by the error, or None for the seed overflow)
    let cases: Vec<(WorldConfig, Option<&str>)> = vec![
        (
            WorldConfig {
                width: 100_000,
                height: 100_000,
                ..small(1)
            },
            Some("width"),
        ),
        (
            WorldConfig {
                height: 16,
                ..small(1)
            },
            Some("height"),
        ),
        (
            WorldConfig {
                scenes: 0,
                ..small(1)
            },
            Some("scenes"),
        ),
        (
            WorldConfig {
                log_share: -0.1,
                ..small(1)
            },
            Some("log_share"),
        ),
        (
            WorldConfig {
                log_share: f64::NAN,
                ..small(1)
            },
            Some("log_share"),
        ),
        (
            WorldConfig {
                log_frames: 1,
                ..small(1)
            },
            Some("log_frames"),
        ),
        (
            WorldConfig {
                log_frames: 21,
                ..small(1)
            },
            Some("log_frames"),
        ),
        (
            WorldConfig {
                max_foci: 0,
                ..small(1)
            },
            Some("max_foci"),
        ),
        (
            WorldConfig {
                max_foci: 7,
                ..small(1)
            },
            Some("max_foci"),
        ),
        (
            WorldConfig {
                seed: u64::MAX,
                scenes: 2,
                ..small(1)
            },
            None,
        ),
    ];
    for (cfg, field) in cases {
        let err = write_world(&cfg, &out, Existing::Refuse, &|_| {}).expect_err("refused");
        match (&err, field) {
            (WorldError::Config { field: f, .. }, Some(want)) => assert_eq!(*f, want),
            (WorldError::SeedOverflow { .. }, None) => {}
            _ => panic!("{cfg:?}: {err:?}"),
        }
        assert!(!out.exists(), "{cfg:?} wrote something");
        assert_eq!(std::fs::read_dir(dir.path()).expect("list").count(), 0);
    }
    // The last seed itself is fine.
    let cfg = WorldConfig {
        seed: u64::MAX,
        ..small(1)
    };
    cfg.validate().expect("u64::MAX alone fits");
    check_output(&out, Existing::Refuse).expect("an absent folder is fine");
}
