//! The gaze model and its training loop on a tiny random Qwen3-VL and a tiny W3DA-layout set
//! written by the test: gradients reach every parameter, the loss falls, checkpoints round-trip
//! and a resumed run ends bit for bit where an uninterrupted one ends.

use candle_core::{Device, Tensor};
use focusdrive_data::w3da::{frame_paths, W3daRecord, QUESTION_TEMPLATE};
use focusdrive_model::qwen3vl::{write_tiny_checkpoint, TinySpec};
use focusdrive_train::gaze::{
    list_frames, load_example, train_gaze, GazeExample, GazeModel, GazeModelConfig, GazeSource,
    GazeTrainConfig,
};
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

struct Setup {
    _tmp: tempfile::TempDir,
    root: PathBuf,
    model_dir: PathBuf,
    base: PathBuf,
}

fn setup(frames: usize) -> Setup {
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

fn source(root: &Path, split: &str) -> GazeSource {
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
    load_example(&frames[0], src, (FRAME[0], FRAME[1]), (256, 256)).unwrap()
}

fn model_config() -> GazeModelConfig {
    GazeModelConfig {
        frame: FRAME,
        gaze_adapter: focusdrive_model::gaze::GazeAdapterConfig {
            channels: 8,
            ..Default::default()
        },
        ..GazeModelConfig::default()
    }
}

fn train_config(steps: u64) -> GazeTrainConfig {
    GazeTrainConfig {
        epochs: 100,
        max_steps: Some(steps),
        lr_vlm: 1e-3,
        lr_adapter: 3e-3,
        save_every: 3,
        keep: 5,
        seed: 11,
        ..GazeTrainConfig::default()
    }
}

#[test]
fn every_parameter_receives_a_gradient_from_the_joint_loss() {
    let s = setup(1);
    let model = GazeModel::load(&s.model_dir, Some(model_config()), 0, &Device::Cpu).unwrap();
    // PaDT's zero-initialised LayerNorm makes P ≡ 0, which leaves W_down/W_up without a
    // gradient at exact initialisation; move it off zero first.
    for p in model.params() {
        if p.name == "vis_norm.weight" {
            p.var
                .set(&Tensor::ones(p.var.dims(), p.var.dtype(), p.var.device()).unwrap())
                .unwrap();
        }
    }
    let src = source(&s.root, "training");
    let ex = first_example(&src);
    let enc = model
        .encode(&ex, &mut ChaCha8Rng::seed_from_u64(0), false)
        .unwrap();
    let terms = model.loss(&enc).unwrap();
    assert!(
        terms.lm > 0.0 && terms.bce > 0.0 && terms.kl > 0.0,
        "{terms:?}"
    );
    let grads = terms.total.backward().unwrap();
    let params = model.params();
    assert!(params.iter().any(|p| p.name.starts_with("gaze_adapter.")));
    assert!(params.iter().any(|p| p.name.starts_with("vis_proj.")));
    let missing: Vec<&str> = params
        .iter()
        .filter(|p| {
            grads.get(p.var.as_tensor()).is_none_or(|g| {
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
        .map(|p| p.name.as_str())
        .collect();
    assert!(missing.is_empty(), "no gradient for {missing:?}");
}

#[test]
fn reference_lies_in_the_box_and_t_star_precedes_it() {
    let s = setup(1);
    let model = GazeModel::load(&s.model_dir, Some(model_config()), 0, &Device::Cpu).unwrap();
    let src = source(&s.root, "training");
    let ex = first_example(&src);
    let enc = model
        .encode(&ex, &mut ChaCha8Rng::seed_from_u64(4), false)
        .unwrap();
    let v = model.focus.vrt_base();
    assert_eq!(enc.ids[enc.t_star + 1], v + enc.reference);
    // The cell's centre lies in the 40-px box.
    let (rows, cols) = enc.cells;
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
    assert_eq!(*enc.ids.last().unwrap(), model.tokenizer.im_end_id.unwrap());
    assert_eq!(enc.targets.targets.len(), enc.ids.len() - enc.prompt_len);
    // Robust CE: the reference target carries the box's cells; the other targets none.
    let robust = model
        .encode(&ex, &mut ChaCha8Rng::seed_from_u64(4), true)
        .unwrap();
    let with_patches: Vec<_> = robust
        .targets
        .targets
        .iter()
        .filter(|t| !t.object_patches.is_empty())
        .collect();
    assert_eq!(with_patches.len(), 1);
    assert_eq!(with_patches[0].id, v + robust.reference);
    assert!(with_patches[0].object_patches.len() > 1);
    assert!(with_patches[0].object_patches.contains(&robust.reference));
    let (plain, masked) = (model.loss(&enc).unwrap(), model.loss(&robust).unwrap());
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
    let model = GazeModel::load(&s.model_dir, Some(model_config()), 0, &Device::Cpu).unwrap();
    let out = s.base.parent().unwrap().join("run");
    let cfg = GazeTrainConfig {
        save_every: 100,
        eval_every: 12,
        eval_limit: 1,
        ..train_config(36)
    };
    let mut evaluated = Vec::new();
    let summary = train_gaze(
        &model,
        &s.model_dir,
        &source(&s.root, "training"),
        Some(&source(&s.root, "test")),
        &cfg,
        &out,
        |r| {
            if let Some(e) = r.eval {
                evaluated.push((r.entry.step, e.frames.len()));
            }
        },
    )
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
}

#[test]
fn resumed_run_ends_bit_for_bit_where_an_uninterrupted_one_ends() {
    let s = setup(3);
    let dir = s.base.parent().unwrap().to_path_buf();
    let src = source(&s.root, "training");
    let eval = source(&s.root, "test");
    let run = |out: &Path| {
        let model = GazeModel::load(&s.model_dir, Some(model_config()), 0, &Device::Cpu).unwrap();
        train_gaze(
            &model,
            &s.model_dir,
            &src,
            Some(&eval),
            &train_config(6),
            out,
            |_| {},
        )
        .unwrap()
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
    // The exported model (and a checkpoint) load back and predict identically.
    let exported = GazeModel::load(&a.join("model"), None, 99, &Device::Cpu).unwrap();
    let from_ckpt = GazeModel::load(&a.join("checkpoint-6"), None, 7, &Device::Cpu).unwrap();
    let ex = first_example(&eval);
    let p1 = exported.predict(&ex.image, &ex.scene).unwrap();
    let p2 = from_ckpt.predict(&ex.image, &ex.scene).unwrap();
    assert_eq!(p1.len(), 256 * 256);
    assert!(p1.iter().all(|v| *v > 0.0 && *v < 1.0));
    assert_eq!(p1, p2);
}

#[test]
fn changed_settings_do_not_resume_silently() {
    let s = setup(3);
    let out = s.base.parent().unwrap().join("run");
    let src = source(&s.root, "training");
    let model = GazeModel::load(&s.model_dir, Some(model_config()), 0, &Device::Cpu).unwrap();
    train_gaze(
        &model,
        &s.model_dir,
        &src,
        None,
        &train_config(3),
        &out,
        |_| {},
    )
    .unwrap();
    let err = train_gaze(
        &model,
        &s.model_dir,
        &src,
        None,
        &train_config(4),
        &out,
        |_| {},
    )
    .expect_err("other settings are refused");
    assert!(err.to_string().contains("other settings"), "{err}");
    // So is another model configuration (here the frame size).
    let other = GazeModel::load(
        &s.model_dir,
        Some(GazeModelConfig {
            frame: [256, 128],
            ..model_config()
        }),
        0,
        &Device::Cpu,
    )
    .unwrap();
    let err = train_gaze(
        &other,
        &s.model_dir,
        &src,
        None,
        &train_config(3),
        &out,
        |_| {},
    )
    .expect_err("another model configuration is refused");
    assert!(err.to_string().contains("other settings"), "{err}");
}

/// A micro-batch of 2 (its samples run in parallel) ends bit for bit where 2 accumulated
/// micro-batches of 1 end: same samples, same order of the gradient sum.
#[test]
fn parallel_micro_batch_equals_accumulated_single_samples() {
    let s = setup(4);
    let dir = s.base.parent().unwrap().to_path_buf();
    let src = source(&s.root, "training");
    let run = |out: &Path, batch_size: usize, grad_accum: usize| {
        let model = GazeModel::load(&s.model_dir, Some(model_config()), 0, &Device::Cpu).unwrap();
        let cfg = GazeTrainConfig {
            batch_size,
            grad_accum,
            ..train_config(4)
        };
        train_gaze(&model, &s.model_dir, &src, None, &cfg, out, |_| {}).unwrap();
        std::fs::read(out.join("model/model.safetensors")).unwrap()
    };
    let parallel = run(&dir.join("b2"), 2, 1);
    let accumulated = run(&dir.join("a2"), 1, 2);
    assert!(parallel == accumulated, "weights differ");
}
