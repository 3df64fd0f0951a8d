//! GRPO on a tiny world: a short run raises the greedy PDMS of its scene and, over three seeds,
//! of held-out scenes; a step logs its samples' entropy, parse rate, parsed-row reward and focus
//! rate as measured independently; a resumed run is bit-exact (sampling streams, rewards, KL
//! included) after updating past the resume point; and steps whose groups are all skipped leave
//! the policy and the optimiser as they were.

use super::common::{every_group, grpo_policy, grpo_task, parsing_grpo, sft_world};
use super::world::Run;
use candle_core::{Device, Tensor};
use focusdrive_model::FocusDriveModel;
use focusdrive_train::dist::{Collective, Solo};
use focusdrive_train::plan::{
    evaluate_plans, DecodeSettings, GrpoReport, GrpoSettings, GrpoTask, ParseOutcome, PlanSet,
};
use focusdrive_train::{fit_distributed, Bookkeeping, FitSummary, RunConfig};
use std::path::Path;

fn grpo(
    r: &Run,
    sft_dir: &Path,
    out: &Path,
    steps: u64,
    settings: &GrpoSettings,
) -> FitSummary<GrpoReport> {
    grpo_on(r, sft_dir, out, steps, settings, &Solo)
}

/// [`grpo`] on one rank of a data parallel group.
fn grpo_on(
    r: &Run,
    sft_dir: &Path,
    out: &Path,
    steps: u64,
    settings: &GrpoSettings,
    comm: &dyn Collective,
) -> FitSummary<GrpoReport> {
    let set = PlanSet::read(&r.root, "navtrain").unwrap();
    let policy = grpo_policy(sft_dir);
    let task = grpo_task(&policy, sft_dir, settings.clone(), set, 2);
    let run = RunConfig {
        steps: Some(steps),
        seed: 7,
        ..GrpoTask::preset()
    };
    let book = Bookkeeping {
        save_every: 2,
        ..Bookkeeping::new(out)
    };
    fit_distributed(&policy, &task, &run, &book, comm, |_| {}).unwrap()
}

/// A group of G = 4 spread over 2 ranks (2 completions each, the paper's one-per-GPU
/// arrangement in small) takes the steps of one process sampling the whole group: every row
/// draws from its own stream, so the same completions and rewards (the group statistics equal
/// exactly, the parsed rows' mean reward too; the sampling entropy, gathered from the ranks'
/// rows, within rounding), and the ranks' loss parts and gradients sum to the group's (within float rounding:
/// the rows are decoded and scored in batches of 2 instead of 4). The planner and temperature of
/// [`grpo_raises_the_reward_of_its_scene`], so that completions parse and rewards vary.
#[test]
fn a_group_spread_over_two_ranks_takes_the_steps_of_one_process() {
    let (r, dir, sft_dir) = sft_world(120);
    let settings = every_group(4);
    let solo = grpo(&r, &sft_dir, &dir.join("solo"), 3, &settings);
    let ranks = crate::dist::on_ranks(2, crate::dist::TIMEOUT, |_, group| {
        grpo_on(&r, &sft_dir, &dir.join("dp"), 3, &settings, &group)
    });
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-12);
    let h = &solo.history;
    assert!(
        h.iter().any(|e| e.extra["reward_std"] > 0.0) && h.last().unwrap().extra["kl"] > 0.0,
        "the rewards should vary and the policy move off the reference: {h:?}"
    );
    for rank in &ranks {
        assert_eq!(rank.history.len(), solo.history.len());
        for (x, y) in rank.history.iter().zip(&solo.history) {
            for key in [
                "reward",
                "reward_std",
                "parse_rate",
                "focus_rate",
                "completion_tokens",
                "skipped",
            ] {
                assert_eq!(x.extra[key], y.extra[key], "step {}: {key}", x.step);
            }
            // Null (NaN) alike when no row of the group parsed.
            assert_eq!(
                x.extra["parsed_reward"].to_bits(),
                y.extra["parsed_reward"].to_bits(),
                "step {}: parsed_reward",
                x.step
            );
            assert!(
                rel(x.extra["entropy"], y.extra["entropy"]) < 1e-4,
                "step {}: entropy {} vs {}",
                x.step,
                x.extra["entropy"],
                y.extra["entropy"]
            );
            assert!(
                rel(x.loss, y.loss) < 1e-5,
                "step {}: loss {} vs {}",
                x.step,
                x.loss,
                y.loss
            );
            assert!(
                rel(x.extra["kl"], y.extra["kl"]) < 1e-4,
                "step {}: kl",
                x.step
            );
            assert!(
                rel(x.grad_norm, y.grad_norm) < 1e-5,
                "step {}: grad norm",
                x.step
            );
        }
    }
    let load = |p: &Path| {
        candle_core::safetensors::load(p.join("model/model.safetensors"), &Device::Cpu).unwrap()
    };
    let (a, b) = (load(&dir.join("solo")), load(&dir.join("dp")));
    for (name, t) in &a {
        let d = crate::common::max_abs_diff(t, &b[name]);
        assert!(d < 1e-4, "{name}: weights differ by {d}");
    }
}

/// The planner and temperature of [`grpo_raises_the_reward_of_its_scene`], so that completions
/// parse, rewards vary and the steps really move the weights — asserted after the resume point:
/// the resumed steps update (a gradient, no skipped update) and the final weights differ from
/// checkpoint-2's, so the run's bit-exact end is not that of steps that change nothing.
#[test]
fn grpo_resume_is_bit_exact() {
    let (r, dir, sft_dir) = sft_world(120);
    let settings = every_group(4);
    let (a, b) = (dir.join("a"), dir.join("b"));
    let straight = grpo(&r, &sft_dir, &a, 4, &settings);
    grpo(&r, &sft_dir, &b, 4, &settings);
    std::fs::remove_dir_all(b.join("checkpoint-4")).unwrap();
    std::fs::remove_dir_all(b.join("model")).unwrap();
    let resumed = grpo(&r, &sft_dir, &b, 4, &settings);
    assert_eq!(resumed.resumed_from, 2);
    let weights = |p: &Path| std::fs::read(p.join("model/model.safetensors")).unwrap();
    let weights_of = |p: &Path| std::fs::read(p.join("model.safetensors")).unwrap();
    assert!(weights(&a) == weights(&b), "resumed GRPO weights differ");
    let bits = |s: &FitSummary<GrpoReport>| {
        s.history
            .iter()
            .flat_map(|e| {
                std::iter::once(e.loss.to_bits()).chain(e.extra.values().map(|v| v.to_bits()))
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&straight), bits(&resumed));
    assert!(straight.history.iter().all(|e| e.extra.contains_key("kl")));
    assert!(
        straight.history.iter().any(|e| e.grad_norm > 0.0) && weights(&a) != weights_of(&sft_dir),
        "the steps should move the policy: {:?}",
        straight.history
    );
    // The steps after the resume point update the policy.
    for e in &resumed.history[2..] {
        assert!(
            e.grad_norm > 0.0 && !e.extra.contains_key("skipped_update"),
            "step {} after the resume point takes no update: {e:?}",
            e.step
        );
    }
    let tensors = |p: &Path| {
        candle_core::safetensors::load(p.join("model.safetensors"), &Device::Cpu).unwrap()
    };
    let (at_resume, end) = (tensors(&b.join("checkpoint-2")), tensors(&b.join("model")));
    let moved = at_resume
        .iter()
        .filter(|(name, t)| crate::common::max_abs_diff(t, &end[name.as_str()]) > 0.0)
        .count();
    assert!(
        moved > 0,
        "no weight of checkpoint-2's {} moved in the resumed steps",
        at_resume.len()
    );
}

/// The step's logged sampling statistics against the same group re-sampled from the SFT
/// planner (the policy of step 1, same seed and streams) and measured here: `parse_rate`,
/// `focus_rate`, `parsed_reward` (the mean reward of the parsed rows) from the rows, and
/// `entropy` — the mean over the group's tokens of `−Σ p log p` of `softmax(logits / T)` —
/// from a teacher-forced forward of each prompt ++ completion (not the decoding's hidden
/// states), the logits text ∪ the image's references, the sum in f64 here. The keys are in
/// `log.jsonl` too.
#[test]
fn grpo_logs_entropy_parse_rate_parsed_reward_and_focus_rate_of_its_samples() {
    let (r, dir, sft_dir) = sft_world(120);
    let settings = every_group(4);
    let out = dir.join("grpo");
    let run = grpo(&r, &sft_dir, &out, 1, &settings);
    let logged = &run.history[0].extra;
    // The group again, as step 1 (step index 0) of the run seeded 7 samples it.
    let set = PlanSet::read(&r.root, "navtrain").unwrap();
    let model = FocusDriveModel::load_frozen(&sft_dir, &Device::Cpu).unwrap();
    let task = grpo_task(&model, &sft_dir, settings.clone(), set.clone(), 0);
    let (prompt, image, rows) = task.sample_group(&model, 0, 0, 7, 0..4).unwrap();
    let parsed: Vec<f64> = rows
        .iter()
        .filter(|c| !matches!(c.prediction.outcome, ParseOutcome::Unparseable { .. }))
        .map(|c| c.reward)
        .collect();
    assert!(!parsed.is_empty(), "some rows parse at 0.2");
    let focused = rows.iter().filter(|c| c.prediction.has_focus()).count();
    assert_eq!(logged["parse_rate"], parsed.len() as f64 / 4.0);
    assert_eq!(logged["focus_rate"], focused as f64 / 4.0);
    let want_parsed = parsed.iter().sum::<f64>() / parsed.len() as f64;
    assert!(
        (logged["parsed_reward"] - want_parsed).abs() < 1e-12,
        "parsed_reward {} vs {want_parsed}",
        logged["parsed_reward"]
    );
    let (mut sum, mut tokens) = (0.0f64, 0usize);
    for c in &rows {
        let mut all = prompt.clone();
        all.extend(&c.ids);
        let fwd = model.forward_one(&all, &image).unwrap();
        let h = fwd
            .hidden
            .get(0)
            .unwrap()
            .narrow(0, prompt.len() - 1, c.ids.len())
            .unwrap();
        let vlm = model.network.vlm();
        let logits = Tensor::cat(
            &[
                vlm.logits(&h).unwrap(),
                model
                    .network
                    .reference_scores(&h, &fwd.prototypes[0])
                    .unwrap(),
            ],
            1,
        )
        .unwrap();
        for row in logits.to_vec2::<f32>().unwrap() {
            let z: Vec<f64> = row
                .iter()
                .map(|&x| f64::from(x) / settings.temperature)
                .collect();
            let max = z.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let norm: f64 = z.iter().map(|x| (x - max).exp()).sum();
            let h: f64 = z
                .iter()
                .map(|x| {
                    let lp = x - max - norm.ln();
                    -lp.exp() * lp
                })
                .sum();
            sum += h;
            tokens += 1;
        }
    }
    let want_entropy = sum / tokens as f64;
    assert!(want_entropy > 0.0);
    assert!(
        (logged["entropy"] - want_entropy).abs() < 1e-4 * want_entropy,
        "entropy {} vs {want_entropy}",
        logged["entropy"]
    );
    // log.jsonl carries them, after the keys that were there before (their order kept).
    let line = std::fs::read_to_string(out.join("log.jsonl")).unwrap();
    let entry: serde_json::Value = serde_json::from_str(line.lines().next().unwrap()).unwrap();
    for key in ["entropy", "parsed_reward", "parse_rate", "focus_rate"] {
        assert_eq!(
            entry["extra"][key].as_f64(),
            Some(logged[key]),
            "{key} in {line}"
        );
    }
}

/// A planner of one SFT step, whose completions of 8 tokens never parse: every group's rewards
/// are 0, too flat to learn from, so every step is skipped — `skipped_update = 1`, no loss or
/// gradient norm — and the run ends with the SFT weights and an optimiser that never stepped.
#[test]
fn grpo_steps_whose_groups_are_all_skipped_leave_the_policy_as_it_was() {
    let (r, dir, sft_dir) = sft_world(1);
    let settings = GrpoSettings {
        group: 2,
        max_new_tokens: 8,
        ..GrpoSettings::default()
    };
    let out = dir.join("grpo");
    let run = grpo(&r, &sft_dir, &out, 2, &settings);
    for e in &run.history {
        assert_eq!(e.extra["skipped"], 1.0, "{e:?}");
        assert_eq!(e.extra["reward_std"], 0.0, "{e:?}");
        assert_eq!(e.extra.get("skipped_update"), Some(&1.0), "{e:?}");
        assert!(e.loss.is_nan() && e.grad_norm.is_nan(), "{e:?}");
    }
    let tensors = |p: &Path| candle_core::safetensors::load(p, &Device::Cpu).unwrap();
    let (before, after) = (
        tensors(&sft_dir.join("model.safetensors")),
        tensors(&run.model_dir.join("model.safetensors")),
    );
    assert_eq!(before.len(), after.len());
    for (name, t) in &before {
        assert_eq!(
            crate::common::bits(t),
            crate::common::bits(&after[name]),
            "{name} moved"
        );
    }
    let opt = tensors(
        &out.join("checkpoint-2")
            .join(focusdrive_train::OPTIMIZER_FILE),
    );
    let steps = opt[focusdrive_train::STEP_COUNT_KEY]
        .to_scalar::<i64>()
        .unwrap();
    assert_eq!(steps, 0, "AdamW's step count");
    assert!(
        !opt.keys().any(|k| k.ends_with(".exp_avg")),
        "no moments: {:?}",
        opt.keys().collect::<Vec<_>>()
    );
}

/// One scene, an SFT planner of 120 steps, then 20 GRPO steps of G = 8 (lr 1e-4, β 0.04, at
/// most 192 new tokens): the reward of the scene under the policy's greedy decoding rises. The
/// tiny planner is flat (its greedy tokens have p ≈ 0.1–0.2), so at the paper's temperature 1.1
/// no sample parses and every group is skipped; at 0.2 some of the first groups parse.
/// Asserted: a rise over 0.05. Measured (GRPO seed 7, the same at 1 and 2 threads): greedy PDMS
/// 0.417 → 0.661 (seeds 3 and 5: → 0.544). The groups' mean sampled reward is too noisy at this
/// budget to assert on: first 4 steps → last 8, 0.163 → 0.502 with seed 7, 0.306 → 0.449 with 3,
/// but 0.428 → 0.350 with 5.
#[test]
fn grpo_raises_the_reward_of_its_scene() {
    let (r, dir, sft_dir) = sft_world(120);
    let settings = parsing_grpo(8);
    let greedy_pdms = |model_dir: &Path| greedy_pdms(&r, "navtrain", model_dir, &settings);
    let before = greedy_pdms(&sft_dir);
    let run = grpo(&r, &sft_dir, &dir.join("grpo"), 20, &settings);
    assert!(
        run.history
            .iter()
            .filter(|e| e.extra["skipped"] == 0.0)
            .count()
            >= 10,
        "most steps take part in an update: {:?}",
        run.history
    );
    let after = greedy_pdms(&run.model_dir);
    assert!(
        after > before + 0.05,
        "greedy PDMS of the scene {before:.3} → {after:.3}"
    );
}

/// The mean greedy PDMS of the planner in `model_dir` over `split` of `r`, decoding at most the
/// GRPO run's `max_new_tokens`.
fn greedy_pdms(r: &Run, split: &str, model_dir: &Path, settings: &GrpoSettings) -> f64 {
    let model = FocusDriveModel::load_frozen(model_dir, &Device::Cpu).unwrap();
    let set = PlanSet::read(&r.root, split).unwrap();
    let decode = DecodeSettings {
        max_new_tokens: settings.max_new_tokens,
        ..DecodeSettings::default()
    };
    let e = evaluate_plans(&model, &set, "FocusDrive", decode, None, false, &|| {}).unwrap();
    e.methods[0].pdms.mean_of("pdms")
}

/// GRPO improves the planner on scenes it never trained on. An SFT planner of 200 steps on 6
/// scenes writes no parseable answer on 6 held-out scenes (greedy PDMS 0: it repeats a word);
/// 20 GRPO steps on the training scenes (G = 8 at temperature 0.2, where some of its samples
/// parse and are rewarded) teach it the answer format, and the held-out greedy PDMS rises on
/// each of three GRPO seeds. Measured: 0 → 0.641 / 0.613 / 0.176 (seeds 3, 5, 7; seed 7's run
/// parses fewer of the held-out scenes); asserted: the SFT planner's below 0.1, each seed's at
/// least 0.1 above it and their mean at least 0.3 above it. A small recipe, not the paper's
/// temperature: at 1.1 such a planner's samples do not parse and nothing is learned (the same
/// recipe through the CLI in a 20-scene world: held-out greedy PDMS 0 → 0).
#[test]
fn grpo_raises_the_greedy_pdms_of_held_out_scenes_on_each_of_three_seeds() {
    let (r, dir, sft_dir) = super::common::sft_on(super::world::tiny_world_with(6, 6), 200);
    let settings = parsing_grpo(8);
    let before = greedy_pdms(&r, "navtest", &sft_dir, &settings);
    let mut after = Vec::new();
    for seed in [3, 5, 7] {
        let set = PlanSet::read(&r.root, "navtrain").unwrap();
        let policy = grpo_policy(&sft_dir);
        let task = grpo_task(&policy, &sft_dir, settings.clone(), set, 2);
        let run = RunConfig {
            steps: Some(20),
            seed,
            ..GrpoTask::preset()
        };
        let out = dir.join(format!("grpo-{seed}"));
        let summary =
            fit_distributed(&policy, &task, &run, &Bookkeeping::new(&out), &Solo, |_| {}).unwrap();
        after.push(greedy_pdms(&r, "navtest", &summary.model_dir, &settings));
    }
    assert!(
        before < 0.1,
        "the SFT planner's held-out greedy PDMS: {before:.3}"
    );
    for (seed, a) in [3, 5, 7].iter().zip(&after) {
        assert!(
            *a > before + 0.1,
            "GRPO seed {seed}: held-out greedy PDMS {before:.3} → {a:.3}"
        );
    }
    let mean = after.iter().sum::<f64>() / after.len() as f64;
    assert!(
        mean > before + 0.3,
        "held-out greedy PDMS {before:.3} → {after:.3?} (mean {mean:.3})"
    );
}
