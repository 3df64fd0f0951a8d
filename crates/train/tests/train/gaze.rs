//! The gaze model and its training loop on a tiny random Qwen3-VL and a tiny W3DA-layout set
//! written by the test: gradients reach every parameter, the loss falls, checkpoints round-trip
//! and a resumed run ends bit for bit where an uninterrupted one ends.

use candle_core::{Device, Tensor};
use focusdrive_data::w3da::{frame_paths, W3daRecord, QUESTION_TEMPLATE};
use focusdrive_model::gaze::GazeAdapterConfig;
use focusdrive_model::model::{ModelDescription, ModelLoadOptions};
use focusdrive_model::qwen3vl::{write_tiny_checkpoint, TinySpec};
use focusdrive_model::FocusDriveModel;
use focusdrive_train::gaze::{
    encode_example, list_frames, load_example, predict, GazeEvalSet, GazeExample, GazeSettings,
    GazeSource, GazeTask,
};
use focusdrive_train::{fit, Bookkeeping, FitSummary, RunConfig, TrainError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};

const FRAME: [u32; 2] = [384, 192];

/// Writes `n` frames: a red square on grey, its box, and a gaze map peaked on it.
fn write_set(root: &Path, split: &str, n: usize, seed: u64) {
    for i in 0..n {
        let (x0, y0) = (
            40 + ((seed as usize + i * 97) % 260) as u32,
            30 + ((i * 53) % 110) as u32,
        );
        let img = image::RgbImage::from_fn(FRAME[0], FRAME[1], |x, y| {
            if (x0..x0 + 40).contains(&x) && (y0..y0 + 40).contains(&y) {
                image::Rgb([220, 30, 30])
            } else {
                image::Rgb([110, 110, 110])
            }
        });
        let (cx, cy) = (x0 as f64 + 20.0, y0 as f64 + 20.0);
        let gaze = image::GrayImage::from_fn(FRAME[0], FRAME[1], |x, y| {
            let d2 = (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2);
            image::Luma([(255.0 * (-d2 / (2.0 * 30.0f64.powi(2))).exp()).round() as u8])
        });
        let (raw, map, json) = frame_paths("TOY", split, "0001", &format!("{:06}", i + 1), "png");
        for (rel, bytes) in [
            (&raw, image::DynamicImage::ImageRgb8(img)),
            (&map, image::DynamicImage::ImageLuma8(gaze)),
        ] {
            let p = root.join(rel);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            bytes.save(&p).unwrap();
        }
        let rec = W3daRecord {
            raw_frames: raw,
            gazemap_frames: map,
            questions: format!("A red box on a grey road. {QUESTION_TEMPLATE}"),
            answers: "Region 1: the red box. Reason 1: To track it.".into(),
            token: None,
            boxes: vec![[x0 as f64, y0 as f64, x0 as f64 + 40.0, y0 as f64 + 40.0]],
        };
        std::fs::write(root.join(json), serde_json::to_string(&rec).unwrap()).unwrap();
    }
}

/// Every frame and ground-truth map is checked when the frames are listed, before any step.
#[test]
fn a_cut_frame_or_gaze_map_is_refused_when_the_frames_are_listed() {
    use focusdrive_imageio::ImageIoError;
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("w3da");
    write_set(&root, "training", 3, 1);
    let src = source(&root, "training");
    let frames = list_frames(&src).unwrap();
    for path in [&frames[2].frame.image, &frames[1].frame.gaze_map] {
        let good = std::fs::read(path).unwrap();
        std::fs::write(path, &good[..good.len() - 30]).unwrap();
        match list_frames(&src) {
            Err(focusdrive_train::TrainError::Image(ImageIoError::Truncated {
                path: p, ..
            })) => {
                assert_eq!(&p, path)
            }
            other => panic!("expected a truncation refusal, got {other:?}"),
        }
        std::fs::write(path, good).unwrap();
    }
}

pub(crate) struct Setup {
    _tmp: tempfile::TempDir,
    pub(crate) root: PathBuf,
    pub(crate) model_dir: PathBuf,
    pub(crate) base: PathBuf,
}

pub(crate) fn setup(frames: usize) -> Setup {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("w3da");
    write_set(&root, "training", frames, 1);
    write_set(&root, "test", 2, 5);
    let corpus = vec![
        "is the front view. A red box on a grey road. You are the driver. Locate your primary attention focus".to_string(),
        "<think><focus>Ego should focus on the safety-critical object .</focus><plan>Region 1: the red box. Reason 1: To track it.</plan></think>".to_string(),
    ];
    let base = tmp.path().join("base");
    write_tiny_checkpoint(&base, &corpus, &TinySpec::default(), 3).unwrap();
    Setup {
        model_dir: base.clone(),
        base,
        root,
        _tmp: tmp,
    }
}

pub(crate) fn source(root: &Path, split: &str) -> GazeSource {
    GazeSource {
        root: root.to_path_buf(),
        split: split.into(),
        datasets: Vec::new(),
        template_start: QUESTION_TEMPLATE.into(),
    }
}

/// The first frame of `src`, loaded at the test's frame size.
fn first_example(src: &GazeSource) -> GazeExample {
    let frames = list_frames(src).unwrap();
    load_example(&frames[0], src, Some((FRAME[0], FRAME[1])), (256, 256)).unwrap()
}

pub(crate) fn description() -> ModelDescription {
    ModelDescription {
        frame: Some(FRAME),
        gaze_adapter: Some(GazeAdapterConfig {
            channels: 8,
            ..Default::default()
        }),
        ..ModelDescription::default()
    }
}

/// The gaze model of `dir` with the test's heads (or its own with `None`).
pub(crate) fn load(
    dir: &Path,
    description: Option<ModelDescription>,
    seed: u64,
) -> FocusDriveModel {
    FocusDriveModel::load(
        dir,
        &ModelLoadOptions {
            description,
            seed,
            device: Device::Cpu,
        },
    )
    .unwrap()
}

pub(crate) fn settings() -> GazeSettings {
    GazeSettings {
        lr_vlm: 1e-3,
        lr_adapter: 3e-3,
        ..GazeSettings::default()
    }
}

pub(crate) fn run_config(steps: u64) -> RunConfig {
    RunConfig {
        epochs: Some(100),
        steps: Some(steps),
        seed: 11,
        ..GazeTask::preset()
    }
}

pub(crate) fn book(out: &Path) -> Bookkeeping {
    Bookkeeping {
        save_every: 3,
        keep: 5,
        ..Bookkeeping::new(out)
    }
}

/// Trains the test's gaze model of `s` on its training frames.
fn train(
    s: &Setup,
    model: &FocusDriveModel,
    run: &RunConfig,
    book: &Bookkeeping,
    eval: bool,
) -> Result<FitSummary<focusdrive_train::gaze::EvalReport>, TrainError> {
    let eval = eval.then(|| GazeEvalSet {
        source: source(&s.root, "test"),
        seed: 0,
    });
    let task = GazeTask::new(model, settings(), source(&s.root, "training"), eval)?;
    fit(model, &task, run, book, |_| {})
}

#[test]
fn every_parameter_receives_a_gradient_from_the_joint_loss() {
    let s = setup(1);
    let model = load(&s.model_dir, Some(description()), 0);
    // PaDT's zero-initialised LayerNorm makes P ≡ 0, which leaves W_down/W_up without a
    // gradient at exact initialisation; move it off zero first.
    for (name, var) in model.params() {
        if name == "vis_norm.weight" {
            var.set(&Tensor::ones(var.dims(), var.dtype(), var.device()).unwrap())
                .unwrap();
        }
    }
    let src = source(&s.root, "training");
    let ex = first_example(&src);
    let enc = encode_example(&model, &ex, &mut ChaCha8Rng::seed_from_u64(0), false).unwrap();
    let terms = settings().loss(&model, &enc).unwrap();
    assert!(
        terms.lm > 0.0 && terms.bce > 0.0 && terms.kl > 0.0,
        "{terms:?}"
    );
    let grads = terms.total.backward().unwrap();
    let params = model.params();
    assert!(params.iter().any(|p| p.0.starts_with("gaze_adapter.")));
    assert!(params.iter().any(|p| p.0.starts_with("vis_proj.")));
    let missing: Vec<&str> = params
        .iter()
        .filter(|(_, var)| {
            grads.get(var.as_tensor()).is_none_or(|g| {
                let n = g
                    .abs()
                    .unwrap()
                    .sum_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap();
                n.is_nan() || n <= 0.0
            })
        })
        .map(|p| p.0.as_str())
        .collect();
    assert!(missing.is_empty(), "no gradient for {missing:?}");
}

#[test]
fn reference_lies_in_the_box_and_t_star_precedes_it() {
    let s = setup(1);
    let model = load(&s.model_dir, Some(description()), 0);
    let src = source(&s.root, "training");
    let ex = first_example(&src);
    let enc = encode_example(&model, &ex, &mut ChaCha8Rng::seed_from_u64(4), false).unwrap();
    let v = model.codec.vrt_base();
    assert_eq!(enc.encoded.ids[enc.t_star + 1], v + enc.reference);
    // The cell's centre lies in the 40-px box.
    let (rows, cols) = enc.encoded.image.shape();
    assert_eq!((rows, cols), (6, 12));
    let b = ex.boxes[0];
    let (cx, cy) = (
        (enc.reference as usize % cols) as f64 * 32.0 + 16.0,
        (enc.reference as usize / cols) as f64 * 32.0 + 16.0,
    );
    assert!(
        cx >= b[0] && cx <= b[2] && cy >= b[1] && cy <= b[3],
        "cell {} for {b:?}",
        enc.reference
    );
    // The completion ends with <|im_end|> and every completion token is supervised.
    let e = &enc.encoded;
    assert_eq!(
        *e.ids.last().unwrap(),
        model.codec.tokenizer.im_end_id.unwrap()
    );
    assert_eq!(e.targets.targets.len(), e.ids.len() - e.prompt_len);
    // Robust CE: the reference target carries the box's cells; the other targets none.
    let robust = encode_example(&model, &ex, &mut ChaCha8Rng::seed_from_u64(4), true).unwrap();
    let with_patches: Vec<_> = robust
        .encoded
        .targets
        .targets
        .iter()
        .filter(|t| !t.object_patches.is_empty())
        .collect();
    assert_eq!(with_patches.len(), 1);
    assert_eq!(with_patches[0].id, v + robust.reference);
    assert!(with_patches[0].object_patches.len() > 1);
    assert!(with_patches[0].object_patches.contains(&robust.reference));
    let (plain, masked) = (
        settings().loss(&model, &enc).unwrap(),
        settings().loss(&model, &robust).unwrap(),
    );
    assert!(
        masked.lm < plain.lm,
        "masking other valid cells lowers the LM loss: {} vs {}",
        masked.lm,
        plain.lm
    );
}

#[test]
fn loss_falls_over_a_few_dozen_steps() {
    let s = setup(4);
    let model = load(&s.model_dir, Some(description()), 0);
    let out = s.base.parent().unwrap().join("run");
    let book = Bookkeeping {
        save_every: 100,
        eval_every: 12,
        eval_limit: Some(1),
        ..book(&out)
    };
    let task = GazeTask::new(
        &model,
        settings(),
        source(&s.root, "training"),
        Some(GazeEvalSet {
            source: source(&s.root, "test"),
            seed: 0,
        }),
    )
    .unwrap();
    let mut evaluated = Vec::new();
    let summary = fit(&model, &task, &run_config(36), &book, |r| {
        if let Some(e) = r.eval {
            evaluated.push((r.entry.step, e.report.frames.len()));
        }
    })
    .unwrap();
    // Periodic evaluation on `eval_limit` frames, the final one on all of them.
    assert_eq!(evaluated, vec![(12, 1), (24, 1), (36, 2)]);
    assert!(summary.history[11].extra.contains_key("eval_cc"));
    let losses: Vec<f64> = summary.history.iter().map(|e| e.loss).collect();
    assert_eq!(losses.len(), 36);
    let first: f64 = losses[..6].iter().sum::<f64>() / 6.0;
    let last: f64 = losses[30..].iter().sum::<f64>() / 6.0;
    assert!(
        last < 0.8 * first,
        "loss {first:.4} → {last:.4}: {losses:?}"
    );
    // The log file holds the same steps.
    let log = std::fs::read_to_string(out.join("log.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 36);
}

#[test]
fn resumed_run_ends_bit_for_bit_where_an_uninterrupted_one_ends() {
    let s = setup(3);
    let dir = s.base.parent().unwrap().to_path_buf();
    let run = |out: &Path| {
        let model = load(&s.model_dir, Some(description()), 0);
        train(&s, &model, &run_config(6), &book(out), true).unwrap()
    };
    let (a, b) = (dir.join("a"), dir.join("b"));
    let straight = run(&a);
    assert_eq!(straight.resumed_from, 0);
    assert!(straight.eval.is_some());
    run(&b);
    // Interrupt b after step 3: only checkpoint-3 survives.
    std::fs::remove_dir_all(b.join("checkpoint-6")).unwrap();
    std::fs::remove_dir_all(b.join("model")).unwrap();
    let resumed = run(&b);
    assert_eq!(resumed.resumed_from, 3);
    let weights = |p: &Path| std::fs::read(p.join("model/model.safetensors")).unwrap();
    assert_eq!(weights(&a), weights(&b), "resumed weights differ");
    assert_eq!(
        straight
            .history
            .iter()
            .map(|e| e.loss.to_bits())
            .collect::<Vec<_>>(),
        resumed
            .history
            .iter()
            .map(|e| e.loss.to_bits())
            .collect::<Vec<_>>()
    );
    assert_eq!(
        std::fs::read_to_string(a.join("log.jsonl")).unwrap(),
        std::fs::read_to_string(b.join("log.jsonl")).unwrap(),
        "the resumed log is the uninterrupted one"
    );
    // The exported model (and a checkpoint) load back and predict identically, trainable or frozen.
    let exported = load(&a.join("model"), None, 99);
    let from_ckpt = FocusDriveModel::load_frozen(&a.join("checkpoint-6"), &Device::Cpu).unwrap();
    let ex = first_example(&source(&s.root, "test"));
    let p1 = predict(&exported, &ex.image, &ex.scene).unwrap();
    let p2 = predict(&from_ckpt, &ex.image, &ex.scene).unwrap();
    assert_eq!(p1.len(), 256 * 256);
    assert!(p1.iter().all(|v| *v > 0.0 && *v < 1.0));
    assert_eq!(p1, p2);
}

#[test]
fn another_run_is_refused_naming_the_field() {
    let s = setup(3);
    let out = s.base.parent().unwrap().join("run");
    let model = load(&s.model_dir, Some(description()), 0);
    train(&s, &model, &run_config(3), &book(&out), false).unwrap();
    let err = train(&s, &model, &run_config(4), &book(&out), false).expect_err("other settings");
    assert!(
        matches!(&err, TrainError::OtherRun { diff, .. } if diff.field == "run.steps" && diff.old == "3" && diff.new == "4"),
        "{err}"
    );
    // Settings that do not change the result may change.
    let relaxed = Bookkeeping {
        save_every: 7,
        keep: 1,
        eval_every: 2,
        ..book(&out)
    };
    train(&s, &model, &run_config(3), &relaxed, false).expect("bookkeeping may change");
    // Another model configuration (here the frame size) is refused…
    let other = load(
        &s.model_dir,
        Some(ModelDescription {
            frame: Some([256, 128]),
            ..description()
        }),
        0,
    );
    let err = train(&s, &other, &run_config(3), &book(&out), false).expect_err("other heads");
    assert!(
        matches!(&err, TrainError::OtherRun { diff, .. } if diff.field.starts_with("description.frame")),
        "{err}"
    );
    // …and so is other data, before any checkpoint exists.
    let fresh = s.base.parent().unwrap().join("fresh");
    train(
        &s,
        &model,
        &run_config(3),
        &Bookkeeping {
            save_every: 100,
            ..book(&fresh)
        },
        false,
    )
    .unwrap();
    std::fs::remove_dir_all(fresh.join("checkpoint-3")).unwrap();
    write_set(&s.root, "training", 3, 9);
    let err = train(&s, &model, &run_config(3), &book(&fresh), false).expect_err("other data");
    assert!(
        matches!(&err, TrainError::DataChanged { change, .. } if change.field == "settings.train.files"
            && change.files.as_ref().is_some_and(|f| !f.is_empty())),
        "{err}"
    );
}

/// A micro-batch of 2 (its samples run in parallel) ends bit for bit where 2 accumulated
/// micro-batches of 1 end: same samples, same order of the gradient sum.
#[test]
fn parallel_micro_batch_equals_accumulated_single_samples() {
    let s = setup(4);
    let dir = s.base.parent().unwrap().to_path_buf();
    let run = |out: &Path, batch_size: usize, grad_accum: usize| {
        let model = load(&s.model_dir, Some(description()), 0);
        let cfg = RunConfig {
            batch_size,
            grad_accum,
            ..run_config(4)
        };
        train(&s, &model, &cfg, &book(out), false).unwrap();
        std::fs::read(out.join("model/model.safetensors")).unwrap()
    };
    let parallel = run(&dir.join("b2"), 2, 1);
    let accumulated = run(&dir.join("a2"), 1, 2);
    assert!(parallel == accumulated, "weights differ");
}
