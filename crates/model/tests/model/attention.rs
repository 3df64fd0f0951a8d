//! The memory-bounded attention (`qwen3vl::attention`) against the full path: forward values and
//! the gradients w.r.t. q, k and v for causal + padding masks, GQA, cached prefixes, blocks that
//! do not divide the query rows and unmasked (vision) attention; then the tiny model's vision
//! tower and decoder with the bounded path forced, against the full path: the same outputs and
//! the same parameter gradients.

use crate::common;
use crate::compare;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use common::tiny;
use compare::{max_abs_diff, rel_err};
use focusdrive_model::qwen3vl::attention::{attend, attend_full, KeyMask};
use focusdrive_model::qwen3vl::{
    checkpoint, AttentionOptions, Checkpoint, CheckpointLoadOptions, ForwardInput, KvCache, Qwen3Vl,
};
use std::collections::HashMap;

/// A deterministic pseudo-random tensor of `shape` (values in ±1, varied by `seed`).
fn filled(shape: &[usize], seed: f32, dev: &Device) -> Tensor {
    let n: usize = shape.iter().product();
    let data: Vec<f32> = (0..n)
        .map(|i| ((i as f32 * 0.618 + seed) * 12.9898).sin())
        .collect();
    Tensor::from_vec(data, shape, dev).unwrap()
}

/// Bounded vs full attention on one case: q `(…, rows, d)`, k and v `(…, keys, d)`. Asserts
/// forward and gradient agreement and returns the largest gradient error.
fn compare_paths(name: &str, q_shape: &[usize], keys: usize, mask: &KeyMask, block: usize) -> f32 {
    let dev = &common::device();
    let rank = q_shape.len();
    let mut kv_shape = q_shape.to_vec();
    kv_shape[rank - 2] = keys;
    // Scores of a few units, so that the softmax is far from uniform.
    let q = Var::from_tensor(&(filled(q_shape, 0.1, dev) * 2.0).unwrap()).unwrap();
    let k = Var::from_tensor(&(filled(&kv_shape, 0.2, dev) * 2.0).unwrap()).unwrap();
    let v = Var::from_tensor(&filled(&kv_shape, 0.3, dev)).unwrap();
    let scale = (q_shape[rank - 1] as f64).powf(-0.5);
    let additive = mask.additive(keys, DType::F32, dev).unwrap();
    let full = attend_full(
        q.as_tensor(),
        k.as_tensor(),
        v.as_tensor(),
        scale,
        additive.as_ref(),
    )
    .unwrap();
    let bounded = attend(
        q.as_tensor(),
        k.as_tensor(),
        v.as_tensor(),
        scale,
        mask,
        block,
    )
    .unwrap();
    let df = max_abs_diff(&bounded, &full);
    let w = filled(full.dims(), 0.4, dev);
    let grads = |o: &Tensor| (o * &w).unwrap().sum_all().unwrap().backward().unwrap();
    let (gf, gb) = (grads(&full), grads(&bounded));
    let mut worst = 0f32;
    for (arg, t) in [("q", &q), ("k", &k), ("v", &v)] {
        let (a, b) = (gb.get(t).unwrap(), gf.get(t).unwrap());
        let e = rel_err(a, b);
        eprintln!("{name}: d{arg} relative error {e:e}");
        assert!(e < common::tolerance(1e-5), "{name}: d{arg} off by {e}");
        worst = worst.max(e);
    }
    eprintln!("{name}: forward max |Δ| {df:e}");
    assert!(df < common::tolerance(1e-5), "{name}: forward off by {df}");
    worst
}

#[test]
fn causal_padding_rows_of_different_lengths_with_gqa() {
    // B 2, K 2, R 2, L 7: 14 query rows in blocks of 3 (the last one of 2).
    let mask = KeyMask::Causal {
        past: vec![0, 0],
        new: vec![7, 4],
        width: 7,
    };
    compare_paths("padded", &[2, 2, 14, 8], 7, &mask, 3);
}

#[test]
fn one_query_head_per_key_head_in_one_block_and_in_single_rows() {
    let mask = KeyMask::Causal {
        past: vec![0],
        new: vec![6],
        width: 6,
    };
    compare_paths("R 1, one block", &[1, 3, 6, 16], 6, &mask, 6);
    compare_paths("R 1, single rows", &[1, 3, 6, 16], 6, &mask, 1);
}

#[test]
fn cached_prefixes_alike_and_per_row() {
    // Equal pasts, full blocks: one mask row serves both rows; R 3, 15 rows in blocks of 4.
    let alike = KeyMask::Causal {
        past: vec![2, 2],
        new: vec![5, 5],
        width: 5,
    };
    compare_paths("cached, alike", &[2, 1, 15, 8], 7, &alike, 4);
    // Different pasts (a padded batch after a padded prefill): S = max(past + new) = 7.
    let per_row = KeyMask::Causal {
        past: vec![3, 5],
        new: vec![4, 2],
        width: 4,
    };
    compare_paths("cached, per row", &[2, 2, 8, 8], 7, &per_row, 5);
}

#[test]
fn a_row_with_nothing_to_see_stays_finite_and_agrees() {
    // Row 1 has no keys at all: every score is at f32::MIN and its softmax is uniform.
    let mask = KeyMask::Causal {
        past: vec![0, 0],
        new: vec![3, 0],
        width: 3,
    };
    compare_paths("empty row", &[2, 2, 6, 8], 3, &mask, 4);
}

#[test]
fn unmasked_vision_attention_on_a_strided_segment() {
    let dev = &common::device();
    compare_paths("vision", &[3, 11, 8], 11, &KeyMask::Full, 4);
    // A segment of the packed patches, as the vision tower narrows it: a strided view.
    let q = Var::from_tensor(&filled(&[2, 20, 8], 0.5, dev)).unwrap();
    let k = filled(&[2, 20, 8], 0.6, dev);
    let v = filled(&[2, 20, 8], 0.7, dev);
    let seg = |t: &Tensor| t.narrow(1, 5, 11).unwrap();
    let (qs, ks, vs) = (seg(q.as_tensor()), seg(&k), seg(&v));
    let full = attend_full(&qs, &ks, &vs, 0.35, None).unwrap();
    let bounded = attend(&qs, &ks, &vs, 0.35, &KeyMask::Full, 3).unwrap();
    assert!(max_abs_diff(&bounded, &full) < common::tolerance(1e-5));
    let grad = |o: &Tensor| {
        o.sqr()
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap()
            .get(q.as_tensor())
            .unwrap()
            .clone()
    };
    let e = rel_err(&grad(&bounded), &grad(&full));
    assert!(e < common::tolerance(1e-5), "segment dq off by {e}");
}

/// In bf16 (the GPU training setting) the bounded path agrees with the full one within bf16's
/// rounding (8 mantissa bits, ~0.4 % per operation; both paths softmax in f32), forward and
/// backward, and its gradients arrive in bf16 like the full path's.
#[test]
fn bf16_bounded_attention_agrees_with_the_full_path_within_bf16_rounding() {
    let dev = &common::device();
    let bf16 = |t: Tensor| Var::from_tensor(&t.to_dtype(DType::BF16).unwrap()).unwrap();
    let q = bf16((filled(&[2, 2, 14, 8], 0.1, dev) * 2.0).unwrap());
    let k = bf16((filled(&[2, 2, 9, 8], 0.2, dev) * 2.0).unwrap());
    let v = bf16(filled(&[2, 2, 9, 8], 0.3, dev));
    let mask = KeyMask::Causal {
        past: vec![2, 0],
        new: vec![7, 5],
        width: 7,
    };
    let additive = mask.additive(9, DType::BF16, dev).unwrap();
    let (qt, kt, vt) = (q.as_tensor(), k.as_tensor(), v.as_tensor());
    let full = attend_full(qt, kt, vt, 0.35, additive.as_ref()).unwrap();
    let bounded = attend(qt, kt, vt, 0.35, &mask, 3).unwrap();
    assert_eq!(bounded.dtype(), DType::BF16);
    let f32_of = |t: &Tensor| t.to_dtype(DType::F32).unwrap();
    let d = max_abs_diff(&f32_of(&bounded), &f32_of(&full));
    assert!(d < 0.02, "bf16 forward off by {d}");
    let w = filled(full.dims(), 0.4, dev).to_dtype(DType::BF16).unwrap();
    let grads = |o: &Tensor| (o * &w).unwrap().sum_all().unwrap().backward().unwrap();
    let (gf, gb) = (grads(&full), grads(&bounded));
    for (arg, t) in [("q", &q), ("k", &k), ("v", &v)] {
        let (a, b) = (gb.get(t).unwrap(), gf.get(t).unwrap());
        assert_eq!(a.dtype(), DType::BF16, "d{arg}");
        let e = rel_err(&f32_of(a), &f32_of(b));
        eprintln!("bf16: d{arg} relative error {e:e}");
        assert!(e < 0.03, "bf16 d{arg} off by {e}");
    }
}

#[test]
fn gradients_reach_only_the_tracked_inputs_and_constants_take_no_graph() {
    let dev = &common::device();
    let mask = KeyMask::Causal {
        past: vec![1],
        new: vec![4],
        width: 4,
    };
    let q = Var::from_tensor(&filled(&[1, 2, 8, 8], 0.8, dev)).unwrap();
    let k = filled(&[1, 2, 5, 8], 0.9, dev);
    let v = filled(&[1, 2, 5, 8], 1.0, dev);
    let additive = mask.additive(5, DType::F32, dev).unwrap();
    let full = attend_full(q.as_tensor(), &k, &v, 0.3, additive.as_ref()).unwrap();
    let bounded = attend(q.as_tensor(), &k, &v, 0.3, &mask, 3).unwrap();
    let gf = full.sum_all().unwrap().backward().unwrap();
    let gb = bounded.sum_all().unwrap().backward().unwrap();
    assert!(gb.get(&k).is_none() && gb.get(&v).is_none());
    let e = rel_err(
        gb.get(q.as_tensor()).unwrap(),
        gf.get(q.as_tensor()).unwrap(),
    );
    assert!(e < common::tolerance(1e-5), "dq off by {e}");
    // Constants: the blockwise result itself, with no op attached.
    let plain = attend(&q.as_tensor().detach(), &k, &v, 0.3, &mask, 3).unwrap();
    assert!(!plain.track_op());
    assert!(max_abs_diff(&plain, &full) < common::tolerance(1e-5));
}

#[test]
fn inconsistent_shapes_are_named() {
    let dev = &Device::Cpu;
    let q = filled(&[2, 2, 6, 8], 0.1, dev);
    let k = filled(&[2, 2, 5, 8], 0.2, dev);
    let causal = |past: Vec<usize>, new: Vec<usize>, width| KeyMask::Causal { past, new, width };
    let err = |q: &Tensor, k: &Tensor, mask: &KeyMask, block| {
        attend(q, k, k, 1.0, mask, block).unwrap_err().to_string()
    };
    let e = err(&q, &k, &causal(vec![0], vec![3], 3), 2);
    assert!(
        e.contains("1 past and 1 new lengths") && e.contains("[2, 2, 6, 8]"),
        "{e}"
    );
    let e = err(&q, &k, &causal(vec![0, 0], vec![3, 3], 4), 2);
    assert!(e.contains("6 query rows are not a multiple"), "{e}");
    let e = err(&q, &k, &causal(vec![3, 0], vec![3, 3], 3), 2);
    assert!(
        e.contains("row 0 has 3 past + 3 new") && e.contains("5 keys"),
        "{e}"
    );
    let none = filled(&[2, 2, 0, 8], 0.3, dev);
    let e = err(&none, &k, &KeyMask::Full, 2);
    assert!(e.contains("at least one query and one key"), "{e}");
    let e = err(&q, &k, &KeyMask::Full, 0);
    assert!(e.contains("at least one query row"), "{e}");
    let e = err(&q, &filled(&[2, 2, 5, 4], 0.2, dev), &KeyMask::Full, 2);
    assert!(e.contains("head width"), "{e}");
}

// ---------------------------------------------------------------------------------------
// The tiny model with the bounded path forced.

/// Every forward of more than one query takes the bounded path, in blocks of a few rows (4 of
/// the 46 query rows per key head of the padded batch, 11 of 18 and 7 of 8 in the cached test).
const FORCED: AttentionOptions = AttentionOptions {
    bounded_from: 0,
    block_scores: 100,
};

/// The tiny checkpoint as a trainable model (weights in a `VarMap`).
fn trainable() -> (Qwen3Vl, VarMap) {
    let dir = tiny().model_dir();
    let cfg = checkpoint::load_config(&dir).unwrap();
    let mut varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &common::device());
    let model = Qwen3Vl::new(&cfg, vb).unwrap();
    varmap.load(dir.join("model.safetensors")).unwrap();
    (model, varmap)
}

/// The gradients of `loss` by parameter name.
fn gradients(varmap: &VarMap, loss: &Tensor) -> HashMap<String, Tensor> {
    let grads = loss.backward().unwrap();
    let data = varmap.data().lock().unwrap();
    data.iter()
        .filter_map(|(name, var)| {
            grads
                .get(var.as_tensor())
                .map(|g| (name.clone(), g.clone()))
        })
        .collect()
}

/// Asserts that the bounded run's gradients equal the full run's (relative error) and that
/// some differ in the last bits — the bounded backward sums in another order, so an identical
/// set would mean that the forced path never ran. Returns how many gradients were compared.
fn same_gradients(
    bounded: &HashMap<String, Tensor>,
    full: &HashMap<String, Tensor>,
    prefix: &str,
) -> usize {
    let mut names: Vec<&String> = full.keys().filter(|n| n.starts_with(prefix)).collect();
    names.sort();
    let (mut moved, mut worst) = (0f32, 0f32);
    for name in &names {
        let (a, b) = (&bounded[*name], &full[*name]);
        let e = rel_err(a, b);
        assert!(e < common::tolerance(1e-5), "{name}: gradient off by {e}");
        moved = moved.max(max_abs_diff(a, b));
        worst = worst.max(e);
    }
    eprintln!(
        "{} gradients under `{prefix}`: largest |Δ| {moved:e}, relative {worst:e}",
        names.len()
    );
    assert!(
        moved > 0.0,
        "the bounded path left every gradient bit-identical"
    );
    names.len()
}

#[test]
fn the_vision_tower_with_bounded_attention_matches_the_full_path() {
    let (mut model, varmap) = trainable();
    let ckpt = Checkpoint::load(&tiny().model_dir(), &CheckpointLoadOptions::default()).unwrap();
    let img = image::open(tiny().dir.join("images/large.png"))
        .unwrap()
        .to_rgb8();
    let processed = ckpt.processor.process(&img).unwrap();
    let pixels = ckpt
        .processor
        .pixel_values(&processed.levels, &common::device())
        .unwrap();
    eprintln!(
        "grid {:?}: {} patches",
        processed.grid,
        processed.grid.patches()
    );
    let mut run = |opts: AttentionOptions| {
        model.set_attention(opts);
        let out = model.encode_images(&pixels, &[processed.grid]).unwrap();
        let mut loss = (&out.embeds * filled(out.embeds.dims(), 0.3, &common::device()))
            .unwrap()
            .sum_all()
            .unwrap();
        for (i, f) in out.deepstack.iter().enumerate() {
            let w = filled(f.dims(), 1.0 + i as f32, &common::device());
            loss = (loss + (f * w).unwrap().sum_all().unwrap()).unwrap();
        }
        (out, gradients(&varmap, &loss))
    };
    let (full, gf) = run(AttentionOptions::default());
    let (bounded, gb) = run(FORCED);
    let mut d = max_abs_diff(&bounded.embeds, &full.embeds);
    for (a, b) in bounded.deepstack.iter().zip(&full.deepstack) {
        d = d.max(max_abs_diff(a, b));
    }
    eprintln!("vision outputs max |Δ| {d:e}");
    assert!(d < common::tolerance(1e-5), "outputs off by {d}");
    assert!(same_gradients(&gb, &gf, "model.visual.") > 40);
}

#[test]
fn the_decoder_with_bounded_attention_matches_the_full_path_on_a_padded_batch() {
    let (mut model, varmap) = trainable();
    // Two rows of different lengths: causal + key padding.
    let ids: Vec<Vec<u32>> = vec![
        (0..23).map(|i| (i * 37 + 5) % 400).collect(),
        (0..14).map(|i| (i * 53 + 11) % 400).collect(),
    ];
    let mut run = |opts: AttentionOptions| {
        model.set_attention(opts);
        let hidden = model
            .forward(
                &ForwardInput {
                    input_ids: &ids,
                    ..Default::default()
                },
                None,
            )
            .unwrap()
            .hidden;
        // Real positions only: the padding rows are meaningless.
        let rows: Vec<Tensor> = ids
            .iter()
            .enumerate()
            .map(|(b, seq)| hidden.get(b).unwrap().narrow(0, 0, seq.len()).unwrap())
            .collect();
        let mut loss = Tensor::zeros((), DType::F32, &common::device()).unwrap();
        for (b, r) in rows.iter().enumerate() {
            let w = filled(r.dims(), 0.5 + b as f32, &common::device());
            loss = (loss + (r * w).unwrap().sum_all().unwrap()).unwrap();
        }
        (rows, gradients(&varmap, &loss))
    };
    let (full, gf) = run(AttentionOptions::default());
    let (bounded, gb) = run(FORCED);
    for (b, (a, f)) in bounded.iter().zip(&full).enumerate() {
        let d = max_abs_diff(a, f);
        eprintln!("row {b}: hidden max |Δ| {d:e}");
        assert!(d < common::tolerance(1e-5), "row {b}: hidden off by {d}");
    }
    assert!(same_gradients(&gb, &gf, "model.language_model.") > 30);
}

#[test]
fn a_cached_prefix_with_bounded_attention_matches_the_full_path() {
    let mut ckpt = Checkpoint::load(
        &tiny().model_dir(),
        &CheckpointLoadOptions {
            device: common::device(),
            ..CheckpointLoadOptions::default()
        },
    )
    .unwrap();
    // A padded prefill (rows of 9 and 5 tokens), then 4 and 2 more tokens per row.
    let prefill: Vec<Vec<u32>> = vec![(20..29).collect(), (40..45).collect()];
    let more: Vec<Vec<u32>> = vec![(60..64).collect(), (70..72).collect()];
    let mut run = |opts: AttentionOptions| {
        ckpt.model.set_attention(opts);
        let mut cache = ckpt.model.new_cache();
        let fwd = |ids: &[Vec<u32>], cache: &mut KvCache| {
            ckpt.model
                .forward(
                    &ForwardInput {
                        input_ids: ids,
                        ..Default::default()
                    },
                    Some(cache),
                )
                .unwrap()
                .hidden
        };
        fwd(&prefill, &mut cache);
        assert_eq!(cache.row_lens(), &[9, 5]);
        fwd(&more, &mut cache)
    };
    let full = run(AttentionOptions::default());
    let bounded = run(FORCED);
    for (b, seq) in more.iter().enumerate() {
        let real = |h: &Tensor| h.get(b).unwrap().narrow(0, 0, seq.len()).unwrap();
        let d = max_abs_diff(&real(&bounded), &real(&full));
        eprintln!("row {b}: hidden max |Δ| {d:e}");
        assert!(d < common::tolerance(1e-5), "row {b}: hidden off by {d}");
    }
}
