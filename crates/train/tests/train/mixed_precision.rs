//! bf16 compute over f32 master weights (`FocusDriveModel::with_compute_dtype`) in the training
//! stack, on the gaze model of `gaze.rs` (its joint loss reaches every part: vision tower,
//! decoder, references, the f32 gaze adapter): the gradients `Grads` takes from a bf16 forward
//! are f32 and point where the f32 ones point, clipping sees the same norm, AdamW's moments
//! stay f32 and its step moves the f32 variables, and `fit` trains and exports f32 weights.
//!
//! Tolerances as in the model crate's `mixed_precision` tests (bf16 keeps 8 significant bits,
//! so the loss terms and the gradient norm are held to 2 %, the gradient's direction to a
//! cosine of 0.995); the measured values are in the comments.

use crate::gaze::{book, description, load, run_config, settings, setup, source};

use candle_core::{DType, Device, Tensor};
use focusdrive_model::FocusDriveModel;
use focusdrive_train::gaze::{encode_example, list_frames, load_example, GazeTask};
use focusdrive_train::{
    clip_grad_norm, decay_groups, fit, AdamW, AdamWConfig, Grads, Param, TrainError,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// The test's gaze model with the projector's LayerNorm moved off PaDT's zero init (so that
/// every parameter gets a gradient), computing in `dtype`.
fn gaze_model(dir: &Path, dtype: DType) -> FocusDriveModel {
    let model = load(dir, Some(description()), 0);
    for (name, var) in model.params() {
        if name == "vis_norm.weight" {
            var.set(&var.ones_like().unwrap()).unwrap();
        }
    }
    model.with_compute_dtype(dtype).unwrap()
}

/// The model's parameters and the gradients `Grads` takes from one loss of the first frame,
/// with the loss terms (lm, bce, kl).
fn step_grads(model: &FocusDriveModel, root: &Path) -> (Vec<Param>, Grads, [f64; 3]) {
    let src = source(root, "training");
    let frames = list_frames(&src).unwrap();
    let ex = load_example(&frames[0], &src, Some((384, 192)), (256, 256)).unwrap();
    let enc = encode_example(model, &ex, &mut ChaCha8Rng::seed_from_u64(0), false).unwrap();
    let terms = settings().loss(model, &enc).unwrap();
    assert_eq!(terms.total.dtype(), DType::F32, "the loss is f32");
    let store = terms.total.backward().unwrap();
    let params: Vec<Param> = model
        .params()
        .into_iter()
        .map(|(n, v)| Param::new(n, v))
        .collect();
    let mut grads = Grads::new();
    grads
        .add(&store, &params.iter().collect::<Vec<_>>(), 0.5)
        .unwrap();
    (params, grads, [terms.lm, terms.bce, terms.kl])
}

fn to_f64(t: &Tensor) -> Vec<f64> {
    t.to_dtype(DType::F64)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f64>()
        .unwrap()
}

#[test]
fn a_bf16_step_has_f32_gradients_clipping_and_adamw_state_over_f32_weights() {
    let s = setup(1);
    let m32 = gaze_model(&s.model_dir, DType::F32);
    let m16 = gaze_model(&s.model_dir, DType::BF16);
    let (p32, g32, t32) = step_grads(&m32, &s.root);
    let (params, mut g16, t16) = step_grads(&m16, &s.root);
    // Loss terms within 2 % [measured: lm 0.16 %, bce and kl 0.001 %], and not equal.
    for (name, (a, b)) in ["lm", "bce", "kl"].iter().zip(t32.iter().zip(&t16)) {
        let rel = ((b - a) / a).abs();
        assert!(rel < 2e-2, "{name}: bf16 {b} vs f32 {a}");
    }
    assert_ne!(t32, t16, "the bf16 forward computed exactly the f32 loss");
    // Every parameter: an f32 gradient, finite, in the f32 gradient's direction [measured:
    // cosine 0.99988 over all parameters].
    assert_eq!(g16.len(), params.len(), "parameters with a gradient");
    let (mut dot, mut n16, mut n32) = (0f64, 0f64, 0f64);
    for (p, q) in params.iter().zip(&p32) {
        assert_eq!(p.name, q.name);
        let got = g16.get(p).unwrap();
        assert_eq!(got.dtype(), DType::F32, "{}", p.name);
        let (a, b) = (to_f64(got), to_f64(g32.get(q).unwrap()));
        assert!(a.iter().all(|v| v.is_finite()), "{}", p.name);
        dot += a.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>();
        n16 += a.iter().map(|x| x * x).sum::<f64>();
        n32 += b.iter().map(|x| x * x).sum::<f64>();
    }
    let cosine = dot / (n16.sqrt() * n32.sqrt());
    assert!(
        cosine > 0.995 && cosine < 1.0 - 1e-9,
        "cosine of the bf16 and f32 gradients {cosine}"
    );
    // Clipping: the same global norm within 2 % [measured 0.3 %], the gradients still f32.
    let norm = clip_grad_norm(&mut g16, 1e-3).unwrap();
    let rel = (norm / n32.sqrt() - 1.0).abs();
    assert!(rel < 2e-2, "norm {norm} vs f32 {}", n32.sqrt());
    assert!(params
        .iter()
        .all(|p| g16.get(p).unwrap().dtype() == DType::F32));
    // AdamW: f32 moments, and every f32 variable moved.
    let before: Vec<Vec<f64>> = params.iter().map(|p| to_f64(p.var.as_tensor())).collect();
    let mut opt = AdamW::new(
        decay_groups("model", params.clone(), 1e-3, 0.01),
        AdamWConfig::default(),
    )
    .unwrap();
    opt.step(&g16, 1.0).unwrap();
    for (p, old) in params.iter().zip(&before) {
        assert_eq!(p.var.dtype(), DType::F32, "{}", p.name);
        let new = to_f64(p.var.as_tensor());
        assert!(new.iter().all(|v| v.is_finite()), "{}", p.name);
        assert!(new != *old, "{} did not move", p.name);
    }
    let state = opt.state_tensors().unwrap();
    for (name, t) in &state {
        if name.ends_with(".exp_avg") || name.ends_with(".exp_avg_sq") {
            assert_eq!(t.dtype(), DType::F32, "{name}");
        }
    }
    assert_eq!(state.len(), 1 + 3 * params.len());
}

#[test]
fn fit_trains_a_bf16_model_and_exports_f32_weights() {
    let s = setup(2);
    let model = gaze_model(&s.model_dir, DType::BF16);
    let out = s.base.parent().unwrap().join("run-bf16");
    let task = GazeTask::new(&model, settings(), source(&s.root, "training"), None).unwrap();
    let summary = fit(&model, &task, &run_config(3), &book(&out), |_| {}).unwrap();
    assert_eq!(summary.steps, 3);
    assert!(summary
        .history
        .iter()
        .all(|e| e.loss.is_finite() && e.grad_norm.is_finite()));
    let saved = candle_core::safetensors::load(
        summary
            .model_dir
            .join(focusdrive_model::model::WEIGHTS_FILE),
        &Device::Cpu,
    )
    .unwrap();
    for (name, var) in model.params() {
        assert_eq!(saved[&name].dtype(), DType::F32, "{name}");
        assert_eq!(var.dtype(), DType::F32, "{name}");
    }
    assert_eq!(model.compute_dtype(), DType::BF16);
    // The compute dtype is part of the run: resuming it in f32 is refused, naming it.
    assert_eq!(
        std::fs::read_to_string(out.join("run.json"))
            .map(|t| serde_json::from_str::<serde_json::Value>(&t).unwrap())
            .unwrap()["compute_dtype"],
        "bf16"
    );
    let f32_model = gaze_model(&s.model_dir, DType::F32);
    let err = fit(&f32_model, &task, &run_config(3), &book(&out), |_| {}).unwrap_err();
    assert!(
        matches!(&err, TrainError::OtherRun { diff, .. } if diff.field == "compute_dtype"),
        "{err}"
    );
}
