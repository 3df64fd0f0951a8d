//! PaDT visual-reference tokens on the tiny Qwen3-VL: projector names and init, gradients,
//! reference input embeddings, the masked extended head, the robust CE, mixed decoding, the
//! learned-id control and the `<|VRT_n|>` tokenizer.

use crate::common;
use crate::compare;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use compare::{abs_sum, max_abs, max_abs_diff};
use focusdrive_model::padt::{
    generate_mixed, lm_loss, to_global, FocusInput, FocusModel, LmTargets, PadtConfig,
    ReferenceTokenizer, Variant,
};
use focusdrive_model::qwen3vl::{
    checkpoint, ChatTokenizer, EmbedOverride, ForwardInput, GridThw, Qwen3Vl, SamplingOptions,
    VisionOutput,
};

const DEV: &Device = &Device::Cpu;
/// The tiny checkpoint's embedding rows (V) and `<|image_pad|>` id.
pub(crate) const V: u32 = 448;
const IMAGE: u32 = 412;
/// 1×4×6 patches → a 2×3 merged grid of 6 cells.
pub(crate) const GRID: GridThw = GridThw { t: 1, h: 4, w: 6 };
const CELLS: usize = 6;
pub(crate) const EOS: u32 = 402;

/// `<|vision_start|>` + 6 image pads + `<|vision_end|>` between text tokens.
pub(crate) fn prompt() -> Vec<u32> {
    let mut ids = vec![3, 17, 409];
    ids.extend([IMAGE; CELLS]);
    ids.extend([410, 25, 61, 8]);
    ids
}

/// Deterministic pixel rows `(24, 1536)`; `freq` tells images apart.
pub(crate) fn pixels(freq: f32) -> Tensor {
    let n = GRID.patches() * 1536;
    let v: Vec<f32> = (0..n).map(|i| (i as f32 * freq).sin()).collect();
    Tensor::from_vec(v, (GRID.patches(), 1536), DEV).unwrap()
}

/// A trainable model: the tiny checkpoint's Qwen3-VL weights, a fresh PaDT head.
pub(crate) fn model(padt: &PadtConfig) -> (FocusModel, VarMap) {
    let dir = common::tiny().model_dir();
    let cfg = checkpoint::load_config(&dir).unwrap();
    let mut varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, DEV);
    let vlm = Qwen3Vl::new(&cfg, vb.clone()).unwrap();
    varmap.load(dir.join("model.safetensors")).unwrap();
    let model = FocusModel::new(vlm, padt, vb).unwrap();
    (model, varmap)
}

fn var(varmap: &VarMap, name: &str) -> Tensor {
    varmap.data().lock().unwrap()[name].as_tensor().clone()
}

fn set(varmap: &mut VarMap, name: &str, value: &Tensor) {
    varmap.set_one(name, value).unwrap();
}

/// Moves the zero-initialised LayerNorm off zero (weight ≈ 1, bias small, both varied).
pub(crate) fn perturb_norm(varmap: &mut VarMap) {
    let w: Vec<f32> = (0..64)
        .map(|i| 1.0 + 0.3 * (i as f32 * 0.7).cos())
        .collect();
    let b: Vec<f32> = (0..64).map(|i| 0.1 * (i as f32 * 1.3).sin()).collect();
    set(
        varmap,
        "vis_norm.weight",
        &Tensor::new(w.as_slice(), DEV).unwrap(),
    );
    set(
        varmap,
        "vis_norm.bias",
        &Tensor::new(b.as_slice(), DEV).unwrap(),
    );
}

pub(crate) fn vision(model: &FocusModel, images: &[Tensor]) -> VisionOutput {
    let pv = Tensor::cat(images, 0).unwrap();
    let grids = vec![GRID; images.len()];
    model.vlm().encode_images(&pv, &grids).unwrap()
}

/// Teacher-forced forward of `ids` (one per sample, one image each).
/// A teacher-forced forward of one image per sample; errors are returned.
fn try_forward(
    model: &FocusModel,
    vis: &VisionOutput,
    ids: &[Vec<u32>],
) -> focusdrive_model::Result<focusdrive_model::padt::FocusOutput> {
    let positions: Vec<_> = ids
        .iter()
        .map(|s| model.vlm().rope_index(s, &[GRID]).unwrap())
        .collect();
    let images: Vec<_> = (0..ids.len()).map(|b| b * CELLS..(b + 1) * CELLS).collect();
    model.forward(
        &FocusInput {
            input_ids: ids,
            vision: Some(vis),
            images: &images,
            positions: Some(&positions),
            ..Default::default()
        },
        None,
    )
}

pub(crate) fn forward(
    model: &FocusModel,
    vis: &VisionOutput,
    ids: &[Vec<u32>],
) -> focusdrive_model::padt::FocusOutput {
    try_forward(model, vis, ids).unwrap()
}

/// Hidden state `(D)` of the last prompt position (independent of the projector: no
/// reference in the prompt).
fn last_hidden(model: &FocusModel, vis: &VisionOutput) -> Tensor {
    let ids = prompt();
    let out = forward(model, vis, std::slice::from_ref(&ids));
    out.hidden.get(0).unwrap().get(ids.len() - 1).unwrap()
}

/// Sets the projector so that, with the LayerNorm at weight 1 / bias 0 (ē = standardised
/// e, all of norm ≈ √D), `p_k = ē_k + 10·ĥ·⟨ê*, ē_k⟩` where ê* = ē / |ē| of merged row `row`
/// of `vis`: that row then scores highest against `h`, by about 10·|h|·|ē|.
fn aim_projector(
    varmap: &mut VarMap,
    vis: &VisionOutput,
    model: &FocusModel,
    row: usize,
    h: &Tensor,
) {
    set(
        varmap,
        "vis_norm.weight",
        &Tensor::ones(64, DType::F32, DEV).unwrap(),
    );
    set(
        varmap,
        "vis_norm.bias",
        &Tensor::zeros(64, DType::F32, DEV).unwrap(),
    );
    set(
        varmap,
        "vis_proj.0.weight",
        &Tensor::zeros((64, 64), DType::F32, DEV).unwrap(),
    );
    set(
        varmap,
        "vis_proj.1.weight",
        &Tensor::zeros((64, 64), DType::F32, DEV).unwrap(),
    );
    // With both linears zero the prototypes are ē itself.
    let ebar = model.prototypes(vis).unwrap().get(row).unwrap();
    let unit = |t: &Tensor| {
        t.broadcast_div(&t.sqr().unwrap().sum_all().unwrap().sqrt().unwrap())
            .unwrap()
    };
    let mut down = vec![0f32; 64 * 64];
    down[..64].copy_from_slice(&unit(&ebar).to_vec1::<f32>().unwrap());
    let mut up = vec![0f32; 64 * 64];
    for (i, x) in (unit(h) * 10.0)
        .unwrap()
        .to_vec1::<f32>()
        .unwrap()
        .into_iter()
        .enumerate()
    {
        up[i * 64] = x;
    }
    set(
        varmap,
        "vis_proj.0.weight",
        &Tensor::from_vec(down, (64, 64), DEV).unwrap(),
    );
    set(
        varmap,
        "vis_proj.1.weight",
        &Tensor::from_vec(up, (64, 64), DEV).unwrap(),
    );
}

fn argmax(row: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in row.iter().enumerate() {
        if v > row[best] {
            best = i;
        }
    }
    best
}

fn log_sum_exp(xs: impl Iterator<Item = f64> + Clone) -> f64 {
    let m = xs.clone().fold(f64::NEG_INFINITY, f64::max);
    m + xs.map(|x| (x - m).exp()).sum::<f64>().ln()
}

#[test]
fn projector_has_padt_names_and_is_exactly_zero_at_init() {
    let cfg = PadtConfig {
        variant: Variant::LearnedId,
        learned_id_rows: 10,
        ..PadtConfig::default()
    };
    let (model, varmap) = model(&cfg);
    let vis = vision(&model, &[pixels(0.37)]);
    let p = model.prototypes(&vis).unwrap();
    assert_eq!(p.dims(), &[CELLS, 64]);
    let peak = max_abs(&p);
    assert_eq!(
        peak, 0.0,
        "P must be exactly zero at init (zero-init LayerNorm)"
    );
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("model.safetensors");
    varmap.save(&path).unwrap();
    let saved = candle_core::safetensors::load(&path, DEV).unwrap();
    for (name, shape) in [
        ("vis_norm.weight", vec![64]),
        ("vis_norm.bias", vec![64]),
        ("vis_proj.0.weight", vec![64, 64]),
        ("vis_proj.1.weight", vec![64, 64]),
        ("vrt_id_embed.weight", vec![10, 64]),
    ] {
        let t = saved
            .get(name)
            .unwrap_or_else(|| panic!("no `{name}` saved"));
        assert_eq!(t.dims(), shape.as_slice(), "{name}");
    }
    // Linears normal(0, 0.02): the sample std of 4096 draws is within 10 %.
    let std = saved["vis_proj.0.weight"]
        .sqr()
        .unwrap()
        .mean_all()
        .unwrap()
        .sqrt()
        .unwrap();
    let std = std.to_scalar::<f32>().unwrap();
    assert!((std - 0.02).abs() < 0.002, "vis_proj.0 std {std}");
    // A rank-8 projector has the PaDT shapes [r, D] / [D, r].
    let (_, small) = self::model(&PadtConfig {
        rank: 8,
        ..PadtConfig::default()
    });
    assert_eq!(var(&small, "vis_proj.0.weight").dims(), &[8, 64]);
    assert_eq!(var(&small, "vis_proj.1.weight").dims(), &[64, 8]);
}

#[test]
fn a_saved_head_loads_back_from_a_checkpoint_builder() {
    let (model, mut varmap) = model(&PadtConfig::default());
    perturb_norm(&mut varmap);
    let vis = vision(&model, &[pixels(0.37)]);
    let want = model.prototypes(&vis).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("model.safetensors");
    varmap.save(&path).unwrap();
    let tensors = candle_core::safetensors::load(&path, DEV).unwrap();
    let vb = VarBuilder::from_tensors(tensors, DType::F32, DEV);
    let loaded = FocusModel::new(model.vlm().clone(), &PadtConfig::default(), vb).unwrap();
    assert_eq!(max_abs_diff(&loaded.prototypes(&vis).unwrap(), &want), 0.0);
    // A plain Qwen3-VL checkpoint has no projector: the missing name is reported.
    let plain =
        candle_core::safetensors::load(common::tiny().model_dir().join("model.safetensors"), DEV)
            .unwrap();
    let vb = VarBuilder::from_tensors(plain, DType::F32, DEV);
    let err = FocusModel::new(model.vlm().clone(), &PadtConfig::default(), vb).unwrap_err();
    assert!(err.to_string().contains("vis_norm"), "{err}");
}

/// `prompt ++ [20, V+2, V+4, 30, EOS]`, with the robust CE on both references of one object
/// of patches {2, 4, 5}.
pub(crate) fn reference_sequence() -> (Vec<u32>, LmTargets) {
    let p = prompt();
    let completion = [20, V + 2, V + 4, 30, EOS];
    let mut targets = LmTargets::completion(p.len(), &completion).unwrap();
    targets.targets[1].object_patches = vec![2, 4, 5];
    targets.targets[2].object_patches = vec![2, 4, 5];
    let mut ids = p;
    ids.extend(completion);
    (ids, targets)
}

fn gradient_norms(varmap: &VarMap, loss: &Tensor) -> Vec<(String, f32)> {
    let grads = loss.backward().unwrap();
    let data = varmap.data().lock().unwrap();
    let mut vars: Vec<(&String, &Var)> = data.iter().collect();
    vars.sort_by(|a, b| a.0.cmp(b.0));
    vars.into_iter()
        .map(|(name, v)| {
            let norm = grads.get(v.as_tensor()).map(abs_sum).unwrap_or(0.0);
            (name.clone(), norm)
        })
        .collect()
}

/// [`reference_sequence`] with every position supervised: the tiny model adds its last
/// deepstack feature after its last (third) layer, so that merger reaches only the image rows'
/// own hidden states.
pub(crate) fn every_position_supervised() -> (Vec<u32>, LmTargets) {
    let (ids, completion) = reference_sequence();
    let mut targets = LmTargets::completion(1, &ids[1..]).unwrap();
    let p = prompt().len();
    for (i, t) in completion.targets.into_iter().enumerate() {
        targets.targets[p - 1 + i] = t;
    }
    (ids, targets)
}

#[test]
fn every_parameter_receives_a_nonzero_gradient_from_lm_loss() {
    let (ids, targets) = every_position_supervised();
    for reference in [Variant::FocusDrive, Variant::LearnedId] {
        let cfg = PadtConfig {
            variant: reference,
            learned_id_rows: 8,
            ..PadtConfig::default()
        };
        let (model, mut varmap) = model(&cfg);
        let vis = vision(&model, &[pixels(0.37)]);
        // PaDT's quirk at exact init: P ≡ 0, so the projector linears get no gradient.
        let out = forward(&model, &vis, std::slice::from_ref(&ids));
        let loss = lm_loss(&model, &out, std::slice::from_ref(&targets)).unwrap();
        let norms = gradient_norms(&varmap, &loss);
        for (name, g) in &norms {
            if name.starts_with("vis_proj") {
                assert_eq!(*g, 0.0, "{reference:?}: {name} at exact init");
            }
        }
        assert!(norms.iter().any(|(n, g)| n == "vis_norm.bias" && *g > 0.0));
        // Off zero, every parameter learns.
        perturb_norm(&mut varmap);
        let out = forward(&model, &vis, std::slice::from_ref(&ids));
        let loss = lm_loss(&model, &out, std::slice::from_ref(&targets)).unwrap();
        let norms = gradient_norms(&varmap, &loss);
        assert!(norms.len() > 50, "only {} parameters", norms.len());
        let missing: Vec<_> = norms
            .iter()
            .filter(|(_, g)| g.is_nan() || *g <= 0.0)
            .collect();
        assert!(
            missing.is_empty(),
            "{reference:?}: no gradient for {missing:?}"
        );
        let has_table = norms.iter().any(|(n, _)| n == "vrt_id_embed.weight");
        assert_eq!(has_table, reference == Variant::LearnedId);
    }
}

#[test]
fn greedy_decoding_emits_the_dominating_reference_and_feeds_its_prototype() {
    let (model, mut varmap) = model(&PadtConfig::default());
    let pv = pixels(0.37);
    let vis = vision(&model, std::slice::from_ref(&pv));
    let h = last_hidden(&model, &vis);
    let chosen = 4;
    aim_projector(&mut varmap, &vis, &model, chosen, &h);
    let params = SamplingOptions::greedy(3, vec![EOS]);
    let mut streamed = Vec::new();
    let gen = generate_mixed(&model, &prompt(), &pv, GRID, &params, |t| {
        streamed.push(t.id);
        Ok(())
    })
    .unwrap();
    let ids: Vec<u32> = gen.tokens.iter().map(|t| t.id).collect();
    assert_eq!(ids, streamed);
    assert_eq!(ids[0], V + chosen as u32, "first token {ids:?}");
    assert!(
        gen.tokens[0].logprob > -1e-3,
        "logprob {}",
        gen.tokens[0].logprob
    );
    assert_eq!(gen.hidden.dims(), &[ids.len(), 64]);
    assert!(max_abs_diff(&gen.hidden.get(0).unwrap(), &h) < 1e-5);
    // The step after the reference: a Qwen3-VL forward whose last input embedding is set by
    // hand to the prototype P[chosen] gives the same hidden state.
    let protos = model.prototypes(&vis).unwrap();
    assert!(max_abs_diff(&gen.prototypes, &protos) < 1e-6);
    let mut seq = prompt();
    seq.push(0);
    let pos = [model.vlm().rope_index(&seq, &[GRID]).unwrap()];
    let l = seq.len();
    let ov = EmbedOverride {
        positions: vec![(0, l - 1)],
        rows: protos.get(chosen).unwrap().unsqueeze(0).unwrap(),
    };
    let run = |overrides: Option<&EmbedOverride>| {
        let out = model
            .vlm()
            .forward(
                &ForwardInput {
                    input_ids: &[seq.clone()],
                    vision: Some(&vis),
                    overrides,
                    positions: Some(&pos),
                    ..Default::default()
                },
                None,
            )
            .unwrap();
        out.hidden.get(0).unwrap().get(l - 1).unwrap()
    };
    let want = run(Some(&ov));
    let d = max_abs_diff(&gen.hidden.get(1).unwrap(), &want);
    assert!(d < 1e-4, "hidden after the reference differs by {d}");
    // The placeholder's text embedding would give another state.
    assert!(max_abs_diff(&run(None), &want) > 1e-2);
}

#[test]
fn other_images_references_are_minus_inf_and_never_picked() {
    let (model, mut varmap) = model(&PadtConfig::default());
    let vis = vision(&model, &[pixels(0.37), pixels(0.11)]);
    let ids = vec![prompt(), prompt()];
    let h0 = forward(&model, &vis, &ids)
        .hidden
        .get(0)
        .unwrap()
        .get(ids[0].len() - 1)
        .unwrap();
    // Aim at cell 3 of image 1 (row 6 + 3) with sample 0's hidden state.
    aim_projector(&mut varmap, &vis, &model, CELLS + 3, &h0);
    let out = forward(&model, &vis, &ids);
    let ext = model.extended_logits(&out.hidden, &out.prototypes).unwrap();
    let (v, n) = (V as usize, 2 * CELLS);
    assert_eq!(ext.dims(), &[2, ids[0].len(), v + n]);
    let text = model.vlm().logits(&out.hidden).unwrap();
    for b in 0..2 {
        let row = ext.get(b).unwrap();
        assert!(max_abs_diff(&row.narrow(1, 0, v).unwrap(), &text.get(b).unwrap()) < 1e-6);
        let own = row.narrow(1, v + b * CELLS, CELLS).unwrap();
        let scores = model
            .reference_scores(&out.hidden.get(b).unwrap(), &out.prototypes[b])
            .unwrap();
        // Relative: the aimed prototypes score in the hundreds.
        let scale = max_abs(&scores);
        let d = max_abs_diff(&own, &scores);
        assert!(
            d <= 1e-6 * scale,
            "sample {b}: own references differ by {d} (scale {scale})"
        );
        let other = row
            .narrow(1, v + (1 - b) * CELLS, CELLS)
            .unwrap()
            .flatten_all()
            .unwrap();
        let other = other.to_vec1::<f32>().unwrap();
        assert!(
            other.iter().all(|&x| x == f32::NEG_INFINITY),
            "sample {b}: {other:?}"
        );
    }
    // Unmasked, sample 0 would pick image 1's cell 3; masked, it never leaves its own columns.
    let last = ids[0].len() - 1;
    let all = Tensor::cat(&out.prototypes, 0).unwrap();
    let h = out
        .hidden
        .get(0)
        .unwrap()
        .get(last)
        .unwrap()
        .unsqueeze(0)
        .unwrap();
    let raw = model
        .vlm()
        .logits_with_extra(&h, &all)
        .unwrap()
        .squeeze(0)
        .unwrap();
    assert_eq!(argmax(&raw.to_vec1::<f32>().unwrap()), v + CELLS + 3);
    let masked = ext
        .get(0)
        .unwrap()
        .get(last)
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    let pick = argmax(&masked);
    assert!(pick < v + CELLS, "sample 0 picked column {pick}");
}

/// `−Σ log p / (T + 1e-4)` by hand over a logits row set, with `masked` columns removed.
fn hand_loss(rows: &[Vec<f32>], targets: &[(usize, u32, Vec<usize>)]) -> f64 {
    let mut sum = 0.0;
    for (pos, y, masked) in targets {
        let row = &rows[*pos];
        let allowed = row
            .iter()
            .enumerate()
            .filter(|(j, _)| !masked.contains(j))
            .map(|(_, &x)| f64::from(x));
        sum += f64::from(row[*y as usize]) - log_sum_exp(allowed);
    }
    -sum / (targets.len() as f64 + 1e-4)
}

#[test]
fn robust_ce_masks_exactly_the_other_valid_patches() {
    let (model, mut varmap) = model(&PadtConfig::default());
    perturb_norm(&mut varmap);
    let vis = vision(&model, &[pixels(0.37)]);
    let (ids, targets) = reference_sequence();
    let out = forward(&model, &vis, std::slice::from_ref(&ids));
    let ext = model.extended_logits(&out.hidden, &out.prototypes).unwrap();
    let rows = ext.get(0).unwrap().to_vec2::<f32>().unwrap();
    let p = prompt().len();
    let v = V as usize;
    let tg = |i: usize, masked: Vec<usize>| (p - 1 + i, ids[p + i], masked);
    let robust = hand_loss(
        &rows,
        &[
            tg(0, vec![]),
            tg(1, vec![v + 4, v + 5]),
            tg(2, vec![v + 2, v + 5]),
            tg(3, vec![]),
            tg(4, vec![]),
        ],
    );
    let got = lm_loss(&model, &out, std::slice::from_ref(&targets))
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert!(
        (f64::from(got) - robust).abs() < 1e-5,
        "robust CE {got} vs {robust}"
    );
    let plain_targets = LmTargets::completion(p, &ids[p..]).unwrap();
    let plain = hand_loss(&rows, &(0..5).map(|i| tg(i, vec![])).collect::<Vec<_>>());
    let got_plain = lm_loss(&model, &out, std::slice::from_ref(&plain_targets))
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert!(
        (f64::from(got_plain) - plain).abs() < 1e-5,
        "plain CE {got_plain} vs {plain}"
    );
    assert!(
        (robust - plain).abs() > 1e-4,
        "the mask changed nothing: {robust} vs {plain}"
    );

    // Batch of two images: mean of the per-sample losses, scored on the masked global head.
    let vis2 = vision(&model, &[pixels(0.37), pixels(0.11)]);
    let out2 = forward(&model, &vis2, &[ids.clone(), ids.clone()]);
    let ext2 = model
        .extended_logits(&out2.hidden, &out2.prototypes)
        .unwrap();
    let mut want = 0.0;
    for b in 0..2 {
        let rows = ext2.get(b).unwrap().to_vec2::<f32>().unwrap();
        let g = |i: usize, masked: Vec<u32>| {
            let y = to_global(ids[p + i], V, b * CELLS).unwrap();
            let masked = masked.iter().map(|&k| v + b * CELLS + k as usize).collect();
            (p - 1 + i, y, masked)
        };
        want += hand_loss(
            &rows,
            &[
                g(0, vec![]),
                g(1, vec![4, 5]),
                g(2, vec![2, 5]),
                g(3, vec![]),
                g(4, vec![]),
            ],
        );
    }
    want /= 2.0;
    let got = lm_loss(&model, &out2, &[targets.clone(), targets])
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert!(
        (f64::from(got) - want).abs() < 1e-5,
        "batch loss {got} vs {want}"
    );
}

#[test]
fn bad_targets_and_references_are_errors_naming_the_values() {
    let (model, _) = model(&PadtConfig::default());
    let vis = vision(&model, &[pixels(0.37)]);
    let mut ids = prompt();
    ids.push(V + 6);
    let err = try_forward(&model, &vis, &[ids]).unwrap_err().to_string();
    assert!(
        err.contains("<|VRT_6|>") && err.contains("6 cells"),
        "{err}"
    );
    let (ids, mut targets) = reference_sequence();
    let out = forward(&model, &vis, &[ids]);
    targets.targets[1].object_patches = vec![9];
    let err = lm_loss(&model, &out, &[targets]).unwrap_err().to_string();
    assert!(
        err.contains("object patch 9") && err.contains("6 cells"),
        "{err}"
    );
}

#[test]
fn learned_ids_embed_from_the_table_and_keep_prototype_logits() {
    let cfg = PadtConfig {
        variant: Variant::LearnedId,
        learned_id_rows: 4,
        ..PadtConfig::default()
    };
    let (model, mut varmap) = model(&cfg);
    perturb_norm(&mut varmap);
    let vis = vision(&model, &[pixels(0.37)]);
    let mut ids = prompt();
    ids.extend([20, V + 3, 30]);
    let out = forward(&model, &vis, std::slice::from_ref(&ids));
    // By hand: Qwen3-VL with table row 3 as the input embedding at the reference position.
    let table = var(&varmap, "vrt_id_embed.weight");
    let at = ids.len() - 2;
    let mut fed = ids.clone();
    fed[at] = 0;
    let pos = [model.vlm().rope_index(&fed, &[GRID]).unwrap()];
    let ov = EmbedOverride {
        positions: vec![(0, at)],
        rows: table.get(3).unwrap().unsqueeze(0).unwrap(),
    };
    let want = model
        .vlm()
        .forward(
            &ForwardInput {
                input_ids: &[fed],
                vision: Some(&vis),
                overrides: Some(&ov),
                positions: Some(&pos),
                ..Default::default()
            },
            None,
        )
        .unwrap();
    assert!(max_abs_diff(&out.hidden, &want.hidden) < 1e-5);
    // The output side is unchanged: reference logits are h·P(I)ᵀ.
    let ext = model.extended_logits(&out.hidden, &out.prototypes).unwrap();
    let h = out.hidden.get(0).unwrap();
    let p = model.prototypes(&vis).unwrap();
    let by_hand = h.matmul(&p.t().unwrap()).unwrap();
    let refs = ext.get(0).unwrap().narrow(1, V as usize, CELLS).unwrap();
    // Relative: the projector is drawn afresh (unseeded) on every run, so the scores'
    // magnitude varies; the head and the hand product differ only in f32 rounding.
    let scale = max_abs(&by_hand).max(1.0);
    let diff = max_abs_diff(&refs, &by_hand);
    assert!(diff <= 1e-5 * scale, "{diff} at scale {scale}");
    // A cell beyond the table is an error naming the table size.
    let mut bad = prompt();
    bad.push(V + 5);
    let err = try_forward(&model, &vis, &[bad]).unwrap_err().to_string();
    assert!(err.contains("table of 4 rows"), "{err}");
}

#[test]
fn text_variants_have_the_plain_head_and_reject_references() {
    for variant in [Variant::TextCot, Variant::Text2d] {
        let cfg = PadtConfig {
            variant,
            ..PadtConfig::default()
        };
        let (model, varmap) = model(&cfg);
        assert!(!varmap
            .data()
            .lock()
            .unwrap()
            .keys()
            .any(|k| k.starts_with("vis_")));
        let vis = vision(&model, &[pixels(0.37)]);
        let out = forward(&model, &vis, &[prompt()]);
        assert!(out.prototypes.is_empty());
        let ext = model.extended_logits(&out.hidden, &out.prototypes).unwrap();
        assert_eq!(ext.dims(), &[1, prompt().len(), V as usize]);
        let mut ids = prompt();
        ids.push(V);
        let err = try_forward(&model, &vis, &[ids]).unwrap_err().to_string();
        assert!(err.contains(variant.name()) && err.contains("448"), "{err}");
        let gen = generate_mixed(
            &model,
            &prompt(),
            &pixels(0.37),
            GRID,
            &SamplingOptions::greedy(2, vec![]),
            |_| Ok(()),
        )
        .unwrap();
        assert!(gen.tokens.iter().all(|t| t.id < V));
    }
}

#[test]
fn config_serialises_with_the_shared_variant_names() {
    let cfg: PadtConfig = serde_json::from_str(
        r#"{"rank": 64, "ln_eps": 1e-5, "variant": "learned_id", "learned_id_rows": 2040}"#,
    )
    .unwrap();
    assert_eq!(cfg.variant, Variant::LearnedId);
    let json = serde_json::to_string(&PadtConfig::default()).unwrap();
    assert!(json.contains(r#""variant":"focusdrive""#), "{json}");
    // The old two-field layout is refused by name, not silently read.
    let old = serde_json::from_str::<PadtConfig>(
        r#"{"rank": 64, "ln_eps": 1e-5, "reference": {"kind": "prototype"}, "variant": "visual_reference"}"#,
    )
    .unwrap_err()
    .to_string();
    assert!(
        old.contains("reference") || old.contains("visual_reference"),
        "{old}"
    );
    let bad = PadtConfig {
        learned_id_rows: 0,
        ..cfg
    };
    let dir = common::tiny().model_dir();
    let qcfg = checkpoint::load_config(&dir).unwrap();
    let vb = VarBuilder::from_varmap(&VarMap::new(), DType::F32, DEV);
    let vlm = Qwen3Vl::new(&qcfg, vb.clone()).unwrap();
    let err = FocusModel::new(vlm, &bad, vb).unwrap_err().to_string();
    assert!(err.contains("learned_id_rows 0"), "{err}");
}

#[test]
fn reference_tokenizer_round_trips_and_prints_fillers() {
    let dir = common::tiny().model_dir();
    let cfg = checkpoint::load_config(&dir).unwrap();
    let tok = ChatTokenizer::from_dir(&dir, &cfg).unwrap();
    assert_eq!(tok.vocab_size(), 416);
    let rt = ReferenceTokenizer::new(&tok, V, CELLS).unwrap();
    let text = "text <|VRT_5|> more";
    let ids = rt.encode(text).unwrap();
    assert_eq!(
        ids.iter().filter(|&&i| i >= V).collect::<Vec<_>>(),
        vec![&(V + 5)]
    );
    let at = ids.iter().position(|&i| i == V + 5).unwrap();
    assert_eq!(ids[..at], tok.encode_plain("text ").unwrap()[..]);
    assert_eq!(ids[at + 1..], tok.encode_plain(" more").unwrap()[..]);
    assert_eq!(rt.decode(&ids).unwrap(), text);
    // Malformed references stay text.
    let ids = rt.encode("a <|VRT_|> b").unwrap();
    assert!(ids.iter().all(|&i| i < V));
    let err = rt.encode("x <|VRT_6|>").unwrap_err().to_string();
    assert!(
        err.contains("<|VRT_6|>") && err.contains("6 cells"),
        "{err}"
    );
    assert_eq!(
        rt.decode(&[416, 447, V + 1]).unwrap(),
        "<|empty_token_0|><|empty_token_31|><|VRT_1|>"
    );
    assert!(rt.decode(&[V + 6]).is_err());
}

#[test]
fn projector_head_and_loss_match_pytorch() {
    // tools/golden/padt.py: PaDT's projector, extended logits and robust-CE loss in PyTorch.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/padt/golden.safetensors");
    let golden = candle_core::safetensors::load(&path, DEV).unwrap();
    let cfg = PadtConfig {
        rank: 8,
        ..PadtConfig::default()
    };
    let dir = common::tiny().model_dir();
    let vlm = checkpoint::load_model(
        &dir,
        &checkpoint::load_config(&dir).unwrap(),
        &Default::default(),
    )
    .unwrap();
    let vb = VarBuilder::from_tensors(golden.clone(), DType::F32, DEV);
    let model = FocusModel::new(vlm, &cfg, vb).unwrap();
    let vis = VisionOutput {
        embeds: golden["e"].clone(),
        deepstack: Vec::new(),
        grids: vec![GRID],
    };
    let protos = model.prototypes(&vis).unwrap();
    let dp = max_abs_diff(&protos, &golden["prototypes"]);
    let out = focusdrive_model::padt::FocusOutput {
        hidden: golden["hidden"].clone(),
        prototypes: vec![protos],
    };
    let ext = model.extended_logits(&out.hidden, &out.prototypes).unwrap();
    let dl = max_abs_diff(&ext, &golden["logits"]);
    let completion = [20, V + 2, V + 4, 30, EOS];
    let mut targets = LmTargets::completion(7, &completion).unwrap();
    targets.targets[1].object_patches = vec![2, 4, 5];
    targets.targets[2].object_patches = vec![2, 4, 5];
    let scalar = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap()[0];
    let loss = scalar(&lm_loss(&model, &out, &[targets]).unwrap());
    let plain = scalar(
        &lm_loss(
            &model,
            &out,
            &[LmTargets::completion(7, &completion).unwrap()],
        )
        .unwrap(),
    );
    let (wl, wp) = (scalar(&golden["loss"]), scalar(&golden["plain_loss"]));
    eprintln!(
        "PaDT golden: P max |Δ| {dp:e}, logits {dl:e}, loss {:e}, plain {:e}",
        (loss - wl).abs(),
        (plain - wp).abs()
    );
    assert!(dp < 1e-5 && dl < 1e-4, "prototypes {dp}, logits {dl}");
    assert!((loss - wl).abs() < 1e-5, "robust loss {loss} vs {wl}");
    assert!((plain - wp).abs() < 1e-5, "plain loss {plain} vs {wp}");
}
