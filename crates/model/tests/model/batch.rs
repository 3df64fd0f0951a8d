//! Padded batches and batched decoding on the tiny Qwen3-VL checkpoint: a right-padded batch
//! of prompts with their own images gives each row the states (and, summed, the gradients) of
//! its own forward; batched greedy decoding equals one-at-a-time decoding; group sampling (one
//! prefill, G rows) reproduces sequential sampling with the same per-row seeds; and
//! teacher-forced log-probabilities of given completions equal one-row scoring, the sampler's
//! own log-probabilities and their gradients.

use crate::common;
use crate::compare;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use common::tiny;
use compare::{abs_sum, max_abs, max_abs_diff};
use focusdrive_model::padt::{
    completion_logprobs, generate_mixed, generate_mixed_batch, lm_loss, FocusInput, FocusModel,
    FocusPrompt, LmTargets, LogprobOptions, MixedGeneration, PadtConfig,
};
use focusdrive_model::qwen3vl::{
    checkpoint, generate, generate_batch, row_seed, Checkpoint, CheckpointLoadOptions,
    ForwardInput, GridThw, Prompt, Prompts, Qwen3Vl, SamplingOptions,
};
use std::collections::HashMap;

const DEV: &Device = &Device::Cpu;

/// The tiny golden checkpoint, weights held as constants (inference).
fn checkpoint() -> Checkpoint {
    Checkpoint::load(&tiny().model_dir(), &CheckpointLoadOptions::default())
        .expect("checkpoint loads")
}

/// A fixture image through the processor: pixel rows and grid.
fn image(ckpt: &Checkpoint, file: &str) -> (Tensor, GridThw) {
    let img = image::open(tiny().dir.join("images").join(file))
        .unwrap()
        .to_rgb8();
    let processed = ckpt.processor.process(&img).unwrap();
    let pixels = ckpt.processor.pixel_values(&processed.levels, DEV).unwrap();
    (pixels, processed.grid)
}

/// A chat prompt for `text` about an image of grid `grid`.
fn chat(ckpt: &Checkpoint, text: &str, grid: GridThw) -> Vec<u32> {
    ckpt.tokenizer
        .chat_ids(text, grid.merged_tokens(2))
        .unwrap()
}

/// Three scenes of different lengths and images (prompt ids, pixels, grid).
fn scenes(ckpt: &Checkpoint) -> Vec<(Vec<u32>, Tensor, GridThw)> {
    [
        ("main.png", "Describe the scene."),
        (
            "small.png",
            "Is the road ahead clear of pedestrians and cyclists?",
        ),
        ("wide.png", "Where should the car go?"),
    ]
    .into_iter()
    .map(|(file, text)| {
        let (pv, grid) = image(ckpt, file);
        (chat(ckpt, text, grid), pv, grid)
    })
    .collect()
}

/// Hidden states `(L_b, D)` of each sequence through one padded forward, and one by one.
fn padded_and_single(
    model: &Qwen3Vl,
    rows: &[(Vec<u32>, Tensor, GridThw)],
) -> (Vec<Tensor>, Vec<Tensor>) {
    let run = |rows: &[&(Vec<u32>, Tensor, GridThw)]| {
        let pixels: Vec<&Tensor> = rows.iter().map(|r| &r.1).collect();
        let grids: Vec<GridThw> = rows.iter().map(|r| r.2).collect();
        let vision = model
            .encode_images(&Tensor::cat(&pixels, 0).unwrap(), &grids)
            .unwrap();
        let ids: Vec<Vec<u32>> = rows.iter().map(|r| r.0.clone()).collect();
        let positions: Vec<_> = rows
            .iter()
            .map(|r| model.rope_index(&r.0, &[r.2]).unwrap())
            .collect();
        let out = model
            .forward(
                &ForwardInput {
                    input_ids: &ids,
                    vision: Some(&vision),
                    positions: Some(&positions),
                    ..Default::default()
                },
                None,
            )
            .unwrap();
        (0..rows.len())
            .map(|b| {
                out.hidden
                    .get(b)
                    .unwrap()
                    .narrow(0, 0, ids[b].len())
                    .unwrap()
            })
            .collect::<Vec<_>>()
    };
    let all: Vec<&_> = rows.iter().collect();
    let single = rows.iter().map(|r| run(&[r]).remove(0)).collect();
    (run(&all), single)
}

#[test]
fn a_padded_batch_gives_every_row_its_own_states_and_logits() {
    let ckpt = checkpoint();
    let s = scenes(&ckpt);
    // Longest first, shortest first: the padding sits at the end of different rows.
    let mut orders = vec![s.clone()];
    let mut reversed = s.clone();
    reversed.reverse();
    orders.push(reversed);
    let lens: Vec<usize> = s.iter().map(|r| r.0.len()).collect();
    assert!(lens[0] != lens[1] && lens[1] != lens[2], "lengths {lens:?}");
    for rows in orders {
        let (batched, single) = padded_and_single(&ckpt.model, &rows);
        for (b, (got, want)) in batched.iter().zip(&single).enumerate() {
            let dh = max_abs_diff(got, want);
            let dl = max_abs_diff(
                &ckpt.model.logits(got).unwrap(),
                &ckpt.model.logits(want).unwrap(),
            );
            eprintln!(
                "row {b} ({} tokens): hidden max |Δ| {dh:e}, logits {dl:e}",
                rows[b].0.len()
            );
            assert!(dh < 1e-5 && dl < 1e-5, "row {b}: hidden {dh}, logits {dl}");
        }
    }
}

#[test]
fn batched_greedy_decoding_equals_one_scene_at_a_time() {
    let ckpt = checkpoint();
    let s = scenes(&ckpt);
    let params = SamplingOptions::greedy(12, ckpt.tokenizer.default_stop_ids());
    let prompts: Vec<Prompt> = s
        .iter()
        .map(|(ids, pv, g)| Prompt {
            ids,
            image: Some((pv, std::slice::from_ref(g))),
        })
        .collect();
    let batch = generate_batch(&ckpt.model, &Prompts::PerRow(&prompts), &params, &[]).unwrap();
    for (b, ((ids, pv, g), got)) in s.iter().zip(&batch).enumerate() {
        let want = generate(&ckpt.model, ids, Some((pv, &[*g])), &params, false, |_| {
            Ok(())
        })
        .unwrap();
        let (gi, wi): (Vec<u32>, Vec<u32>) = (
            got.tokens.iter().map(|t| t.id).collect(),
            want.tokens.iter().map(|t| t.id).collect(),
        );
        assert_eq!(gi, wi, "scene {b}");
        assert_eq!(got.prompt_tokens, ids.len());
        for (t, (a, w)) in got.tokens.iter().zip(&want.tokens).enumerate() {
            assert!(
                (a.logprob - w.logprob).abs() < 1e-4,
                "scene {b} token {t}: {} vs {}",
                a.logprob,
                w.logprob
            );
        }
    }
}

/// Stop ids that a sampled row of the tiny model hits now and then (every 9th id), so that
/// rows finish at different steps.
fn frequent_stops() -> Vec<u32> {
    (0..448).step_by(9).collect()
}

fn sampled(top_k: Option<usize>, top_p: f64) -> SamplingOptions {
    SamplingOptions {
        temperature: 1.1,
        top_p,
        top_k,
        seed: 0,
        max_new_tokens: 14,
        stop_tokens: frequent_stops(),
    }
}

#[test]
fn group_sampling_reproduces_sequential_sampling_row_by_row() {
    let ckpt = checkpoint();
    let (ids, pv, g) = scenes(&ckpt).remove(0);
    let rows = 6;
    let seeds: Vec<u64> = (0..rows).map(|r| row_seed(11, 3, 42, r as u64)).collect();
    // The paper's setting (no truncation: the unsorted inverse CDF) and a truncated one.
    for params in [sampled(None, 1.0), sampled(Some(40), 0.9)] {
        let prompt = Prompt {
            ids: &ids,
            image: Some((&pv, std::slice::from_ref(&g))),
        };
        let group = generate_batch(
            &ckpt.model,
            &Prompts::Shared { prompt, rows },
            &params,
            &seeds,
        )
        .unwrap();
        let mut lens = Vec::new();
        for (r, got) in group.iter().enumerate() {
            let one = SamplingOptions {
                seed: seeds[r],
                ..params.clone()
            };
            let want = generate(
                &ckpt.model,
                &ids,
                Some((&pv, &[g])),
                &one,
                false,
                |_| Ok(()),
            )
            .unwrap();
            let gi: Vec<u32> = got.tokens.iter().map(|t| t.id).collect();
            let wi: Vec<u32> = want.tokens.iter().map(|t| t.id).collect();
            assert_eq!(gi, wi, "{params:?}: row {r}");
            for (a, w) in got.tokens.iter().zip(&want.tokens) {
                assert!(
                    (a.logprob - w.logprob).abs() < 1e-4,
                    "row {r}: {} vs {}",
                    a.logprob,
                    w.logprob
                );
            }
            lens.push(gi.len());
        }
        // The case is only a test if rows stopped at different steps and drew differently.
        eprintln!("{params:?}: row lengths {lens:?}");
        assert!(
            lens.iter().any(|&n| n < 14) && lens.iter().any(|&n| n != lens[0]),
            "{lens:?}"
        );
    }
}

#[test]
fn sampling_without_a_seed_per_row_is_an_error() {
    let ckpt = checkpoint();
    let (ids, pv, g) = scenes(&ckpt).remove(0);
    let prompt = Prompt {
        ids: &ids,
        image: Some((&pv, std::slice::from_ref(&g))),
    };
    let err = generate_batch(
        &ckpt.model,
        &Prompts::Shared { prompt, rows: 4 },
        &sampled(None, 1.0),
        &[1, 2],
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("2 seeds for 4 rows"), "{err}");
}

// ---------------------------------------------------------------------------------------
// The FocusDrive model (PaDT references): trainable, with a deterministic projector.

/// The tiny checkpoint as a trainable FocusModel whose projector is set by hand:
/// `P = s·w ⊙ LN(e)` (zero low-rank part), w varied per channel, so that references compete
/// with text tokens.
fn focus_model(scale: f32) -> (FocusModel, VarMap) {
    let dir = tiny().model_dir();
    let cfg = checkpoint::load_config(&dir).unwrap();
    let mut varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, DEV);
    let vlm = Qwen3Vl::new(&cfg, vb.clone()).unwrap();
    varmap.load(dir.join("model.safetensors")).unwrap();
    let model = FocusModel::new(vlm, &PadtConfig::default(), vb).unwrap();
    let d = 64;
    let w: Vec<f32> = (0..d)
        .map(|i| scale * (1.0 + 0.5 * (i as f32 * 0.9).cos()))
        .collect();
    let b: Vec<f32> = (0..d).map(|i| 0.05 * (i as f32 * 1.7).sin()).collect();
    // The low-rank part small but non-zero, so that its weights get gradients too.
    let down: Vec<f32> = (0..64 * d)
        .map(|i| 0.01 * (i as f32 * 0.37).sin())
        .collect();
    let up: Vec<f32> = (0..d * 64)
        .map(|i| 0.01 * (i as f32 * 0.53).cos())
        .collect();
    for (name, value) in [
        ("vis_norm.weight", Tensor::from_vec(w, d, DEV).unwrap()),
        ("vis_norm.bias", Tensor::from_vec(b, d, DEV).unwrap()),
        (
            "vis_proj.0.weight",
            Tensor::from_vec(down, (64, d), DEV).unwrap(),
        ),
        (
            "vis_proj.1.weight",
            Tensor::from_vec(up, (d, 64), DEV).unwrap(),
        ),
    ] {
        varmap.set_one(name, value).unwrap();
    }
    (model, varmap)
}

fn focus_prompts(s: &[(Vec<u32>, Tensor, GridThw)]) -> Vec<FocusPrompt<'_>> {
    s.iter()
        .map(|(ids, pv, grid)| FocusPrompt {
            ids,
            pixel_values: pv,
            grid: *grid,
        })
        .collect()
}

fn ids_of(g: &MixedGeneration) -> Vec<u32> {
    g.tokens.iter().map(|t| t.id).collect()
}

const V: u32 = 448;

#[test]
fn batched_mixed_greedy_decoding_equals_one_scene_at_a_time() {
    let ckpt = checkpoint();
    let s = scenes(&ckpt);
    let (model, _vars) = focus_model(0.35);
    let prompts = focus_prompts(&s);
    let params = SamplingOptions::greedy(10, vec![]);
    let batch = generate_mixed_batch(&model, &Prompts::PerRow(&prompts), &params, &[]).unwrap();
    let mut references = 0;
    for (b, (p, got)) in prompts.iter().zip(&batch).enumerate() {
        let want =
            generate_mixed(&model, p.ids, p.pixel_values, p.grid, &params, |_| Ok(())).unwrap();
        assert_eq!(ids_of(got), ids_of(&want), "scene {b}");
        assert!(
            max_abs_diff(&got.hidden, &want.hidden) < 1e-4,
            "scene {b}: hidden"
        );
        assert!(
            max_abs_diff(&got.prototypes, &want.prototypes) < 1e-5,
            "scene {b}: prototypes"
        );
        references += ids_of(got).iter().filter(|&&t| t >= V).count();
    }
    // References were generated and fed back as prototypes (else the case tests little).
    assert!(
        references > 0,
        "no reference generated: {:?}",
        batch.iter().map(ids_of).collect::<Vec<_>>()
    );
    eprintln!("{:?}", batch.iter().map(ids_of).collect::<Vec<_>>());
}

#[test]
fn mixed_group_sampling_reproduces_sequential_sampling_row_by_row() {
    let ckpt = checkpoint();
    let (ids, pv, grid) = scenes(&ckpt).remove(0);
    let (model, _vars) = focus_model(0.35);
    let rows = 5;
    let seeds: Vec<u64> = (0..rows).map(|r| row_seed(5, 0, 7, r as u64)).collect();
    let params = sampled(None, 1.0);
    let prompt = FocusPrompt {
        ids: &ids,
        pixel_values: &pv,
        grid,
    };
    let group =
        generate_mixed_batch(&model, &Prompts::Shared { prompt, rows }, &params, &seeds).unwrap();
    let mut lens = Vec::new();
    let mut references = 0;
    for (r, got) in group.iter().enumerate() {
        let one = SamplingOptions {
            seed: seeds[r],
            ..params.clone()
        };
        let want = generate_mixed(&model, &ids, &pv, grid, &one, |_| Ok(())).unwrap();
        assert_eq!(ids_of(got), ids_of(&want), "row {r}");
        lens.push(got.tokens.len());
        references += ids_of(got).iter().filter(|&&t| t >= V).count();
    }
    eprintln!("row lengths {lens:?}, {references} references");
    assert!(
        references > 0 && lens.iter().any(|&n| n != lens[0]),
        "{lens:?}"
    );
}

/// Σ over parameters of their gradients of `loss`, by name.
fn gradients(varmap: &VarMap, loss: &Tensor) -> HashMap<String, Tensor> {
    let grads = loss.backward().unwrap();
    let data = varmap.data().lock().unwrap();
    data.iter()
        .filter_map(|(name, var): (&String, &Var)| {
            grads
                .get(var.as_tensor())
                .map(|g| (name.clone(), g.clone()))
        })
        .collect()
}

/// Compares two gradient sets name by name, relative to each gradient's scale. A parameter
/// the loss cannot reach (the last deepstack merger feeds only image rows after the last
/// layer, and the loss reads completion rows) must have a zero gradient on both sides.
fn assert_same_gradients(
    got: &HashMap<String, Tensor>,
    want: &HashMap<String, Tensor>,
    what: &str,
) {
    assert_eq!(got.len(), want.len(), "{what}: parameters with a gradient");
    let mut worst = (0f32, String::new());
    let mut unreached = Vec::new();
    for (name, w) in want {
        let g = &got[name];
        let scale = max_abs(w);
        assert!(
            abs_sum(g).is_finite(),
            "{what}: {name}'s gradient is not finite"
        );
        if scale == 0.0 {
            assert_eq!(
                max_abs(g),
                0.0,
                "{what}: {name} has a gradient on one side only"
            );
            unreached.push(name.clone());
            continue;
        }
        let rel = max_abs_diff(g, w) / scale;
        if rel > worst.0 {
            worst = (rel, name.clone());
        }
    }
    unreached.sort();
    eprintln!(
        "{what}: worst relative gradient difference {:e} ({}); zero on both sides: {unreached:?}",
        worst.0, worst.1
    );
    assert!(
        unreached
            .iter()
            .all(|n| n.contains("deepstack_merger_list.")),
        "{what}: {unreached:?}"
    );
    assert!(worst.0 < 1e-4, "{what}: {} differs by {}", worst.1, worst.0);
}

#[test]
fn a_padded_micro_batch_has_the_summed_loss_and_gradients_of_its_samples() {
    let ckpt = checkpoint();
    let s = scenes(&ckpt);
    let (model, varmap) = focus_model(0.35);
    // Two examples of different lengths, each with its own image and a completion holding a
    // reference to its own image.
    let examples: Vec<(Vec<u32>, usize, &Tensor, GridThw)> = s[..2]
        .iter()
        .enumerate()
        .map(|(i, (ids, pv, g))| {
            let completion = [vec![20 + i as u32, 31, V + 1 + i as u32, 57], vec![402]].concat();
            ([ids.clone(), completion].concat(), ids.len(), pv, *g)
        })
        .collect();
    let loss_of = |ex: &[&(Vec<u32>, usize, &Tensor, GridThw)]| {
        let pixels: Vec<&Tensor> = ex.iter().map(|e| e.2).collect();
        let grids: Vec<GridThw> = ex.iter().map(|e| e.3).collect();
        let vision = model
            .vlm()
            .encode_images(&Tensor::cat(&pixels, 0).unwrap(), &grids)
            .unwrap();
        let mut start = 0;
        let images: Vec<_> = grids
            .iter()
            .map(|g| {
                start += g.merged_tokens(2);
                start - g.merged_tokens(2)..start
            })
            .collect();
        let ids: Vec<Vec<u32>> = ex.iter().map(|e| e.0.clone()).collect();
        let positions: Vec<_> = ex
            .iter()
            .map(|e| model.vlm().rope_index(&e.0, &[e.3]).unwrap())
            .collect();
        let out = model
            .forward(
                &FocusInput {
                    input_ids: &ids,
                    vision: Some(&vision),
                    images: &images,
                    positions: Some(&positions),
                    ..Default::default()
                },
                None,
            )
            .unwrap();
        let targets: Vec<LmTargets> = ex
            .iter()
            .map(|e| LmTargets::completion(e.1, &e.0[e.1..]).unwrap())
            .collect();
        // lm_loss averages over the batch: × B is the sum of the samples' losses.
        (lm_loss(&model, &out, &targets).unwrap() * ex.len() as f64).unwrap()
    };
    let all: Vec<&_> = examples.iter().collect();
    let batched = loss_of(&all);
    let singles: Vec<Tensor> = examples.iter().map(|e| loss_of(&[e])).collect();
    let sum = singles
        .iter()
        .skip(1)
        .fold(singles[0].clone(), |a, l| (a + l).unwrap());
    let (lb, ls) = (
        batched.to_scalar::<f32>().unwrap(),
        sum.to_scalar::<f32>().unwrap(),
    );
    assert!((lb - ls).abs() < 1e-5 * ls.abs(), "loss {lb} vs {ls}");
    assert_same_gradients(
        &gradients(&varmap, &batched),
        &gradients(&varmap, &sum),
        "padded micro-batch",
    );
}

#[test]
fn teacher_forced_logprobs_of_a_group_equal_the_sampler_and_one_row_scoring() {
    let ckpt = checkpoint();
    let (ids, pv, grid) = scenes(&ckpt).remove(0);
    let (model, varmap) = focus_model(0.35);
    let rows = 4;
    let seeds: Vec<u64> = (0..rows).map(|r| row_seed(2, 1, 0, r as u64)).collect();
    let prompt = FocusPrompt {
        ids: &ids,
        pixel_values: &pv,
        grid,
    };
    let shared = Prompts::Shared { prompt, rows };
    let group = generate_mixed_batch(&model, &shared, &sampled(None, 1.0), &seeds).unwrap();
    let completions: Vec<Vec<u32>> = group.iter().map(ids_of).collect();
    let opts = LogprobOptions::default();
    let got = completion_logprobs(&model, &shared, &completions, &opts).unwrap();
    let width = completions.iter().map(Vec::len).max().unwrap();
    assert_eq!(got.logprobs.dims(), &[rows, width]);
    let lp = got.logprobs.to_vec2::<f32>().unwrap();
    let mask = got.mask.to_vec2::<f32>().unwrap();
    // 1. The sampler's log-probabilities (decoding step by step through the cache).
    for (r, g) in group.iter().enumerate() {
        for (t, tok) in g.tokens.iter().enumerate() {
            assert!(
                (lp[r][t] - tok.logprob).abs() < 1e-4,
                "row {r} token {t}: {} vs {}",
                lp[r][t],
                tok.logprob
            );
        }
        assert!(lp[r][g.tokens.len()..].iter().all(|&v| v == 0.0));
        assert_eq!(mask[r].iter().sum::<f32>() as usize, g.tokens.len());
    }
    // 2. Each row scored alone (a per-row prompt: one plain forward of prompt ++ completion),
    //    values and gradients.
    let mut singles = Vec::new();
    for (r, c) in completions.iter().enumerate() {
        let one = completion_logprobs(
            &model,
            &Prompts::PerRow(&[prompt]),
            std::slice::from_ref(c),
            &opts,
        )
        .unwrap();
        let d = max_abs_diff(
            &one.logprobs.get(0).unwrap(),
            &got.logprobs.get(r).unwrap().narrow(0, 0, c.len()).unwrap(),
        );
        assert!(d < 1e-5, "row {r}: {d}");
        singles.push(one.logprobs.sum_all().unwrap());
    }
    let sum = singles
        .iter()
        .skip(1)
        .fold(singles[0].clone(), |a, l| (a + l).unwrap());
    let batched = (&got.logprobs * &got.mask).unwrap().sum_all().unwrap();
    assert_same_gradients(
        &gradients(&varmap, &batched),
        &gradients(&varmap, &sum),
        "shared-prompt log-probabilities",
    );
    // 3. The frozen reference's form keeps no graph and gives the same values.
    let frozen = completion_logprobs(
        &model,
        &shared,
        &completions,
        &LogprobOptions {
            with_grad: false,
            ..opts.clone()
        },
    )
    .unwrap();
    assert!(!frozen.logprobs.track_op(), "a graph was kept");
    assert!(max_abs_diff(&frozen.logprobs, &got.logprobs) < 1e-6);
}

#[test]
fn per_row_logprobs_follow_the_temperature_and_check_their_targets() {
    let ckpt = checkpoint();
    let s = scenes(&ckpt);
    let (model, _vars) = focus_model(0.35);
    let prompts = focus_prompts(&s[..2]);
    let completions = vec![vec![12, V + 2, 40, 402], vec![V, 7]];
    let opts = LogprobOptions {
        temperature: 2.0,
        with_grad: false,
    };
    let got = completion_logprobs(&model, &Prompts::PerRow(&prompts), &completions, &opts).unwrap();
    assert_eq!(got.lengths, vec![4, 2]);
    // By hand: one forward of prompt ++ completion, the extended head at T = 2.
    for (b, (p, c)) in prompts.iter().zip(&completions).enumerate() {
        let seq = [p.ids, c.as_slice()].concat();
        let vision = model
            .vlm()
            .encode_images(p.pixel_values, &[p.grid])
            .unwrap();
        let image = 0..vision.embeds.dim(0).unwrap();
        let out = model
            .forward(
                &FocusInput {
                    input_ids: std::slice::from_ref(&seq),
                    vision: Some(&vision),
                    images: std::slice::from_ref(&image),
                    positions: Some(&[model.vlm().rope_index(&seq, &[p.grid]).unwrap()]),
                    ..Default::default()
                },
                None,
            )
            .unwrap();
        let logits = model
            .extended_logits(&out.hidden, &out.prototypes)
            .unwrap()
            .get(0)
            .unwrap();
        let logits = (logits.narrow(0, p.ids.len() - 1, c.len()).unwrap() / 2.0).unwrap();
        let logp = focusdrive_model::qwen3vl::generate::log_softmax(&logits).unwrap();
        let idx = Tensor::from_slice(c, (c.len(), 1), DEV).unwrap();
        let want = logp.gather(&idx, 1).unwrap().squeeze(1).unwrap();
        let d = max_abs_diff(
            &got.logprobs.get(b).unwrap().narrow(0, 0, c.len()).unwrap(),
            &want,
        );
        assert!(d < 1e-5, "row {b}: {d}");
    }
    // A reference beyond the row's own image is named before any work.
    let cells = prompts[1].grid.merged_tokens(2) as u32;
    let bad = vec![vec![1], vec![3, V + cells]];
    let err = completion_logprobs(&model, &Prompts::PerRow(&prompts), &bad, &opts)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("completion 1, token 1") && err.contains(&format!("{}", V + cells)),
        "{err}"
    );
}
