//! Mixed precision on the tiny Qwen3-VL + PaDT model: bf16 compute over f32 trainable weights
//! (`with_compute_dtype`). The forward really runs in bf16, its loss and log-probabilities are
//! f32 and within bf16 rounding of the f32 ones, every parameter gets an f32 gradient pointing
//! where the f32 gradient points, decoding runs, the compute dtype is a setting of the run,
//! not of the model directory, and a frozen model can hold its weights in bf16. f32 compute is covered, unchanged, by the goldens of the other
//! modules.
//!
//! Tolerances (measured values in brackets; the heads are drawn from a fixed seed, so they
//! are the same on every run). bf16 keeps 8 significant bits: one rounding is a relative error
//! of up to 2⁻⁸ ≈ 0.4 %, and the forward through 4 vision blocks, 4 mergers and 3 decoder
//! layers rounds every activation a few dozen times, errors that mostly cancel. So:
//! - the loss within 1 % of the f32 loss [0.11 %];
//! - the log-probabilities within 2 % of their largest magnitude [0.66 %]: the logits reach
//!   ~50 here, where bf16's spacing is 0.25, so they carry absolute errors of a few tenths;
//! - the gradients: a cosine similarity with the f32 gradient above 0.995 over all parameters
//!   together [0.9990, 0.9995] and above 0.99 for each parameter alone [worst 0.9976, a q_norm
//!   weight]. A relative error ε of a gradient gives a cosine of about 1 − ε²/2: the bounds
//!   allow ε = 10 % and 14 %, about twice the 4–7 % measured, and small enough that no update
//!   changes its direction materially.
//!
//! Each check also fails if the forward silently stays f32 (the differences are then 0).

use crate::common;
use crate::padt::{every_position_supervised, forward, perturb_norm, pixels, prompt, vision};
use crate::padt::{EOS, GRID, V};

use candle_core::backprop::GradStore;
use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use focusdrive_model::model::{ModelLoadOptions, WEIGHTS_FILE};
use focusdrive_model::padt::{
    completion_logprobs, generate_mixed, lm_loss, FocusModel, FocusPrompt, LmTargets,
    LogprobOptions, PadtConfig, Variant,
};
use focusdrive_model::qwen3vl::{reinit_seeded, Prompts, SamplingOptions};
use focusdrive_model::FocusDriveModel;
use focusdrive_model::ModelError;

/// `padt::model` with the fresh projector linears and learned-id table drawn from a fixed
/// seed (candle's own draws are unseeded), so that the measured differences are the same on
/// every run.
fn model(cfg: &PadtConfig) -> (FocusModel, VarMap) {
    let (model, varmap) = crate::padt::model(cfg);
    let heads = |n: &str| n.starts_with("vis_proj.") || n.starts_with("vrt_id_embed.");
    reinit_seeded(&varmap, 11, 0.02, heads, |_, _| None).unwrap();
    (model, varmap)
}

/// The loss of the every-position sequence and the model's hidden-state dtype.
fn loss_of(model: &FocusModel, ids: &[u32], targets: &LmTargets) -> (Tensor, DType) {
    let vis = vision(model, &[pixels(0.37)]);
    let out = forward(model, &vis, &[ids.to_vec()]);
    let loss = lm_loss(model, &out, std::slice::from_ref(targets)).unwrap();
    (loss, out.hidden.dtype())
}

fn scalar(t: &Tensor) -> f32 {
    t.to_scalar::<f32>().unwrap()
}

fn to_f64(t: &Tensor) -> Vec<f64> {
    t.to_dtype(DType::F64)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f64>()
        .unwrap()
}

/// `a·b / (|a|·|b|)`, accumulated into `acc` (Σab, Σa², Σb²) for the global similarity.
fn cosine(a: &[f64], b: &[f64], acc: &mut [f64; 3]) -> f64 {
    let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let na: f64 = a.iter().map(|x| x * x).sum();
    let nb: f64 = b.iter().map(|x| x * x).sum();
    acc[0] += dot;
    acc[1] += na;
    acc[2] += nb;
    dot / (na.sqrt() * nb.sqrt())
}

/// Every variable of `varmap` by name with its gradient in `grads`, sorted.
fn named_grads(varmap: &VarMap, grads: &GradStore) -> Vec<(String, Option<Tensor>)> {
    let data = varmap.data().lock().unwrap();
    let mut out: Vec<(String, Option<Tensor>)> = data
        .iter()
        .map(|(n, v)| (n.clone(), grads.get(v.as_tensor()).cloned()))
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

#[test]
fn the_bf16_loss_is_within_bf16_rounding_of_the_f32_loss() {
    let (ids, targets) = every_position_supervised();
    let (m32, mut varmap) = model(&PadtConfig::default());
    perturb_norm(&mut varmap);
    // The same variables, computing in bf16.
    let m16 = m32.clone().with_compute_dtype(DType::BF16).unwrap();
    assert_eq!(m16.vlm().dtype(), DType::BF16);
    let (l32, h32) = loss_of(&m32, &ids, &targets);
    let (l16, h16) = loss_of(&m16, &ids, &targets);
    assert_eq!((h32, h16), (DType::F32, DType::BF16), "activation dtypes");
    assert_eq!(
        l16.dtype(),
        DType::F32,
        "the loss is f32 under bf16 compute"
    );
    let (a, b) = (scalar(&l32), scalar(&l16));
    let rel = ((b - a) / a).abs();
    assert!(
        b.is_finite() && rel > 0.0,
        "bf16 loss {b} vs f32 {a}: not computed in bf16?"
    );
    assert!(
        rel < 1e-2,
        "bf16 loss {b} vs f32 {a}: relative difference {rel:e}"
    );
    // The weights were never converted.
    for (name, var) in varmap.data().lock().unwrap().iter() {
        assert_eq!(var.dtype(), DType::F32, "{name}");
    }
}

#[test]
fn every_parameter_receives_an_f32_gradient_close_to_f32s_under_bf16_compute() {
    // The bf16 twin of `padt::every_parameter_receives_a_nonzero_gradient_from_lm_loss`.
    let (ids, targets) = every_position_supervised();
    for reference in [Variant::FocusDrive, Variant::LearnedId] {
        let cfg = PadtConfig {
            variant: reference,
            learned_id_rows: 8,
            ..PadtConfig::default()
        };
        let (m32, mut varmap) = model(&cfg);
        let m16 = m32.clone().with_compute_dtype(DType::BF16).unwrap();
        // PaDT's quirk at exact init holds in bf16 too: P ≡ 0, the projector linears get none.
        let (loss, _) = loss_of(&m16, &ids, &targets);
        for (name, g) in named_grads(&varmap, &loss.backward().unwrap()) {
            if name.starts_with("vis_proj") {
                let g = g.map(|g| to_f64(&g.abs().unwrap().sum_all().unwrap())[0]);
                assert_eq!(g.unwrap_or(0.0), 0.0, "{reference:?}: {name} at exact init");
            }
        }
        // Off zero, every parameter learns, in f32, in the f32 gradient's direction.
        perturb_norm(&mut varmap);
        let (l32, _) = loss_of(&m32, &ids, &targets);
        let (l16, _) = loss_of(&m16, &ids, &targets);
        let g32 = named_grads(&varmap, &l32.backward().unwrap());
        let g16 = named_grads(&varmap, &l16.backward().unwrap());
        assert!(g16.len() > 50, "only {} parameters", g16.len());
        let mut acc = [0f64; 3];
        let mut worst = (1f64, String::new());
        for ((name, want), (_, got)) in g32.iter().zip(&g16) {
            let got = got
                .as_ref()
                .unwrap_or_else(|| panic!("{reference:?}: {name} has no gradient under bf16"));
            assert_eq!(got.dtype(), DType::F32, "{reference:?}: {name}'s gradient");
            let (a, b) = (to_f64(got), to_f64(want.as_ref().unwrap()));
            assert!(
                a.iter().all(|v| v.is_finite()) && a.iter().any(|v| *v != 0.0),
                "{reference:?}: {name}'s bf16 gradient is zero or not finite"
            );
            let c = cosine(&a, &b, &mut acc);
            if c < worst.0 {
                worst = (c, name.clone());
            }
        }
        let global = acc[0] / (acc[1].sqrt() * acc[2].sqrt());
        let has_table = g16.iter().any(|(n, _)| n == "vrt_id_embed.weight");
        assert_eq!(has_table, reference == Variant::LearnedId);
        assert!(
            global > 0.995 && global < 1.0 - 1e-9,
            "{reference:?}: cosine of all gradients {global} (1 would mean f32 compute)"
        );
        assert!(
            worst.0 > 0.99,
            "{reference:?}: {} has cosine {} with its f32 gradient",
            worst.1,
            worst.0
        );
    }
}

/// The log-probabilities of two fixed completions (with references) of the shared prompt.
fn fixed_logprobs(m: &FocusModel) -> Tensor {
    let (ids, pv) = (prompt(), pixels(0.37));
    let p = FocusPrompt {
        ids: &ids,
        pixel_values: &pv,
        grid: GRID,
    };
    let completions = vec![vec![20, V + 2, 30, EOS], vec![V + 5, EOS]];
    completion_logprobs(
        m,
        &Prompts::Shared { prompt: p, rows: 2 },
        &completions,
        &LogprobOptions::default(),
    )
    .unwrap()
    .logprobs
}

/// bf16 log-probabilities are f32, differ from the f32 ones (the forward really ran in bf16),
/// and by less than 2 % of their largest magnitude (module doc).
fn assert_within_bf16_rounding(got: &Tensor, want: &Tensor) {
    assert_eq!(got.dtype(), DType::F32);
    let (a, b) = (to_f64(got), to_f64(want));
    let scale = b.iter().fold(0f64, |m, v| m.max(v.abs()));
    let diff = a
        .iter()
        .zip(&b)
        .fold(0f64, |m, (x, y)| m.max((x - y).abs()));
    assert!(
        diff > 0.0 && diff < 2e-2 * scale,
        "bf16 log-probabilities {a:?} vs f32 {b:?}"
    );
}

#[test]
fn bf16_log_probabilities_are_f32_and_decoding_runs() {
    let (m32, mut varmap) = model(&PadtConfig::default());
    perturb_norm(&mut varmap);
    let m16 = m32.clone().with_compute_dtype(DType::BF16).unwrap();
    assert_within_bf16_rounding(&fixed_logprobs(&m16), &fixed_logprobs(&m32));
    let (ids, pv) = (prompt(), pixels(0.37));
    let params = SamplingOptions::greedy(4, vec![EOS]);
    let gen = generate_mixed(&m16, &ids, &pv, GRID, &params, |_| Ok(())).unwrap();
    assert!(!gen.tokens.is_empty());
    assert!(gen
        .tokens
        .iter()
        .all(|t| t.logprob.is_finite() && t.logprob <= 0.0));
    assert_eq!(gen.hidden.dtype(), DType::BF16);
}

#[test]
fn the_compute_dtype_is_a_run_setting_not_part_of_the_model_directory() {
    let dir = common::tiny().model_dir();
    let model = FocusDriveModel::load(&dir, &ModelLoadOptions::default()).unwrap();
    assert_eq!(model.compute_dtype(), DType::F32);
    let err = FocusDriveModel::load(&dir, &ModelLoadOptions::default())
        .unwrap()
        .with_compute_dtype(DType::F16)
        .unwrap_err();
    assert!(
        matches!(err, ModelError::ComputeDtype { dtype: DType::F16 }),
        "{err}"
    );
    assert!(err.to_string().contains("loss scaling"), "{err}");
    let model = model.with_compute_dtype(DType::BF16).unwrap();
    assert_eq!(model.compute_dtype(), DType::BF16);
    assert!(model.params().iter().all(|(_, v)| v.dtype() == DType::F32));
    // The export holds the f32 master weights, bit for bit, and no trace of the run setting.
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("exported");
    model.export(&out).unwrap();
    let saved = candle_core::safetensors::load(out.join(WEIGHTS_FILE), &Device::Cpu).unwrap();
    for (name, var) in model.params() {
        let t = &saved[&name];
        assert_eq!(t.dtype(), DType::F32, "{name}");
        assert_eq!(to_f64(t), to_f64(var.as_tensor()), "{name}");
    }
    let description = std::fs::read_to_string(out.join("focusdrive.json")).unwrap();
    assert!(
        !description.contains("dtype") && !description.contains("bf16"),
        "{description}"
    );
    let back = FocusDriveModel::load(&out, &ModelLoadOptions::default()).unwrap();
    assert_eq!(back.compute_dtype(), DType::F32);
}

#[test]
fn a_frozen_model_held_in_bf16_holds_bf16_weights_and_scores_within_bf16_rounding() {
    // `load_frozen_as(.., BF16)` holds Qwen3-VL's weights in bf16 (half the memory), as a bf16
    // transformers model does; its log-probabilities are within the bound of
    // `bf16_log_probabilities_are_f32_and_decoding_runs` of the f32 ones. (Not the bits of f32
    // weights computing in bf16: mixed precision keeps LayerNorm's affine weights f32.)
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("exported");
    FocusDriveModel::load(&common::tiny().model_dir(), &ModelLoadOptions::default())
        .unwrap()
        .export(&out)
        .unwrap();
    let held = FocusDriveModel::load_frozen_as(&out, &Device::Cpu, DType::BF16).unwrap();
    assert_eq!(held.network.vlm().embed_table().dtype(), DType::BF16);
    assert_eq!(held.compute_dtype(), DType::BF16);
    assert_within_bf16_rounding(
        &fixed_logprobs(&held.network),
        &fixed_logprobs(
            &FocusDriveModel::load_frozen(&out, &Device::Cpu)
                .unwrap()
                .network,
        ),
    );
    let err = FocusDriveModel::load_frozen_as(&out, &Device::Cpu, DType::F16).unwrap_err();
    assert!(
        matches!(err, ModelError::ComputeDtype { dtype: DType::F16 }),
        "{err}"
    );
}
