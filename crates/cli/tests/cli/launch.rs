//! `focusdrive launch`: the ranks' environment, a failing rank stopping the others, and a
//! data parallel `gaze train` of two CPU ranks ending where one process of twice the batch ends.

use crate::common::{failed, focusdrive, ok, s};
use crate::gaze::generate_world;
use std::time::{Duration, Instant};

#[test]
fn every_rank_gets_the_launch_environment() {
    let tmp = tempfile::tempdir().expect("tmp");
    let script = r#"echo "$RANK $WORLD_SIZE $LOCAL_RANK $MASTER_ADDR $MASTER_PORT $CUDA_VISIBLE_DEVICES" > "$0/rank$RANK""#;
    ok(&focusdrive(&[
        "launch",
        "--gpus",
        "3",
        "--",
        "sh",
        "-c",
        script,
        s(tmp.path()),
    ]));
    let lines: Vec<Vec<String>> = (0..3)
        .map(|r| {
            std::fs::read_to_string(tmp.path().join(format!("rank{r}")))
                .expect("every rank ran")
                .split_whitespace()
                .map(String::from)
                .collect()
        })
        .collect();
    for (r, fields) in lines.iter().enumerate() {
        let r = r.to_string();
        assert_eq!(fields[..4], [r.as_str(), "3", r.as_str(), "127.0.0.1"]);
        assert_eq!(fields[5], r, "each rank sees only its GPU");
        assert!(fields[4].parse::<u16>().unwrap() > 0);
        assert_eq!(fields[4], lines[0][4], "one MASTER_PORT");
    }
}

#[test]
fn a_failing_rank_stops_the_others_and_is_named() {
    let script = r#"if [ "$RANK" = 1 ]; then exit 3; fi; exec sleep 60"#;
    let started = Instant::now();
    let err = failed(&focusdrive(&[
        "launch", "--gpus", "2", "--", "sh", "-c", script,
    ]));
    assert!(
        started.elapsed() < Duration::from_secs(30),
        "{:?}",
        started.elapsed()
    );
    assert!(err.contains("rank 1 of 2 exited with status 3"), "{err}");
    let err = failed(&focusdrive(&[
        "launch",
        "--gpus",
        "2",
        "--",
        "/nonexistent/program",
    ]));
    assert!(
        err.contains("starting rank 0: `/nonexistent/program`"),
        "{err}"
    );
}

/// Two CPU ranks of batch 1 write the model one process of batch 2 writes, byte for byte (the
/// gradient sums run in the same order); rank 0 alone reports.
#[test]
fn two_launched_cpu_ranks_train_the_model_one_process_of_twice_the_batch_trains() {
    let tmp = tempfile::tempdir().expect("tmp");
    let world = tmp.path().join("world");
    generate_world(&world, "6", "4");
    let w3da = world.join("w3da");
    let train = |out: &str, batch: &str| -> Vec<String> {
        [
            "gaze",
            "train",
            "--data",
            s(&w3da),
            "--model",
            "tiny",
            "--out",
            s(&tmp.path().join(out)),
            "--max-steps",
            "2",
            "--batch-size",
            batch,
            "--frame",
            "384x192",
            "--adapter-channels",
            "8",
            "--device",
            "cpu",
        ]
        .map(String::from)
        .to_vec()
    };
    let solo = ok(&focusdrive(
        &train("solo", "2")
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    ));
    let mut launch = vec![
        "launch".to_string(),
        "--gpus".into(),
        "2".into(),
        "--".into(),
    ];
    launch.push(env!("CARGO_BIN_EXE_focusdrive").into());
    launch.extend(train("dp", "1"));
    let dp = ok(&focusdrive(
        &launch.iter().map(String::as_str).collect::<Vec<_>>(),
    ));
    assert_eq!(
        dp.matches("trained 2 steps").count(),
        1,
        "rank 0 alone reports: {dp}"
    );
    assert!(solo.contains("trained 2 steps"), "{solo}");
    let weights =
        |out: &str| std::fs::read(tmp.path().join(out).join("model/model.safetensors")).unwrap();
    assert!(
        weights("solo") == weights("dp"),
        "the launched run's weights differ"
    );
    let log = |out: &str| std::fs::read_to_string(tmp.path().join(out).join("log.jsonl")).unwrap();
    assert_eq!(log("solo"), log("dp"));
}

/// A launcher that is killed takes its ranks with it (Linux: the kernel signals them).
#[cfg(target_os = "linux")]
#[test]
fn ranks_do_not_outlive_a_killed_launcher() {
    let tmp = tempfile::tempdir().expect("tmp");
    let script =
        r#"echo $$ > "$0/pid$RANK.tmp" && mv "$0/pid$RANK.tmp" "$0/pid$RANK" && exec sleep 60"#;
    let mut launcher = std::process::Command::new(env!("CARGO_BIN_EXE_focusdrive"))
        .args([
            "launch",
            "--gpus",
            "2",
            "--",
            "sh",
            "-c",
            script,
            s(tmp.path()),
        ])
        .spawn()
        .expect("launch starts");
    let pid_file = |r: usize| tmp.path().join(format!("pid{r}"));
    let started = Instant::now();
    while !(pid_file(0).exists() && pid_file(1).exists()) {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "the ranks did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let pids: Vec<String> = (0..2)
        .map(|r| {
            std::fs::read_to_string(pid_file(r))
                .unwrap()
                .trim()
                .to_string()
        })
        .collect();
    launcher.kill().expect("kill the launcher");
    launcher.wait().expect("reap the launcher");
    let alive = |pid: &str| {
        std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .map(|stat| !stat.contains(") Z "))
            .unwrap_or(false)
    };
    let killed = Instant::now();
    while pids.iter().any(|p| alive(p)) {
        assert!(
            killed.elapsed() < Duration::from_secs(10),
            "ranks {pids:?} outlived the launcher"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}
