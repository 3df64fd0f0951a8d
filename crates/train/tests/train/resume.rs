//! A resume on other data names the file that changed: an image and a samples line, through
//! `run.json` and through the tiny base's origin; a run recorded before per-file records still
//! resumes on the same data, and on other data says which combined hash changed. Also: a run
//! refused before it starts leaves its folder as it was (the tiny base it wrote is removed), and
//! settings one of which makes the other meaningless are refused before any work.

use super::world::write_split;
use focusdrive_format::Variant;
use focusdrive_train::dist::Solo;
use focusdrive_train::identity::FileChange;
use focusdrive_train::plan::{DecodeSettings, LmKind, LmSettings, PlanTask};
use focusdrive_train::runs::{lm_run, LmRun, ModelSource, RunSetup};
use focusdrive_train::{Bookkeeping, FitSummary, RunConfig, TrainError, Warmup};
use serde_json::Value;
use std::path::{Path, PathBuf};

type Summary = focusdrive_train::Result<FitSummary<focusdrive_train::plan::LmReport>>;

/// Two SFT steps from a fresh tiny base on `root`'s `navtrain`, into `out`.
fn sft(root: &Path, out: &Path) -> Summary {
    sft_with(root, out, 1e-3)
}

/// [`sft`] at learning rate `lr`.
fn sft_with(root: &Path, out: &Path, lr: f64) -> Summary {
    let (run, setup) = sft_parts(root, out, lr);
    lm_run(&run, &setup, &Solo, |_| {})
}

/// The run and set-up of [`sft_with`].
fn sft_parts(root: &Path, out: &Path, lr: f64) -> (LmRun, RunSetup) {
    let run = LmRun {
        kind: LmKind::Sft,
        data: root.to_path_buf(),
        split: "navtrain".into(),
        eval_split: None,
        base: ModelSource::Tiny,
        variant: Variant::FocusDrive,
        frame: None,
        settings: LmSettings {
            lr,
            ..LmSettings::default()
        },
        decode: DecodeSettings::default(),
    };
    let config = RunConfig {
        epochs: None,
        steps: Some(2),
        batch_size: 1,
        grad_accum: 1,
        warmup: Warmup::Steps(1),
        seed: 3,
        ..PlanTask::preset(LmKind::Sft)
    };
    let setup = RunSetup {
        book: Bookkeeping {
            save_every: 1,
            ..Bookkeeping::new(out)
        },
        ..RunSetup::cpu(config, out)
    };
    (run, setup)
}

/// A world of two training scenes: `(its temporary folder, the data root inside it)`.
fn two_scene_world() -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("world");
    write_split(&root, "navtrain", 0..2);
    (tmp, root)
}

/// A world of two training scenes and an SFT run on it interrupted after its first step:
/// `(the folder holding both, the data root, the run)`.
fn interrupted_sft() -> (tempfile::TempDir, PathBuf, PathBuf) {
    let (tmp, root) = two_scene_world();
    let out = tmp.path().join("run");
    sft(&root, &out).unwrap();
    interrupt(&out);
    (tmp, root, out)
}

/// Interrupts a finished run after its first step: only `checkpoint-1` is left.
fn interrupt(out: &Path) {
    std::fs::remove_dir_all(out.join("checkpoint-2")).unwrap();
    std::fs::remove_dir_all(out.join("model")).unwrap();
}

/// The image of the first sample with one pixel changed (same size, other content).
fn change_one_pixel(path: &Path) {
    let mut img = image::open(path).unwrap().to_rgb8();
    let p = img.get_pixel_mut(0, 0);
    p.0[0] = p.0[0].wrapping_add(1);
    img.save(path).unwrap();
}

fn size(path: &Path) -> u64 {
    std::fs::metadata(path).unwrap().len()
}

#[test]
fn a_resume_on_a_changed_image_or_samples_line_names_the_file() {
    let (_tmp, root, out) = interrupted_sft();
    let split = root.join("navtrain");

    // One image: the tiny base's corpus is the same, so run.json refuses, naming the image.
    let samples = std::fs::read_to_string(split.join("samples.jsonl")).unwrap();
    let first: Value = serde_json::from_str(samples.lines().next().unwrap()).unwrap();
    let image = first["image"].as_str().unwrap().to_string();
    let image_path = split.join(&image);
    let original = std::fs::read(&image_path).unwrap();
    change_one_pixel(&image_path);
    let err = sft(&root, &out).expect_err("a changed image");
    let TrainError::DataChanged { path, change } = &err else {
        panic!("{err}");
    };
    assert_eq!(path, &out.join("run.json"));
    assert_eq!(change.field, "settings.train.files");
    let files = change.files.as_ref().expect("per-file records");
    assert_eq!(files.len(), 1, "{err}");
    let FileChange::Changed { old, new } = &files[0] else {
        panic!("{err}");
    };
    assert_eq!(old.path, image);
    assert_eq!(old.bytes, original.len() as u64);
    assert_eq!(old.blake3, blake3::hash(&original).to_hex().to_string());
    assert_eq!(new.bytes, size(&image_path));
    assert_eq!(
        new.blake3,
        blake3::hash(&std::fs::read(&image_path).unwrap())
            .to_hex()
            .to_string()
    );
    let text = err.to_string();
    assert!(text.contains(&format!("{image} changed (")), "{text}");
    assert!(
        text.contains(&old.blake3[..12]) && text.contains(&new.blake3[..12]),
        "{text}"
    );
    std::fs::write(&image_path, &original).unwrap();

    // One samples line (an object's description): the corpus differs, so the tiny base is
    // refused, naming what differs in its origin and the samples file with both sizes.
    let edited = samples.replacen("\"description\":\"", "\"description\":\"old ", 1);
    assert_ne!(edited, samples);
    std::fs::write(split.join("samples.jsonl"), &edited).unwrap();
    let err = sft(&root, &out).expect_err("a changed samples line");
    let TrainError::OtherBase {
        have, want, data, ..
    } = &err
    else {
        panic!("{err}");
    };
    assert_ne!(have.corpus_fnv1a, want.corpus_fnv1a);
    let change = data.as_ref().expect("the data that differs from run.json");
    let files = change.files.as_ref().expect("per-file records");
    assert_eq!(files.len(), 1, "{err}");
    let FileChange::Changed { old, new } = &files[0] else {
        panic!("{err}");
    };
    assert_eq!(old.path, "samples.jsonl");
    assert_eq!(
        (old.bytes, new.bytes),
        (samples.len() as u64, edited.len() as u64)
    );
    let text = err.to_string();
    let corpus = format!(
        "corpus {} texts, hash {} → {} texts, hash {}",
        have.corpus_texts, have.corpus_fnv1a, want.corpus_texts, want.corpus_fnv1a
    );
    assert!(text.contains(&corpus), "{text}");
    assert!(
        text.contains(&format!("samples.jsonl changed ({} B, ", samples.len()))
            && text.contains(&format!(" → {} B, ", edited.len())),
        "{text}"
    );

    // The same data again: the run resumes from its checkpoint.
    std::fs::write(split.join("samples.jsonl"), &samples).unwrap();
    assert_eq!(sft(&root, &out).unwrap().resumed_from, 1);
}

/// Removes the per-file records (and the root) from every files identity in `v`, as
/// `run.json` and `state.json` were written before them.
fn strip_records(v: &mut Value) -> usize {
    let mut stripped = 0;
    match v {
        Value::Object(map) => {
            if map.contains_key("blake3") && map.remove("per_file").is_some() {
                map.remove("root");
                stripped += 1;
            }
            for child in map.values_mut() {
                stripped += strip_records(child);
            }
        }
        Value::Array(items) => {
            for child in items {
                stripped += strip_records(child);
            }
        }
        _ => {}
    }
    stripped
}

fn edit_json(path: &Path, edit: impl FnOnce(&mut Value) -> usize) -> usize {
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let n = edit(&mut v);
    std::fs::write(path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    n
}

#[test]
fn a_run_recorded_before_per_file_records_resumes_and_names_the_combined_hash() {
    let (_tmp, root, out) = interrupted_sft();
    // Data and base model identities, in run.json and in the checkpoint.
    assert_eq!(edit_json(&out.join("run.json"), strip_records), 2);
    assert_eq!(
        edit_json(&out.join("checkpoint-1/state.json"), strip_records),
        2
    );
    let recorded: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    let combined = recorded["settings"]["train"]["files"]["blake3"]
        .as_str()
        .unwrap()
        .to_string();
    let resumed = sft(&root, &out).expect("the same data resumes");
    assert_eq!(resumed.resumed_from, 1);
    assert!(
        !std::fs::read_to_string(out.join("run.json"))
            .unwrap()
            .contains("per_file"),
        "run.json is kept as it was"
    );

    interrupt(&out);
    let split = root.join("navtrain");
    let samples = std::fs::read_to_string(split.join("samples.jsonl")).unwrap();
    let first: Value = serde_json::from_str(samples.lines().next().unwrap()).unwrap();
    change_one_pixel(&split.join(first["image"].as_str().unwrap()));
    let err = sft(&root, &out).expect_err("a changed image");
    let TrainError::DataChanged { change, .. } = &err else {
        panic!("{err}");
    };
    assert_eq!(change.files, None);
    assert_eq!(change.old.blake3, combined);
    assert_ne!(change.new.blake3, combined);
    let text = err.to_string();
    assert!(text.contains(&combined[..12]), "{text}");
    assert!(text.contains(&change.new.blake3[..12]), "{text}");
    assert!(text.contains("predates per-file records"), "{text}");
}

#[test]
fn a_run_refused_before_it_starts_leaves_its_folder_as_it_was() {
    let (tmp, root) = two_scene_world();
    // A new folder: the tiny base is written (the learning rate is checked by the task, after
    // the base model loads), then removed with the folder.
    let out = tmp.path().join("run");
    let err = sft_with(&root, &out, -1.0).expect_err("a negative learning rate");
    assert!(
        matches!(&err, TrainError::InvalidSetting { field: "lr", .. }),
        "{err}"
    );
    assert!(
        !out.exists(),
        "{:?}",
        std::fs::read_dir(&out).map(|d| d.count())
    );
    // A folder that held something: only the base goes.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    sft_with(&root, &out, -1.0).expect_err("a negative learning rate");
    let left: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, ["notes.txt"]);
    // A run that started keeps its base and run.json when a later resume is refused.
    sft(&root, &out).unwrap();
    interrupt(&out);
    sft_with(&root, &out, -1.0).expect_err("a negative learning rate");
    assert!(out.join("base/tiny.json").is_file() && out.join("run.json").is_file());
}

/// A setting another makes meaningless is refused by the library before any work, naming both:
/// the robust CE with a variant without references, a periodic evaluation without an
/// evaluation split.
#[test]
fn a_setting_another_makes_meaningless_is_refused_before_any_work() {
    let (tmp, root) = two_scene_world();
    let out = tmp.path().join("run");
    let (mut run, setup) = sft_parts(&root, &out, 1e-3);
    run.variant = Variant::TextCot;
    run.settings.robust_ce = true;
    match lm_run(&run, &setup, &Solo, |_| {}) {
        Err(TrainError::Meaningless {
            setting: "robust_ce",
            value: None,
            other: "variant",
            other_value,
            ..
        }) => assert_eq!(other_value, "text-cot"),
        other => panic!("expected the robust CE refused with text-cot, got {other:?}"),
    }
    let (run, mut setup) = sft_parts(&root, &out, 1e-3);
    setup.book.eval_every = 5;
    match lm_run(&run, &setup, &Solo, |_| {}) {
        Err(TrainError::Meaningless {
            setting: "eval_every",
            value: Some(value),
            other: "eval_split",
            ..
        }) => assert_eq!(value, "5"),
        other => panic!("expected eval_every refused without an evaluation, got {other:?}"),
    }
    setup.book.eval_every = 0;
    setup.book.eval_limit = Some(3);
    match lm_run(&run, &setup, &Solo, |_| {}) {
        Err(TrainError::Meaningless {
            setting: "eval_limit",
            value: Some(value),
            ..
        }) => assert_eq!(value, "3"),
        other => panic!("expected eval_limit refused without an evaluation, got {other:?}"),
    }
    assert!(!out.exists(), "a refused run wrote {}", out.display());
}
