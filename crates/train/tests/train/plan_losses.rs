//! Planning SFT and GRPO losses and their gradients against PyTorch + transformers
//! (`tools/golden/plan_losses.py`), on the tiny Qwen3-VL fixture with PaDT projectors: a mixed
//! text + reference completion with the prompt masked, a multi-focus completion written by the
//! format crate and tokenized as PaDT does (plain, and with the robust CE at both of its
//! references), and a GRPO group with an after-EOS tail, a
//! completion cut at the token limit, fixed rewards and a frozen reference policy.

use crate::common::max_abs_diff;
use candle_core::{Device, Tensor};
use focusdrive_format::{Focus, FocusTarget, PatchGrid, PlanningCompletion, Variant, Waypoint};
use focusdrive_model::model::{ImageInput, ModelDescription, ModelLoadOptions, DESCRIPTION_FILE};
use focusdrive_model::padt::{lm_loss, LmTargets, PadtConfig};
use focusdrive_model::qwen3vl::GridThw;
use focusdrive_model::FocusDriveModel;
use focusdrive_train::plan::grpo::{advantages, group_logprobs, group_loss, up_to_stop};
use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

struct Golden {
    cases: Value,
    tensors: HashMap<String, Tensor>,
}

fn golden() -> Golden {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/plan_losses");
    let cases =
        serde_json::from_str(&std::fs::read_to_string(dir.join("cases.json")).unwrap()).unwrap();
    let tensors =
        candle_core::safetensors::load(dir.join("golden.safetensors"), &Device::Cpu).unwrap();
    Golden { cases, tensors }
}

/// A FocusDrive model directory: the tiny fixture's Qwen3-VL with the golden's `which.*`
/// projector and a rank-8 FocusDrive description.
fn model_dir(tmp: &Path, g: &Golden, which: &str) -> PathBuf {
    let src = Path::new(ROOT).join("model/tests/fixtures/qwen3vl-tiny/model");
    let dir = tmp.join(which);
    std::fs::create_dir_all(&dir).unwrap();
    for e in std::fs::read_dir(&src).unwrap() {
        let p = e.unwrap().path();
        if p.file_name().unwrap() != "model.safetensors" {
            std::fs::copy(&p, dir.join(p.file_name().unwrap())).unwrap();
        }
    }
    let mut weights =
        candle_core::safetensors::load(src.join("model.safetensors"), &Device::Cpu).unwrap();
    let prefix = format!("{which}.");
    for (k, t) in &g.tensors {
        if let Some(name) = k.strip_prefix(&prefix) {
            weights.insert(name.to_string(), t.clone());
        }
    }
    candle_core::safetensors::save(&weights, dir.join("model.safetensors")).unwrap();
    let description = ModelDescription {
        padt: PadtConfig {
            rank: g.cases["rank"].as_u64().unwrap() as usize,
            ..PadtConfig::default()
        },
        ..ModelDescription::default()
    };
    std::fs::write(dir.join(DESCRIPTION_FILE), description.to_json()).unwrap();
    dir
}

/// The golden's pixel values as the model's image input (main.png, 100×70, 2×3 cells).
fn image(g: &Golden) -> ImageInput {
    let grid: Vec<usize> = g.cases["grid"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    let grid = GridThw {
        t: grid[0],
        h: grid[1],
        w: grid[2],
    };
    ImageInput {
        pixel_values: g.tensors["pixel_values"].clone(),
        cells: PatchGrid {
            image_width: 100,
            image_height: 70,
            resized_width: (grid.w * 16) as u32,
            resized_height: (grid.h * 16) as u32,
            rows: (grid.h / 2) as u32,
            cols: (grid.w / 2) as u32,
        },
        grid,
    }
}

fn ids(v: &Value) -> Vec<u32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap() as u32)
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

/// Compares every parameter's gradient norm (relative) and two full gradients with the golden's.
fn check_gradients(
    model: &FocusDriveModel,
    grads: &candle_core::backprop::GradStore,
    g: &Golden,
    loss: &str,
) {
    let norms = g.cases[loss]["grad_norms"].as_object().unwrap();
    let params: HashMap<String, candle_core::Var> = model.params().into_iter().collect();
    let mut worst = (0.0f64, String::new());
    for (name, want) in norms {
        let var = params
            .get(name)
            .unwrap_or_else(|| panic!("{loss}: no parameter `{name}`"));
        let got = grads
            .get(var.as_tensor())
            .unwrap_or_else(|| panic!("{loss}: `{name}` got no gradient"));
        let norm = f64::from(
            got.sqr()
                .unwrap()
                .sum_all()
                .unwrap()
                .sqrt()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap(),
        );
        let r = rel(norm, want.as_f64().unwrap());
        if r > worst.0 {
            worst = (r, name.clone());
        }
    }
    assert!(
        worst.0 < 1e-4,
        "{loss}: gradient norm of {} off by {:.2e}",
        worst.1,
        worst.0
    );
    for name in [
        "vis_proj.0.weight",
        "model.language_model.layers.0.self_attn.q_proj.weight",
    ] {
        let want = &g.tensors[&format!("{loss}.grad.{name}")];
        let got = grads.get(params[name].as_tensor()).unwrap();
        let scale = want
            .abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        let d = max_abs_diff(got, want);
        assert!(
            d <= 1e-4 * scale,
            "{loss}: {name} differs by {d} at scale {scale}"
        );
    }
}

#[test]
fn sft_loss_and_gradients_match_pytorch() {
    let g = golden();
    let tmp = tempfile::tempdir().unwrap();
    let model = FocusDriveModel::load(
        &model_dir(tmp.path(), &g, "policy"),
        &ModelLoadOptions::default(),
    )
    .unwrap();
    let prompt = ids(&g.cases["prompt"]);
    let completion = ids(&g.cases["sft"]["completion"]);
    assert!(
        completion.iter().any(|&id| id >= model.codec.vrt_base()),
        "the completion has references"
    );
    let mut all = prompt.clone();
    all.extend(&completion);
    let out = model.forward_one(&all, &image(&g)).unwrap();
    let targets = LmTargets::completion(prompt.len(), &completion).unwrap();
    let loss = lm_loss(&model.network, &out, std::slice::from_ref(&targets)).unwrap();
    let value = f64::from(loss.to_scalar::<f32>().unwrap());
    let want = g.cases["sft"]["loss"].as_f64().unwrap();
    assert!(rel(value, want) < 1e-5, "sft loss {value} vs torch {want}");
    let grads = loss.backward().unwrap();
    check_gradients(&model, &grads, &g, "sft");
}

/// The golden's policy as a multi-focus model and the multi-focus completion the format crate
/// writes (two foci, most relevant first), tokenized by the codec; checked equal to the
/// golden's text and to the ids transformers gave (references `V + k`).
fn multi_focus_case(tmp: &Path, g: &Golden) -> (FocusDriveModel, Vec<u32>) {
    let dir = model_dir(tmp, g, "policy");
    let mut description = ModelDescription::read(&dir).unwrap().unwrap();
    description.padt.variant = Variant::MultiFocus;
    std::fs::write(dir.join(DESCRIPTION_FILE), description.to_json()).unwrap();
    let model = FocusDriveModel::load(&dir, &ModelLoadOptions::default()).unwrap();
    assert_eq!(model.variant(), Variant::MultiFocus);
    let case = &g.cases["multi_focus_sft"];
    let focus = |description: &str, cell| Focus {
        description: description.into(),
        target: FocusTarget::Reference(cell),
    };
    let completion = PlanningCompletion {
        focus: Some(focus("red traffic light", 2)),
        extra_foci: vec![focus("white car", 5)],
        plan: "Ego should slow down and go straight.".into(),
        waypoints: vec![Waypoint::new(1.2, 0.0, 0.0), Waypoint::new(2.3, 0.01, 0.0)],
    };
    assert_eq!(completion.text(), case["text"].as_str().unwrap());
    let mut tail = model.codec.text_ids(&completion.text(), &image(g)).unwrap();
    tail.push(model.codec.eos());
    assert_eq!(tail, ids(&case["completion"]), "PaDT's tokenization");
    let v = model.codec.vrt_base();
    let refs: Vec<u32> = tail.iter().filter(|&&t| t >= v).map(|t| t - v).collect();
    assert_eq!(refs, [2, 5]);
    (model, tail)
}

/// The loss of `targets` after the golden's prompt on `tail`, compared with the golden's
/// `case` (value and gradients).
fn check_completion_loss(
    model: &FocusDriveModel,
    g: &Golden,
    tail: &[u32],
    targets: LmTargets,
    case: &str,
) {
    let prompt = ids(&g.cases["prompt"]);
    let mut all = prompt.clone();
    all.extend(tail);
    let out = model.forward_one(&all, &image(g)).unwrap();
    let loss = lm_loss(&model.network, &out, std::slice::from_ref(&targets)).unwrap();
    let value = f64::from(loss.to_scalar::<f32>().unwrap());
    let want = g.cases[case]["loss"].as_f64().unwrap();
    assert!(
        rel(value, want) < 1e-5,
        "{case} loss {value} vs torch {want}"
    );
    let grads = loss.backward().unwrap();
    check_gradients(model, &grads, g, case);
}

/// A multi-focus SFT step: the format crate writes the golden's text, the codec tokenizes it as
/// PaDT does, and its loss and gradients match PyTorch's.
#[test]
fn multi_focus_sft_loss_and_gradients_match_pytorch() {
    let g = golden();
    let tmp = tempfile::tempdir().unwrap();
    let (model, tail) = multi_focus_case(tmp.path(), &g);
    let prompt_len = g.cases["prompt"].as_array().unwrap().len();
    let targets = LmTargets::completion(prompt_len, &tail).unwrap();
    check_completion_loss(&model, &g, &tail, targets, "multi_focus_sft");
}

/// The robust CE at both references of the multi-focus completion — each reference its own
/// focus object's cells, the other cells masked — matches PyTorch's, and differs from the
/// plain loss (the masks bite).
#[test]
fn multi_focus_robust_ce_at_every_reference_matches_pytorch() {
    let g = golden();
    let tmp = tempfile::tempdir().unwrap();
    let (model, tail) = multi_focus_case(tmp.path(), &g);
    let case = &g.cases["multi_focus_robust_sft"];
    let objects: Vec<Vec<u32>> = case["object_patches"]
        .as_array()
        .unwrap()
        .iter()
        .map(ids)
        .collect();
    let prompt_len = g.cases["prompt"].as_array().unwrap().len();
    let mut targets = LmTargets::completion(prompt_len, &tail).unwrap();
    let v = model.codec.vrt_base();
    let refs = targets.targets.iter_mut().filter(|t| t.id >= v);
    let mut marked = 0;
    for (t, cells) in refs.zip(&objects) {
        assert!(cells.contains(&(t.id - v)));
        t.object_patches = cells.clone();
        marked += 1;
    }
    assert_eq!(marked, 2, "both references carry their object");
    let plain = g.cases["multi_focus_sft"]["loss"].as_f64().unwrap();
    assert!(rel(case["loss"].as_f64().unwrap(), plain) > 1e-4);
    check_completion_loss(&model, &g, &tail, targets, "multi_focus_robust_sft");
}

#[test]
fn grpo_loss_and_gradients_match_pytorch() {
    let g = golden();
    let tmp = tempfile::tempdir().unwrap();
    let policy = FocusDriveModel::load(
        &model_dir(tmp.path(), &g, "policy"),
        &ModelLoadOptions::default(),
    )
    .unwrap();
    let reference =
        FocusDriveModel::load_frozen(&model_dir(tmp.path(), &g, "reference"), &Device::Cpu)
            .unwrap();
    assert!(
        reference.params().is_empty(),
        "the reference holds no trainable parameter"
    );
    let c = &g.cases;
    let (temperature, beta) = (
        c["temperature"].as_f64().unwrap(),
        c["beta"].as_f64().unwrap(),
    );
    let eos = c["eos"].as_u64().unwrap() as u32;
    let prompt = ids(&c["prompt"]);
    let img = image(&g);
    let rewards: Vec<f64> = c["grpo"]["rewards"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let (_, _, adv) = advantages(&rewards, 1e-4);
    for (a, want) in adv.iter().zip(c["grpo"]["advantages"].as_array().unwrap()) {
        assert!(
            (a - want.as_f64().unwrap()).abs() < 1e-6,
            "advantage {a} vs {want}"
        );
    }
    // The group's rows, cut after their first <|im_end|>, scored as one batch (the prompt once).
    let completions: Vec<Vec<u32>> = c["grpo"]["group"]
        .as_array()
        .unwrap()
        .iter()
        .map(|row| up_to_stop(&ids(row), &[eos]).to_vec())
        .collect();
    let lp = group_logprobs(&policy, &prompt, &img, &completions, temperature, true).unwrap();
    let lr = group_logprobs(&reference, &prompt, &img, &completions, temperature, false).unwrap();
    for (i, (p, r)) in lp.iter().zip(&lr).enumerate() {
        let want_p = &g.tensors[&format!("grpo.logp.{i}")];
        let want_r = &g.tensors[&format!("grpo.ref_logp.{i}")];
        assert_eq!(
            p.dims(),
            want_p.dims(),
            "row {i}: tokens after <|im_end|> are not part of it"
        );
        assert!(max_abs_diff(p, want_p) < 2e-5, "row {i} policy log-probs");
        // The frozen load multiplies by pre-transposed weights (another summation order).
        let off = max_abs_diff(r, want_r);
        assert!(off < 1e-4, "row {i} reference log-probs off by {off}");
    }
    let tokens = lp.iter().map(|t| t.dim(0).unwrap()).sum();
    let (loss, kl) = group_loss(&lp, &lr, &adv, beta, lp.len(), tokens).unwrap();
    let value = f64::from(loss.to_scalar::<f32>().unwrap());
    let want = c["grpo"]["loss"].as_f64().unwrap();
    assert!(rel(value, want) < 1e-5, "grpo loss {value} vs torch {want}");
    let k3: f64 = (0..4)
        .map(|i| {
            f64::from(
                g.tensors[&format!("grpo.k3.{i}")]
                    .sum_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap(),
            )
        })
        .sum::<f64>()
        / (0..4)
            .map(|i| g.tensors[&format!("grpo.k3.{i}")].dim(0).unwrap())
            .sum::<usize>() as f64;
    assert!(rel(kl, k3) < 1e-4, "mean k3 {kl} vs torch {k3}");
    let grads = loss.backward().unwrap();
    check_gradients(&policy, &grads, &g, "grpo");
    // The second group's rewards hardly vary: the paper's rule leaves it out.
    let skipped: Vec<f64> = c["grpo"]["skipped_rewards"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let (_, std, _) = advantages(&skipped, 1e-4);
    assert!((std - c["grpo"]["skipped_std"].as_f64().unwrap()).abs() < 1e-7);
    assert!(std < focusdrive_train::plan::GrpoSettings::default().min_reward_std);
}
