//! `focusdrive gaze train|predict|eval` and `focusdrive demo`, run as a user runs them, on the
//! synthetic world.

use crate::common::{failed, focusdrive, ok, read_json, s, text};
use std::path::Path;

/// `gaze train --model tiny` on `data` into `out`, expected to fail; its stderr.
fn tiny_train_error(data: &Path, out: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "gaze",
        "train",
        "--data",
        s(data),
        "--model",
        "tiny",
        "--out",
        s(out),
    ];
    args.extend_from_slice(extra);
    failed(&focusdrive(&args))
}

/// `world generate` of `scenes` scenes from `seed` into `out`.
pub(crate) fn generate_world(out: &Path, scenes: &str, seed: &str) {
    ok(&focusdrive(&[
        "world",
        "generate",
        "--scenes",
        scenes,
        "--seed",
        seed,
        "--out",
        s(out),
        // Single frames: the frame counts below are per scene.
        "--log-share",
        "0",
    ]));
}

#[test]
fn train_resume_predict_and_eval_on_the_world() {
    let tmp = tempfile::tempdir().expect("tmp");
    let world = tmp.path().join("world");
    generate_world(&world, "10", "4");
    let w3da = world.join("w3da");
    let run = tmp.path().join("run");
    let train = |extra: &[&str]| {
        let mut args = vec![
            "gaze",
            "train",
            "--data",
            s(&w3da),
            "--model",
            "tiny",
            "--out",
            s(&run),
            "--max-steps",
            "4",
            "--save-every",
            "2",
            "--frame",
            "384x192",
            "--adapter-channels",
            "8",
            "--lr-vlm",
            "1e-3",
            "--lr-adapter",
            "3e-3",
        ];
        args.extend_from_slice(extra);
        focusdrive(&args)
    };
    let out = ok(&train(&[]));
    assert!(out.contains("trained 4 steps"), "{out}");
    assert!(out.contains("SYNTH") && out.contains("CC"), "{out}");
    assert!(run.join("base/tokenizer.json").is_file());
    assert!(run.join("checkpoint-4/state.json").is_file());
    assert!(run.join("model/focusdrive.json").is_file());
    // A second run finds the last checkpoint and does not train again.
    let again = ok(&train(&[]));
    assert!(again.contains("resumed from step 4"), "{again}");
    // Other settings on the same folder are refused.
    let err = failed(&train(&["--seed", "9"]));
    assert!(err.contains("another run"), "{err}");

    let frame = std::fs::read_dir(w3da.join("SYNTH/test/0001/raw_frames"))
        .expect("test frames")
        .next()
        .expect("one frame")
        .expect("entry")
        .path();
    let heat = tmp.path().join("heat.png");
    let overlay = tmp.path().join("overlay.png");
    let said = ok(&focusdrive(&[
        "gaze",
        "predict",
        "--model",
        s(&run.join("model")),
        "--image",
        s(&frame),
        "--scene",
        "A straight road.",
        "--out",
        s(&heat),
        "--overlay",
        s(&overlay),
        "--explain",
        "12",
    ]));
    // The heatmap line, then the generated completion (12 tokens of an untrained model).
    let lines: Vec<&str> = said.lines().collect();
    assert!(lines.len() >= 2 && lines[0].starts_with("wrote"), "{said}");
    let h = image::open(&heat).expect("heatmap").to_luma8();
    assert_eq!(h.dimensions(), (256, 256));
    let o = image::open(&overlay).expect("overlay");
    let f = image::open(&frame).expect("frame");
    assert_eq!((o.width(), o.height()), (f.width(), f.height()));

    // A frame without its record: the loader drops it, and the evaluation says so.
    let orphan = frame.with_file_name("999999.png");
    std::fs::copy(&frame, &orphan).expect("copy");
    let json = tmp.path().join("eval.json");
    let evaluated = focusdrive(&[
        "gaze",
        "eval",
        "--model",
        s(&run.join("model")),
        "--data",
        s(&w3da),
        "--baseline",
        "--json",
        s(&json),
    ]);
    let table = ok(&evaluated);
    assert!(table.contains("centre-bias baseline"), "{table}");
    let (_, said) = text(&evaluated);
    assert!(
        said.contains("1 of 3 frames left out by the W3DA loader's rules (1 × no <frame>.json)"),
        "{said}"
    );
    std::fs::remove_file(&orphan).expect("remove");
    let v = read_json(&json);
    for who in ["model", "centre_bias"] {
        let cc = v[who]["All"]["cc"].as_f64().expect("a CC");
        assert!((-1.0..=1.0).contains(&cc), "{who}: {cc}");
    }
    assert_eq!(v["frames"].as_u64(), Some(2));
    assert_eq!(v["dropped_frames"].as_u64(), Some(1));
    let per_map = tmp.path().join("frames.jsonl");
    ok(&focusdrive(&[
        "gaze",
        "eval",
        "--model",
        s(&run.join("model")),
        "--data",
        s(&w3da),
        "--per-map",
        s(&per_map),
    ]));
    let rows: Vec<serde_json::Value> = std::fs::read_to_string(&per_map)
        .expect("per-map file")
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    assert_eq!(rows.len(), 2);
    assert!(rows[0]["key"].as_str().unwrap().starts_with("SYNTH/test/"));
    // The mean of the frames' CC is the table's (one group, no skipped frame here).
    let mean_cc = rows.iter().map(|r| r["cc"].as_f64().unwrap()).sum::<f64>() / 2.0;
    let table_cc = v["model"]["All"]["cc"].as_f64().unwrap();
    assert!((mean_cc - table_cc).abs() < 1e-4, "{mean_cc} vs {table_cc}");
    // The exported model and the last checkpoint predict the same map.
    let heat2 = tmp.path().join("heat2.png");
    ok(&focusdrive(&[
        "gaze",
        "predict",
        "--model",
        s(&run.join("checkpoint-4")),
        "--image",
        s(&frame),
        "--scene",
        "A straight road.",
        "--out",
        s(&heat2),
    ]));
    assert_eq!(
        std::fs::read(&heat).unwrap(),
        std::fs::read(&heat2).unwrap()
    );
}

#[test]
fn bad_input_is_named() {
    let tmp = tempfile::tempdir().expect("tmp");
    let missing = tmp.path().join("nowhere");
    let err = tiny_train_error(&missing, &tmp.path().join("r"), &[]);
    assert!(err.contains("nowhere"), "{err}");
    let err = tiny_train_error(tmp.path(), &tmp.path().join("r"), &["--frame", "10x10"]);
    assert!(err.contains("--frame"), "{err}");
    // A plain Qwen3-VL directory is not a trained gaze model.
    let qwen =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../model/tests/fixtures/qwen3vl-tiny/model");
    let err = failed(&focusdrive(&[
        "gaze",
        "predict",
        "--model",
        s(&qwen),
        "--image",
        s(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/gaze/gt/BDDA/0005.png")),
        "--scene",
        "x",
        "--out",
        s(&tmp.path().join("h.png")),
    ]));
    assert!(err.contains("not a trained gaze model"), "{err}");
}

/// The demo setting, smaller: the trained tiny model must beat the centre-bias baseline on CC.
#[test]
fn demo_beats_the_centre_bias_baseline_on_cc() {
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("demo");
    let stdout = ok(&focusdrive(&[
        "demo",
        "--out",
        s(&out),
        "--scenes",
        "60",
        "--epochs",
        "4",
        "--gaze-only",
    ]));
    assert!(stdout.contains("## Table 1"), "{stdout}");
    let v = read_json(&out.join("report.json"));
    let cc = |row: usize| {
        v["gaze"][row]["columns"]
            .as_array()
            .expect("columns")
            .iter()
            .find(|c| c[0] == "cc")
            .and_then(|c| c[1]["mean"].as_f64())
            .unwrap_or_else(|| panic!("no CC in row {row}: {}", v["gaze"]))
    };
    assert_eq!(v["gaze"][1]["row"], "Centre bias");
    let (model, base) = (cc(0), cc(1));
    assert!(model > base, "model CC {model} vs centre bias {base}");
    let claim = v["claims"]
        .as_array()
        .expect("claims")
        .iter()
        .find(|c| c["spec"]["metric"] == "gaze_cc")
        .expect("the gaze claim");
    // The claim's paired mean difference is the difference of the table's means up to the
    // reference's `sum / (count + 1e-5)` in the latter.
    let paired = claim["ours"]["mean"].as_f64().expect("Δ");
    assert!(
        (paired - (model - base)).abs() < 1e-5,
        "{paired} vs {}",
        model - base
    );
    assert!(out.join("report.md").is_file() && out.join("recipe.json").is_file());
    let overlays: Vec<_> = std::fs::read_dir(out.join("seed-0/overlays"))
        .expect("overlays")
        .collect();
    assert!(overlays.len() >= 4);
}

/// A Hugging Face Qwen3-VL directory (the transformers-made golden fixture) trains as it is:
/// projector and adapter start fresh, and the exported model carries them.
#[test]
fn a_plain_qwen3vl_checkpoint_trains_with_fresh_heads() {
    let tmp = tempfile::tempdir().expect("tmp");
    let world = tmp.path().join("world");
    generate_world(&world, "5", "1");
    let qwen =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../model/tests/fixtures/qwen3vl-tiny/model");
    let run = tmp.path().join("run");
    let out = ok(&focusdrive(&[
        "gaze",
        "train",
        "--data",
        s(&world.join("w3da")),
        "--model",
        s(&qwen),
        "--out",
        s(&run),
        "--max-steps",
        "2",
        "--frame",
        "256x144",
        "--eval-split",
        "none",
    ]));
    assert!(out.contains("trained 2 steps"), "{out}");
    let header = std::fs::read(run.join("model/model.safetensors")).expect("weights");
    let text = String::from_utf8_lossy(&header[..header.len().min(1 << 16)]);
    for name in [
        "vis_norm.weight",
        "vis_proj.0.weight",
        "gaze_adapter.output.weight",
    ] {
        assert!(text.contains(name), "{name} missing from the export");
    }
    // Weights get the permissions of every other file written (not the safetensors crate's
    // private temporary file's 0600).
    #[cfg(unix)]
    for dir in ["model", "checkpoint-2", "base"] {
        use std::os::unix::fs::PermissionsExt;
        let dir = run.join(dir);
        if !dir.is_dir() {
            continue;
        }
        let mode = |f: &str| {
            let m = std::fs::metadata(dir.join(f))
                .expect(f)
                .permissions()
                .mode();
            m & 0o777
        };
        let written = ["focusdrive.json", "state.json", "config.json"]
            .into_iter()
            .find(|f| dir.join(f).is_file())
            .expect("a file we write");
        for weights in ["model.safetensors", "optimizer.safetensors"] {
            if dir.join(weights).is_file() {
                assert_eq!(
                    mode(weights),
                    mode(written),
                    "{}",
                    dir.join(weights).display()
                );
            }
        }
    }
}

#[test]
fn an_unknown_device_is_named() {
    let tmp = tempfile::tempdir().expect("tmp");
    let data = tmp.path().join("data");
    let err = tiny_train_error(&data, &tmp.path().join("r"), &["--device", "tpu"]);
    assert!(err.contains("--device") && err.contains("tpu"), "{err}");
}

/// The learned-reference-ID ablation and PaDT's robust CE are reachable from `gaze train`.
#[test]
fn learned_reference_ids_and_robust_ce_train_from_the_cli() {
    let tmp = tempfile::tempdir().expect("tmp");
    let world = tmp.path().join("world");
    generate_world(&world, "5", "2");
    let run = tmp.path().join("run");
    let out = ok(&focusdrive(&[
        "gaze",
        "train",
        "--data",
        s(&world.join("w3da")),
        "--model",
        "tiny",
        "--out",
        s(&run),
        "--max-steps",
        "2",
        "--frame",
        "256x144",
        "--eval-split",
        "none",
        "--reference",
        "learned-id",
        "--table-size",
        "200",
        "--robust-ce",
    ]));
    assert!(out.contains("trained 2 steps"), "{out}");
    let cfg = read_json(&run.join("model/focusdrive.json"));
    assert_eq!(cfg["padt"]["variant"], "learned_id");
    assert_eq!(cfg["padt"]["learned_id_rows"], 200);
    // Training settings live in the run's identity, not in the model description.
    assert!(cfg.get("robust_ce").is_none() && cfg["padt"].get("robust_ce").is_none());
    let identity = read_json(&run.join("run.json"));
    assert_eq!(
        identity["settings"]["settings"]["robust_ce"], true,
        "{identity}"
    );
    let weights = std::fs::read(run.join("model/model.safetensors")).expect("weights");
    let header = String::from_utf8_lossy(&weights[..weights.len().min(1 << 16)]);
    assert!(
        header.contains("vrt_id_embed.weight"),
        "no learned table in the export"
    );
}

/// A run killed mid-training resumes only as the same run: another `--data` or another
/// `--model` (one changed byte of the weights) is refused, naming the field that differs, and
/// the original command then continues from the checkpoint it left.
#[test]
fn a_killed_run_resumes_only_with_its_own_data_and_model() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (world_a, world_b) = (tmp.path().join("a"), tmp.path().join("b"));
    generate_world(&world_a, "5", "1");
    generate_world(&world_b, "5", "2");
    let fixture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../model/tests/fixtures/qwen3vl-tiny/model");
    let other_model = tmp.path().join("other-model");
    std::fs::create_dir_all(&other_model).expect("mkdir");
    for e in std::fs::read_dir(&fixture).expect("fixture") {
        let e = e.expect("entry");
        std::fs::copy(e.path(), other_model.join(e.file_name())).expect("copy");
    }
    let weights = other_model.join("model.safetensors");
    let mut bytes = std::fs::read(&weights).expect("weights");
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    std::fs::write(&weights, bytes).expect("write");
    let run = tmp.path().join("run");
    let args = |data: &Path, model: &Path| -> Vec<String> {
        [
            "gaze",
            "train",
            "--data",
            s(&data.join("w3da")),
            "--model",
            s(model),
            "--out",
            s(&run),
            "--max-steps",
            "30",
            "--save-every",
            "1",
            "--frame",
            "256x144",
            "--eval-split",
            "none",
        ]
        .iter()
        .map(|a| a.to_string())
        .collect()
    };
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_focusdrive"))
        .args(args(&world_a, &fixture))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("starts");
    let started = std::time::Instant::now();
    while !run.join("checkpoint-2/state.json").is_file() {
        assert!(
            started.elapsed().as_secs() < 300,
            "no checkpoint-2 after 300 s"
        );
        assert!(child.try_wait().expect("wait").is_none(), "ended early");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    child.kill().expect("SIGKILL");
    child.wait().expect("reaped");
    let refused = |data: &Path, model: &Path| {
        let a = args(data, model);
        failed(&focusdrive(
            &a.iter().map(String::as_str).collect::<Vec<_>>(),
        ))
    };
    // Each refusal names the identity that differs and a file of it, old → new.
    let err = refused(&world_b, &fixture);
    assert!(
        err.contains("a run on other files: `settings.train.files`") && err.contains(" changed ("),
        "{err}"
    );
    let err = refused(&world_a, &other_model);
    assert!(
        err.contains("a run on other files: `model`") && err.contains(" changed ("),
        "{err}"
    );
    // The refusals changed nothing: the original run goes on from its last checkpoint.
    assert!(
        !run.join("model").exists(),
        "the run finished before it was killed"
    );
    let resume = args(&world_a, &fixture);
    let out = ok(&focusdrive(
        &resume.iter().map(String::as_str).collect::<Vec<_>>(),
    ));
    assert!(out.contains("resumed from step"), "{out}");
    assert!(run.join("model/model.safetensors").is_file());
}
