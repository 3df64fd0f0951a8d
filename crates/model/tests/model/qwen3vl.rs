//! Golden tests of the Qwen3-VL port against transformers outputs (`tools/golden/qwen3vl.py`),
//! plus loading variants, embedding overrides, errors and the gradient check.

use crate::common;
use crate::compare;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use common::{all_cases, tiny, Case};
use compare::{abs_sum, max_abs_diff};
use focusdrive_model::qwen3vl::{
    checkpoint, generate, Checkpoint, CheckpointLoadOptions, EmbedOverride, ForwardInput, GridThw,
    Qwen3Vl, SamplingOptions,
};

/// The case's checkpoint on the tests' device ([`common::device`]).
fn load(case: &Case) -> Checkpoint {
    let options = CheckpointLoadOptions {
        device: common::device(),
        ..CheckpointLoadOptions::default()
    };
    Checkpoint::load(&case.model_dir(), &options).expect("checkpoint loads")
}

fn grid_of(case: &Case, name: &str) -> GridThw {
    let g = case
        .tensor(&format!("proc.{name}.grid"))
        .to_vec1::<i64>()
        .unwrap();
    GridThw {
        t: g[0] as usize,
        h: g[1] as usize,
        w: g[2] as usize,
    }
}

/// The golden pixel values of the chat image (HF processor output).
fn golden_pixels(case: &Case, ckpt: &Checkpoint) -> (Tensor, GridThw) {
    let levels = case
        .tensor("proc.main.levels")
        .flatten_all()
        .unwrap()
        .to_vec1::<u8>()
        .unwrap();
    let pv = ckpt
        .processor
        .pixel_values(&levels, &common::device())
        .unwrap();
    (pv, grid_of(case, "main"))
}

fn chat_ids(case: &Case) -> Vec<u32> {
    case.meta["chat"]["input_ids"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as u32)
        .collect()
}

#[test]
fn processor_levels_are_identical_to_transformers() {
    for case in all_cases() {
        let ckpt = load(&case);
        for entry in case.meta["processor"].as_array().unwrap() {
            let name = entry["name"].as_str().unwrap();
            let img = image::open(case.dir.join(entry["file"].as_str().unwrap()))
                .unwrap()
                .to_rgb8();
            let out = ckpt.processor.process(&img).unwrap();
            assert_eq!(out.grid, grid_of(&case, name), "{name}: grid_thw");
            assert_eq!(
                out.resized,
                (out.grid.w * 16, out.grid.h * 16),
                "{name}: resized size"
            );
            let want = case
                .tensor(&format!("proc.{name}.levels"))
                .flatten_all()
                .unwrap()
                .to_vec1::<u8>()
                .unwrap();
            assert_eq!(out.levels.len(), want.len(), "{name}: pixel_values size");
            let diffs: Vec<i32> = out
                .levels
                .iter()
                .zip(&want)
                .map(|(&a, &b)| (i32::from(a) - i32::from(b)).abs())
                .collect();
            let max = diffs.iter().copied().max().unwrap_or(0);
            let off = diffs.iter().filter(|&&d| d != 0).count();
            eprintln!(
                "processor {name}: max |Δ| = {max} level(s), {off}/{} values differ",
                diffs.len()
            );
            // Measured: identical on every golden image (the int16 fixed-point path is ported exactly).
            assert_eq!(max, 0, "{name}: {off} levels differ, by up to {max}");
        }
    }
}

#[test]
fn chat_prompt_ids_match_the_template() {
    for case in all_cases() {
        let ckpt = load(&case);
        let prompt = case.meta["chat"]["prompt"].as_str().unwrap();
        let g = grid_of(&case, "main");
        let ids = ckpt.tokenizer.chat_ids(prompt, g.merged_tokens(2)).unwrap();
        assert_eq!(ids, chat_ids(&case));
        let rendered = focusdrive_model::qwen3vl::chat::render_user_image_turn(prompt);
        assert_eq!(
            rendered,
            case.meta["chat"]["template_text"].as_str().unwrap()
        );
    }
}

#[test]
fn rope_index_matches() {
    for case in all_cases() {
        let ckpt = load(&case);
        let pos = ckpt
            .model
            .rope_index(&chat_ids(&case), &[grid_of(&case, "main")])
            .unwrap();
        let want = case.tensor("rope.position_ids").to_vec2::<i64>().unwrap();
        for (axis, want_axis) in want.iter().enumerate() {
            assert_eq!(&pos.axes[axis], want_axis, "axis {axis}");
        }
        assert_eq!(
            pos.delta,
            case.tensor("rope.delta").to_vec1::<i64>().unwrap()[0]
        );
    }
}

#[test]
fn vision_embeddings_and_deepstack_match() {
    for case in all_cases() {
        let ckpt = load(&case);
        let (pv, g) = golden_pixels(&case, &ckpt);
        let out = ckpt.model.encode_images(&pv, &[g]).unwrap();
        let d = max_abs_diff(&out.embeds, case.tensor("vision.embeds"));
        eprintln!("vision embeds max |Δ| = {d:e}");
        assert!(d < common::tolerance(1e-4), "vision embeds differ by {d}");
        let n_ds = ckpt
            .model
            .config()
            .vision_config
            .deepstack_visual_indexes
            .len();
        assert_eq!(out.deepstack.len(), n_ds);
        for (k, f) in out.deepstack.iter().enumerate() {
            let d = max_abs_diff(f, case.tensor(&format!("vision.deepstack.{k}")));
            assert!(d < common::tolerance(1e-4), "deepstack {k} differs by {d}");
        }
    }
}

fn prefill(ckpt: &Checkpoint, case: &Case) -> (Tensor, Tensor) {
    let (pv, g) = golden_pixels(case, ckpt);
    let ids = chat_ids(case);
    let vis = ckpt.model.encode_images(&pv, &[g]).unwrap();
    let pos = [ckpt.model.rope_index(&ids, &[g]).unwrap()];
    let batch = vec![ids];
    let out = ckpt
        .model
        .forward(
            &ForwardInput {
                input_ids: &batch,
                vision: Some(&vis),
                positions: Some(&pos),
                ..Default::default()
            },
            None,
        )
        .unwrap();
    let logits = ckpt.model.logits(&out.hidden).unwrap().squeeze(0).unwrap();
    (out.hidden.squeeze(0).unwrap(), logits)
}

#[test]
fn prefill_logits_and_hidden_states_match_within_1e4() {
    for case in all_cases() {
        let ckpt = load(&case);
        let (hidden, logits) = prefill(&ckpt, &case);
        let dl = max_abs_diff(&logits, case.tensor("prefill.logits"));
        let dh = max_abs_diff(&hidden, case.tensor("prefill.hidden"));
        eprintln!("prefill logits max |Δ| = {dl:e}, hidden max |Δ| = {dh:e}");
        assert!(dl < common::tolerance(1e-4), "logits differ by {dl}");
        assert!(dh < common::tolerance(1e-4), "hidden states differ by {dh}");
    }
}

/// The decoding loop's head (`decode_logits`, which streams the head as stored for up to 16
/// rows) gives the same logits as `logits` bit for bit, in f32 and bf16, for 1, 3 and 16 rows of
/// the prefill's hidden states.
#[test]
fn decode_logits_equal_the_logits_bit_for_bit() {
    let bits = |t: &Tensor| -> Vec<u32> {
        let v = t.to_dtype(DType::F32).unwrap().flatten_all().unwrap();
        v.to_vec1::<f32>()
            .unwrap()
            .iter()
            .map(|x| x.to_bits())
            .collect()
    };
    for case in all_cases() {
        let ckpt = load(&case);
        let (hidden, _) = prefill(&ckpt, &case);
        for dtype in [DType::F32, DType::BF16] {
            for rows in [1, 3, 16] {
                let h = hidden.narrow(0, 0, rows).unwrap().to_dtype(dtype).unwrap();
                let want = bits(&ckpt.model.logits(&h).unwrap());
                let got = bits(&ckpt.model.decode_logits(&h).unwrap());
                assert_eq!(got.len(), want.len(), "{dtype:?}, {rows} rows");
                let differ = got.iter().zip(&want).filter(|(a, b)| a != b).count();
                assert_eq!(differ, 0, "{dtype:?}, {rows} rows: {differ} logits differ");
            }
        }
    }
}

#[test]
fn greedy_continuation_is_identical_and_decode_logits_match() {
    for case in all_cases() {
        let ckpt = load(&case);
        let (pv, g) = golden_pixels(&case, &ckpt);
        let want = case.tensor("greedy.tokens").to_vec1::<i64>().unwrap();
        let params = SamplingOptions::greedy(16, ckpt.tokenizer.default_stop_ids());
        let out = generate(
            &ckpt.model,
            &chat_ids(&case),
            Some((&pv, &[g])),
            &params,
            true,
            |_| Ok(()),
        )
        .unwrap();
        let got: Vec<i64> = out.tokens.iter().map(|t| i64::from(t.id)).collect();
        assert_eq!(got, want, "greedy tokens");
        let scores = case.tensor("greedy.scores");
        for (i, step) in out.step_logits.iter().enumerate() {
            let row = scores.get(i).unwrap();
            let mine = Tensor::from_slice(step, step.len(), &Device::Cpu).unwrap();
            let d = max_abs_diff(&mine, &row);
            assert!(
                d < common::tolerance(1e-4),
                "decode step {i}: logits differ by {d}"
            );
        }
    }
}

#[test]
fn sharded_checkpoint_with_index_loads_the_same_weights() {
    let case = tiny();
    let tensors =
        candle_core::safetensors::load(case.model_dir().join("model.safetensors"), &Device::Cpu)
            .unwrap();
    let tmp = tempfile::tempdir().unwrap();
    for f in [
        "config.json",
        "tokenizer.json",
        "processor_config.json",
        "generation_config.json",
    ] {
        std::fs::copy(case.model_dir().join(f), tmp.path().join(f)).unwrap();
    }
    let mut names: Vec<&String> = tensors.keys().collect();
    names.sort();
    let (a, b) = names.split_at(names.len() / 2);
    let mut weight_map = serde_json::Map::new();
    for (file, part) in [
        ("model-00001-of-00002.safetensors", a),
        ("model-00002-of-00002.safetensors", b),
    ] {
        let shard: std::collections::HashMap<String, Tensor> = part
            .iter()
            .map(|n| ((*n).clone(), tensors[*n].clone()))
            .collect();
        candle_core::safetensors::save(&shard, tmp.path().join(file)).unwrap();
        for n in part.iter() {
            weight_map.insert((*n).clone(), serde_json::Value::String(file.into()));
        }
    }
    let index = serde_json::json!({ "metadata": {}, "weight_map": weight_map });
    std::fs::write(
        tmp.path().join("model.safetensors.index.json"),
        index.to_string(),
    )
    .unwrap();
    assert_eq!(checkpoint::safetensors_files(tmp.path()).unwrap().len(), 2);
    let ckpt = Checkpoint::load(tmp.path(), &CheckpointLoadOptions::default()).unwrap();
    let (_, logits) = prefill(&ckpt, &case);
    let d = max_abs_diff(&logits, case.tensor("prefill.logits"));
    assert!(d < 1e-4, "sharded logits differ by {d}");
}

#[test]
fn bf16_storage_loads_and_stays_close() {
    let case = tiny();
    let tensors =
        candle_core::safetensors::load(case.model_dir().join("model.safetensors"), &Device::Cpu)
            .unwrap();
    let tmp = tempfile::tempdir().unwrap();
    for f in ["config.json", "tokenizer.json", "processor_config.json"] {
        std::fs::copy(case.model_dir().join(f), tmp.path().join(f)).unwrap();
    }
    let bf: std::collections::HashMap<String, Tensor> = tensors
        .iter()
        .map(|(k, v)| (k.clone(), v.to_dtype(DType::BF16).unwrap()))
        .collect();
    candle_core::safetensors::save(&bf, tmp.path().join("model.safetensors")).unwrap();
    // bf16 weights, f32 compute: only the weight rounding separates it from the reference.
    let ckpt = Checkpoint::load(tmp.path(), &CheckpointLoadOptions::default()).unwrap();
    let (_, logits) = prefill(&ckpt, &case);
    let want = case.tensor("prefill.logits");
    let d = max_abs_diff(&logits, want);
    let scale = max_abs_diff(want, &want.zeros_like().unwrap());
    eprintln!("bf16-stored weights: logits max |Δ| = {d:e} (logit scale {scale:e})");
    assert!(d < 0.05 * scale.max(1.0), "bf16 logits differ by {d}");
    // bf16 compute also runs end to end.
    let opts = CheckpointLoadOptions {
        dtype: DType::BF16,
        device: Device::Cpu,
    };
    let ckpt = Checkpoint::load(tmp.path(), &opts).unwrap();
    let (_, logits) = prefill(&ckpt, &case);
    assert_eq!(logits.dtype(), DType::BF16);
    let d = max_abs_diff(&logits, want);
    eprintln!("bf16 compute: logits max |Δ| = {d:e}");
    assert!(
        d < 0.25 * scale.max(1.0),
        "bf16 compute logits differ by {d}"
    );
}

#[test]
fn overriding_image_positions_with_the_image_embeddings_reproduces_the_scatter() {
    let case = tiny();
    let ckpt = load(&case);
    let (pv, g) = golden_pixels(&case, &ckpt);
    let ids = chat_ids(&case);
    let vis = ckpt.model.encode_images(&pv, &[g]).unwrap();
    let image_id = ckpt.model.config().image_token_id;
    let positions: Vec<(usize, usize)> = ids
        .iter()
        .enumerate()
        .filter(|(_, &t)| t == image_id)
        .map(|(i, _)| (0, i))
        .collect();
    let ov = EmbedOverride {
        positions,
        rows: vis.embeds.clone(),
    };
    let pos = [ckpt.model.rope_index(&ids, &[g]).unwrap()];
    let batch = vec![ids.clone()];
    let run = |vision, overrides| {
        ckpt.model
            .forward(
                &ForwardInput {
                    input_ids: &batch,
                    vision,
                    overrides,
                    positions: Some(&pos),
                    ..Default::default()
                },
                None,
            )
            .unwrap()
            .hidden
    };
    let scattered = run(Some(&vis), None);
    let overridden = run(Some(&vis), Some(&ov));
    assert!(max_abs_diff(&scattered, &overridden) < 1e-6);
    // A different row at one text position changes that position and later ones only.
    let d = ckpt.model.config().text_config.hidden_size;
    let ov2 = EmbedOverride {
        positions: vec![(0, ids.len() - 3)],
        rows: Tensor::ones((1, d), DType::F32, &Device::Cpu).unwrap(),
    };
    let changed = run(Some(&vis), Some(&ov2));
    let l = ids.len();
    let early = max_abs_diff(
        &scattered.narrow(1, 0, l - 3).unwrap(),
        &changed.narrow(1, 0, l - 3).unwrap(),
    );
    let late = max_abs_diff(
        &scattered.narrow(1, l - 3, 3).unwrap(),
        &changed.narrow(1, l - 3, 3).unwrap(),
    );
    assert!(
        early < 1e-6,
        "causality: earlier positions moved by {early}"
    );
    assert!(late > 1e-3, "the override had no effect ({late})");
}

#[test]
fn every_parameter_receives_a_nonzero_gradient_from_a_logit_loss() {
    let case = tiny();
    let cfg = checkpoint::load_config(&case.model_dir()).unwrap();
    let mut varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let model = Qwen3Vl::new(&cfg, vb).unwrap();
    varmap
        .load(case.model_dir().join("model.safetensors"))
        .unwrap();
    let ckpt = load(&case);
    let (pv, g) = golden_pixels(&case, &ckpt);
    let ids = chat_ids(&case);
    let vis = model.encode_images(&pv, &[g]).unwrap();
    let pos = [model.rope_index(&ids, &[g]).unwrap()];
    let batch = vec![ids.clone()];
    let out = model
        .forward(
            &ForwardInput {
                input_ids: &batch,
                vision: Some(&vis),
                positions: Some(&pos),
                ..Default::default()
            },
            None,
        )
        .unwrap();
    let logits = model.logits(&out.hidden).unwrap().squeeze(0).unwrap();
    // Next-token cross-entropy over the prompt itself.
    let l = ids.len();
    let logp = generate::log_softmax(&logits.narrow(0, 0, l - 1).unwrap()).unwrap();
    let targets = Tensor::from_slice(&ids[1..], l - 1, &Device::Cpu).unwrap();
    let picked = logp.gather(&targets.unsqueeze(1).unwrap(), 1).unwrap();
    let loss = picked.mean_all().unwrap().neg().unwrap();
    let grads = loss.backward().unwrap();
    let data = varmap.data().lock().unwrap();
    let mut names: Vec<(&String, &Var)> = data.iter().collect();
    names.sort_by(|a, b| a.0.cmp(b.0));
    assert!(names.len() > 50, "only {} parameters", names.len());
    let mut missing = Vec::new();
    for (name, var) in names {
        let norm = grads.get(var.as_tensor()).map(abs_sum).unwrap_or(0.0);
        if norm.is_nan() || norm <= 0.0 {
            missing.push(name.clone());
        }
    }
    assert!(missing.is_empty(), "no gradient for {missing:?}");
}

#[test]
fn missing_pieces_are_named() {
    let case = tiny();
    let tmp = tempfile::tempdir().unwrap();
    let err = Checkpoint::load(tmp.path(), &CheckpointLoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("config.json"), "{err}");
    std::fs::copy(
        case.model_dir().join("config.json"),
        tmp.path().join("config.json"),
    )
    .unwrap();
    std::fs::copy(
        case.model_dir().join("processor_config.json"),
        tmp.path().join("processor_config.json"),
    )
    .unwrap();
    std::fs::copy(
        case.model_dir().join("tokenizer.json"),
        tmp.path().join("tokenizer.json"),
    )
    .unwrap();
    let err = Checkpoint::load(tmp.path(), &CheckpointLoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("model.safetensors"), "{err}");
    std::fs::write(tmp.path().join("config.json"), "{\"text_config\": 3}").unwrap();
    let err = Checkpoint::load(tmp.path(), &CheckpointLoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("config.json") && err.contains("line 1"),
        "{err}"
    );
}

#[test]
fn image_token_count_mismatch_is_an_error() {
    let case = tiny();
    let ckpt = load(&case);
    let (pv, g) = golden_pixels(&case, &ckpt);
    let vis = ckpt.model.encode_images(&pv, &[g]).unwrap();
    let mut ids = chat_ids(&case);
    let image_id = ckpt.model.config().image_token_id;
    let first = ids.iter().position(|&t| t == image_id).unwrap();
    ids.remove(first);
    let batch = vec![ids];
    let err = ckpt
        .model
        .forward(
            &ForwardInput {
                input_ids: &batch,
                vision: Some(&vis),
                ..Default::default()
            },
            None,
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("do not match"), "{err}");
}

#[test]
fn batched_prefill_of_two_samples_matches_single_sample_logits() {
    let case = tiny();
    let ckpt = load(&case);
    let (pv, g) = golden_pixels(&case, &ckpt);
    let ids = chat_ids(&case);
    // Two images packed in one vision call; their tokens are scattered in (b, pos) order.
    let pv2 = Tensor::cat(&[&pv, &pv], 0).unwrap();
    let vis = ckpt.model.encode_images(&pv2, &[g, g]).unwrap();
    let p = ckpt.model.rope_index(&ids, &[g]).unwrap();
    let pos = [p.clone(), p];
    let batch = vec![ids.clone(), ids];
    let out = ckpt
        .model
        .forward(
            &ForwardInput {
                input_ids: &batch,
                vision: Some(&vis),
                positions: Some(&pos),
                ..Default::default()
            },
            None,
        )
        .unwrap();
    let logits = ckpt.model.logits(&out.hidden).unwrap();
    let want = case.tensor("prefill.logits");
    for b in 0..2 {
        let d = max_abs_diff(&logits.get(b).unwrap(), want);
        assert!(d < 1e-4, "sample {b}: logits differ by {d}");
    }
}

#[test]
fn extra_head_rows_score_like_the_matching_vocabulary_rows() {
    let case = tiny();
    let ckpt = load(&case);
    let (hidden, logits) = prefill(&ckpt, &case);
    // Extra rows = embedding rows 5 and 9 → extra logits equal vocabulary columns 5 and 9.
    let rows = ckpt
        .model
        .embed_table()
        .index_select(&Tensor::new(&[5u32, 9], &Device::Cpu).unwrap(), 0)
        .unwrap();
    let ext = ckpt.model.logits_with_extra(&hidden, &rows).unwrap();
    let v = logits.dim(1).unwrap();
    assert_eq!(ext.dim(1).unwrap(), v + 2);
    assert!(max_abs_diff(&ext.narrow(1, 0, v).unwrap(), &logits) < 1e-6);
    let want = logits
        .index_select(&Tensor::new(&[5u32, 9], &Device::Cpu).unwrap(), 1)
        .unwrap();
    assert!(max_abs_diff(&ext.narrow(1, v, 2).unwrap(), &want) < 1e-5);
}
