//! `focusdrive demo`: the paper's pipeline end to end on the embedded synthetic world, on a CPU.
//!
//! What it does, in `--out` (default `focusdrive-demo`):
//! 1. `world/`: a synthetic world (`world generate`, 512×288 frames, every 5th scene a test
//!    scene): a planning layout (`navtrain`, `navtest`) and a W3DA-layout gaze split;
//! 2. `gaze/`: a fresh tiny Qwen3-VL + visual references + gaze adapter trained on the gaze split
//!    (`gaze train --model tiny`), scored on its test split against the centre-bias baseline;
//! 3. `plan/`: a fresh tiny planner base, the reference warm-up → FocusDrive SFT → GRPO, and the
//!    text-CoT SFT → GRPO from the same base (`plan warmup`, `plan sft`, `plan grpo`);
//! 4. `plan eval` of every planner on navtest with the human and constant-velocity rows;
//! 5. `overlays/`: gaze maps over test frames and planning predictions of a few scenes;
//! 6. `report.md` and `report.json`: settings, timings, every table and the verdicts.
//!
//! `--gaze-only` stops after step 2; `--planner-sft-only` runs only the FocusDrive planner of
//! step 3 (warm-up → SFT) and its evaluation of step 4, with the same settings (what the CLI
//! suite checks). A second run reuses the world and resumes (or skips) every training run, so
//! it is cheap.
//! The learning rates are the demo's, not the paper's: models trained from noise for a few
//! hundred steps need larger steps than the paper's fine-tuning of Qwen3-VL-2B.

use super::gaze::{gaze_size, rows_json, score, DataArgs, ReferenceArg, Scored, TrainArgs};
use super::plan::{
    load_planner, overlay_image as plan_overlay_image, write_eval, GrpoArgs, RewardArg, VariantArg,
};
use super::run::{base_model, RunArgs};
use crate::output::{write_atomic, write_image, Progress};
use anyhow::{Context, Result};
use clap::Args;
use focusdrive_metrics::MeanReport;
use focusdrive_model::qwen3vl::Device;
use focusdrive_model::FocusDriveModel;
use focusdrive_pdm::dataset::Summary;
use focusdrive_train::dist::Solo;
use focusdrive_train::gaze::{
    centre_bias, gaze_levels, gaze_overlay, list_frames, load_example, predict as gaze_predict,
    OverlayScale,
};
use focusdrive_train::plan::encode::tokenizer_corpus;
use focusdrive_train::plan::eval::{render_stage_table, EPDMS_COLUMNS, PDMS_COLUMNS};
use focusdrive_train::plan::{
    evaluate_plans, render_table, DecodeSettings, GrpoReport, GrpoSettings, LmKind, MethodRow,
    PlanEval, PlanSet,
};
use focusdrive_train::FitSummary;
use serde_json::json;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `focusdrive demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "focusdrive-demo")]
    out: PathBuf,
    /// Scenes of the synthetic world (4 in 5 train, 1 in 5 test).
    #[arg(long, default_value_t = 200)]
    scenes: u64,
    /// Gaze training epochs over the training frames.
    #[arg(long, default_value_t = 3)]
    epochs: u64,
    /// Samples per optimiser step (they run in parallel on the CPU's cores).
    #[arg(long, default_value_t = 1)]
    batch_size: usize,
    /// Learning rate of the gaze VLM (demo setting).
    #[arg(long, default_value_t = 1e-3)]
    lr_vlm: f64,
    /// Learning rate of the gaze adapter (demo setting).
    #[arg(long, default_value_t = 3e-3)]
    lr_adapter: f64,
    /// Reference warm-up epochs of the planner (demo setting; the paper's is 2).
    #[arg(long, default_value_t = 1)]
    warmup_epochs: u64,
    /// Planning SFT epochs (demo setting; the paper's is 3).
    #[arg(long, default_value_t = 2)]
    sft_epochs: u64,
    /// Learning rate of the planner's warm-up and SFT (demo setting).
    #[arg(long, default_value_t = 1e-3)]
    lr_plan: f64,
    /// GRPO steps (one scene's group each) from each SFT planner (demo setting).
    #[arg(long, default_value_t = 16)]
    grpo_steps: u64,
    /// GRPO completions per scene G (demo setting; the paper's is 16).
    #[arg(long, default_value_t = 8)]
    grpo_group: usize,
    /// GRPO learning rate (demo setting; the paper's is 1e-5).
    #[arg(long, default_value_t = 1e-4)]
    lr_grpo: f64,
    /// Training scenes decoded greedily before and after GRPO.
    #[arg(long, default_value_t = 16)]
    grpo_eval_scenes: usize,
    /// Generated-token limit of the plan evaluation and the GRPO rollouts.
    #[arg(long, default_value_t = 256)]
    max_new_tokens: usize,
    /// The planners' frame size (the world's 512×288 frames resized; demo setting).
    #[arg(long, default_value = "256x144")]
    plan_frame: String,
    /// Seed of the world and of the training runs.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Test frames (gaze) and test scenes (planning) drawn as overlays.
    #[arg(long, default_value_t = 4)]
    overlays: usize,
    /// Skip the planning half (gaze only).
    #[arg(long)]
    gaze_only: bool,
    /// Only the planning half's FocusDrive SFT with the demo's settings: reference warm-up →
    /// SFT → navtest evaluation beside the baselines (no gaze, text-CoT or GRPO).
    #[arg(long, conflicts_with = "gaze_only")]
    planner_sft_only: bool,
}

impl DemoArgs {
    /// Checks every flag before any work starts.
    fn validate(&self) -> Result<()> {
        crate::output::check_output_dir(&self.out, "--out")?;
        let positive = [
            ("--scenes", self.scenes),
            ("--epochs", self.epochs),
            ("--batch-size", self.batch_size as u64),
            ("--warmup-epochs", self.warmup_epochs),
            ("--sft-epochs", self.sft_epochs),
            ("--max-new-tokens", self.max_new_tokens as u64),
            ("--grpo-group", self.grpo_group as u64),
            ("--grpo-eval-scenes", self.grpo_eval_scenes as u64),
        ];
        if let Some((flag, _)) = positive.iter().find(|(_, v)| *v == 0) {
            anyhow::bail!("{flag} must be at least 1");
        }
        for (flag, v) in [
            ("--lr-vlm", self.lr_vlm),
            ("--lr-adapter", self.lr_adapter),
            ("--lr-plan", self.lr_plan),
            ("--lr-grpo", self.lr_grpo),
        ] {
            if !(v.is_finite() && v > 0.0) {
                anyhow::bail!("{flag} {v}: expected a finite learning rate > 0");
            }
        }
        super::gaze::parse_frame(&self.plan_frame).context("--plan-frame")?;
        if self.grpo_group < 2 {
            anyhow::bail!(
                "--grpo-group {}: at least 2 (advantages need a group)",
                self.grpo_group
            );
        }
        if self.scenes < 5 {
            anyhow::bail!(
                "--scenes {}: at least 5, so that the test split has a scene",
                self.scenes
            );
        }
        Ok(())
    }
}

fn table_md(rows: &[(String, MeanReport)]) -> String {
    let mut s = String::from("| group | n | KLdiv↓ | CC↑ | SIM↑ | AUC-J↑ | AUC-B↑ | NSS↑ |\n|---|---:|---:|---:|---:|---:|---:|---:|\n");
    for (name, r) in rows {
        let _ = writeln!(
            s,
            "| {name} | {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} |",
            r.count, r.kld, r.cc, r.sim, r.auc_j, r.auc_b, r.nss
        );
    }
    s
}

/// The gaze half's outcome.
struct GazeOutcome {
    steps: u64,
    loss: (f64, f64),
    seconds: f64,
    report_md: String,
    json: serde_json::Value,
    cc: (f64, f64),
}

fn gaze_half(a: &DemoArgs, world: &Path, overlays: &Path) -> Result<GazeOutcome> {
    println!("2/5 training a tiny gaze model on CPU");
    let data = DataArgs {
        data: world.join("w3da"),
        datasets: Vec::new(),
        template_start: None,
    };
    let gaze_out = a.out.join("gaze");
    let t = Instant::now();
    let summary = super::gaze::train(TrainArgs {
        data: data.clone(),
        split: "training".into(),
        eval_split: "none".into(),
        model: "tiny".into(),
        run: RunArgs {
            out: gaze_out,
            epochs: Some(a.epochs),
            batch_size: Some(a.batch_size),
            seed: Some(a.seed),
            save_every: 100,
            keep: 1,
            ..RunArgs::default()
        },
        lr_vlm: a.lr_vlm,
        lr_adapter: a.lr_adapter,
        weight_decay: 0.01,
        robust_ce: false,
        frame: "512x288".into(),
        adapter_channels: focusdrive_model::gaze::GazeAdapterConfig::default().channels,
        rank: 64,
        reference: ReferenceArg::Prototype,
        table_size: 2040,
    })?;
    let seconds = t.elapsed().as_secs_f64();
    let model = FocusDriveModel::load_frozen(&summary.model_dir, &Device::Cpu)?;
    let source = data.source("test");
    let Scored {
        report, baseline, ..
    } = score(&model, &source, None, 0, true)?;
    let base = baseline.context("the baseline was requested")?;
    let cc = |rows: &[(String, MeanReport)]| rows.last().map_or(f64::NAN, |r| r.1.cc);
    let (cc_model, cc_base) = (cc(&report.rows), cc(&base.rows));
    let size = gaze_size(&model);
    let mut drawn = Vec::new();
    for f in list_frames(&source)?.iter().take(a.overlays) {
        let ex = load_example(
            f,
            &source,
            model.description.frame.map(|[w, h]| (w, h)),
            size,
        )?;
        let pred = gaze_predict(&model, &ex.image, &ex.scene)?;
        let stem = f.key.replace(['/', '\\'], "_");
        for (suffix, map) in [("pred", &pred), ("gt", &ex.gaze)] {
            let path = overlays.join(format!("{stem}_{suffix}.png"));
            let img = gaze_overlay(&ex.image, map, size, OverlayScale::Stretch);
            write_image(&path, &img.into())?;
            drawn.push(path);
        }
        write_image(
            &overlays.join(format!("{stem}_heatmap.png")),
            &gaze_levels(&pred, size).into(),
        )?;
    }
    write_image(
        &overlays.join("centre_bias.png"),
        &gaze_levels(&centre_bias(size), size).into(),
    )?;
    let loss = (
        summary.history.first().map_or(f64::NAN, |e| e.loss),
        summary.history.last().map_or(f64::NAN, |e| e.loss),
    );
    let mut md = String::new();
    let _ = writeln!(md, "## Gaze (test split)\n");
    let _ = writeln!(md, "- training: {} steps ({} epochs, batch {}, lr VLM {:e}, adapter {:e}), loss {:.4} → {:.4}, {seconds:.0} s\n", summary.steps, a.epochs, a.batch_size, a.lr_vlm, a.lr_adapter, loss.0, loss.1);
    let _ = writeln!(md, "FocusDrive gaze model:\n\n{}", table_md(&report.rows));
    let _ = writeln!(
        md,
        "Centre-bias baseline (Gaussian at the centre, σ = ¼ side):\n\n{}",
        table_md(&base.rows)
    );
    let _ =
        writeln!(
        md,
        "**CC {cc_model:.4} vs centre bias {cc_base:.4}: the trained model {} the baseline.**\n",
        if cc_model > cc_base { "beats" } else { "does not beat" }
    );
    for p in &drawn {
        let _ = writeln!(md, "- `{}`", p.display());
    }
    print!("{}", super::eval::gaze::render_table(&report.rows));
    println!("centre-bias baseline:");
    print!("{}", super::eval::gaze::render_table(&base.rows));
    Ok(GazeOutcome {
        steps: summary.steps,
        loss,
        seconds,
        report_md: md,
        json: json!({"model": rows_json(&report.rows), "centre_bias": rows_json(&base.rows),
                     "steps": summary.steps, "beats_centre_bias_on_cc": cc_model > cc_base}),
        cc: (cc_model, cc_base),
    })
}

/// A planning training run of the demo.
fn plan_run(
    a: &DemoArgs,
    kind: LmKind,
    variant: VariantArg,
    model: &Path,
    out: PathBuf,
    epochs: u64,
) -> Result<PathBuf> {
    let summary = super::plan::train(
        kind,
        super::plan::TrainArgs {
            data: a.out.join("world"),
            split: "navtrain".into(),
            eval_split: "none".into(),
            model: model.display().to_string(),
            variant,
            frame: Some(a.plan_frame.clone()),
            run: RunArgs {
                out,
                epochs: Some(epochs),
                batch_size: Some(1),
                grad_accum: Some(1),
                warmup_steps: Some(20),
                seed: Some(a.seed),
                save_every: 200,
                keep: 1,
                ..RunArgs::default()
            },
            lr: a.lr_plan,
            weight_decay: 0.05,
            robust_ce: false,
            max_new_tokens: a.max_new_tokens,
        },
    )?;
    Ok(summary.model_dir)
}

/// A GRPO run of the demo from an SFT planner (which is also its frozen KL reference).
fn grpo_run(a: &DemoArgs, sft: &Path, out: PathBuf) -> Result<FitSummary<GrpoReport>> {
    let d = GrpoSettings::default();
    super::plan::grpo(GrpoArgs {
        data: a.out.join("world"),
        split: "navtrain".into(),
        eval_split: "none".into(),
        model: sft.to_path_buf(),
        run: RunArgs {
            out,
            steps: Some(a.grpo_steps),
            seed: Some(a.seed),
            save_every: 200,
            keep: 1,
            ..RunArgs::default()
        },
        group: a.grpo_group,
        temperature: d.temperature,
        top_p: d.top_p,
        max_new_tokens: a.max_new_tokens,
        beta: d.beta,
        lr: a.lr_grpo,
        weight_decay: d.weight_decay,
        min_reward_std: d.min_reward_std,
        reward: RewardArg::Pdms,
        train_eval_scenes: a.grpo_eval_scenes,
    })
}

/// A planner's GRPO stage: the run, its navtest evaluation, and the greedy PDMS of the fixed
/// training scenes before and after it.
struct Rl {
    rft: PlanEval,
    train_before: f64,
    train_after: f64,
    grpo: FitSummary<GrpoReport>,
}

/// One planner through the recipe: SFT and its navtest evaluation, then (in the full demo) GRPO
/// from it.
struct Recipe {
    sft: PlanEval,
    rl: Option<Rl>,
}

/// The planning half's outcome.
struct PlanOutcome {
    seconds: f64,
    report_md: String,
    json: serde_json::Value,
}

fn pdms_of(e: &PlanEval) -> f64 {
    e.methods[0].pdms.mean_of("pdms")
}

fn epdms_of(e: &PlanEval, row: usize) -> f64 {
    e.methods[row].epdms.mean_of("epdms")
}

fn plan_half(a: &DemoArgs, overlays: &Path) -> Result<PlanOutcome> {
    let t = Instant::now();
    let world = a.out.join("world");
    let plan = a.out.join("plan");
    let train = PlanSet::read(&world, "navtrain")?;
    let test = PlanSet::read(&world, "navtest")?;
    let base = base_model("tiny", &plan, a.seed, &Solo, || {
        Ok(tokenizer_corpus(&train.split.samples)?)
    })?;
    let full = !a.planner_sft_only;
    println!(
        "3/5 planner: {}",
        if full {
            "reference warm-up → FocusDrive SFT → GRPO, and text-CoT SFT → GRPO, on CPU"
        } else {
            "reference warm-up → FocusDrive SFT, on CPU"
        }
    );
    let warm = plan_run(
        a,
        LmKind::Warmup,
        VariantArg::Focusdrive,
        &base,
        plan.join("warmup"),
        a.warmup_epochs,
    )?;
    let decode = DecodeSettings {
        max_new_tokens: a.max_new_tokens,
        ..DecodeSettings::default()
    };
    let evaluate =
        |model: &FocusDriveModel, set: &PlanSet, limit: Option<usize>, baselines: bool| {
            let n = limit.unwrap_or(set.len()).min(set.len());
            let bar = Progress::new(n as u64, "scenes decoded");
            let r = evaluate_plans(
                model,
                set,
                model.variant().label(),
                decode,
                limit,
                baselines,
                &|| bar.inc(),
            )?;
            bar.finish();
            anyhow::Ok(r)
        };
    let recipe = |variant: VariantArg, start: &Path, name: &str| -> Result<Recipe> {
        let sft_dir = plan_run(
            a,
            LmKind::Sft,
            variant,
            start,
            plan.join(format!("sft-{name}")),
            a.sft_epochs,
        )?;
        // The SFT planner, loaded once: the training scenes before GRPO and navtest.
        let sft_model = load_planner(&sft_dir, "cpu")?;
        let before = full
            .then(|| evaluate(&sft_model, &train, Some(a.grpo_eval_scenes), false))
            .transpose()?;
        println!(
            "4/5 plan eval of the {name} planners on navtest ({} scenes)",
            test.len()
        );
        let sft = evaluate(&sft_model, &test, None, variant == VariantArg::Focusdrive)?;
        drop(sft_model);
        write_eval(&sft, &plan.join(format!("eval-sft-{name}")))?;
        let Some(before) = before else {
            return Ok(Recipe { sft, rl: None });
        };
        let grpo = grpo_run(a, &sft_dir, plan.join(format!("grpo-{name}")))?;
        let after = grpo
            .eval
            .as_ref()
            .map_or(f64::NAN, |e| pdms_of(&e.report.train));
        let rft = evaluate(&load_planner(&grpo.model_dir, "cpu")?, &test, None, false)?;
        write_eval(&rft, &plan.join(format!("eval-grpo-{name}")))?;
        Ok(Recipe {
            sft,
            rl: Some(Rl {
                rft,
                train_before: pdms_of(&before),
                train_after: after,
                grpo,
            }),
        })
    };
    let focus = recipe(VariantArg::Focusdrive, &warm, "focusdrive")?;
    let text_cot = full
        .then(|| recipe(VariantArg::TextCot, &base, "text-cot"))
        .transpose()?;
    // The overlays show the last stage of the FocusDrive planner.
    let last = focus.rl.as_ref().map_or(&focus.sft, |rl| &rl.rft);
    for i in 0..a.overlays.min(test.len()) {
        let path = overlays.join(format!("plan_{}.png", test.sample(i).token));
        write_image(&path, &plan_overlay_image(&test, i, &last.predictions[i])?)?;
    }
    let seconds = t.elapsed().as_secs_f64();
    // Table rows: the baselines (human, constant velocity), then each planner's stages.
    let mut stages: Vec<(String, &PlanEval)> = Vec::new();
    for (name, r) in [
        ("Text CoT", text_cot.as_ref()),
        ("FocusDrive", Some(&focus)),
    ] {
        let Some(r) = r else { continue };
        stages.push((format!("{name} SFT"), &r.sft));
        if let Some(rl) = &r.rl {
            stages.push((format!("{name} RFT"), &rl.rft));
        }
    }
    let table = |title: &str, cols: &[(&str, &str)], pick: fn(&MethodRow) -> &Summary| {
        let mut rows: Vec<(&str, &Summary)> = focus.sft.methods[1..3]
            .iter()
            .map(|m| (m.label.as_str(), pick(m)))
            .collect();
        rows.extend(
            stages
                .iter()
                .map(|(n, e)| (n.as_str(), pick(&e.methods[0]))),
        );
        render_table(title, cols, &rows)
    };
    let pdms = table("PDMS (NAVSIM v1.1)", &PDMS_COLUMNS, |m| &m.pdms);
    let epdms = table("EPDMS (NAVSIM v2)", &EPDMS_COLUMNS, |m| &m.epdms);
    let label = |m: &MethodRow, name: &str| MethodRow {
        label: name.to_string(),
        ..m.clone()
    };
    let stage_table = match (&text_cot, &focus.rl) {
        (
            Some(Recipe {
                sft: cot_sft,
                rl: Some(cot_rl),
            }),
            Some(fd_rl),
        ) => render_stage_table(&[
            (
                "Supervised fine-tuning",
                &label(&cot_sft.methods[0], "Text CoT baseline"),
                &label(&focus.sft.methods[0], "FocusDrive"),
            ),
            (
                "Reinforcement fine-tuning",
                &label(&cot_rl.rft.methods[0], "Text CoT baseline"),
                &label(&fd_rl.rft.methods[0], "FocusDrive"),
            ),
        ]),
        _ => String::new(),
    };
    let mut md = String::new();
    let _ = writeln!(
        md,
        "## Planning (navtest, {} scenes; greedy decoding)\n",
        test.len()
    );
    let _ = writeln!(md, "```\n{pdms}\n{epdms}\n{stage_table}```\n");
    for (name, r) in [
        ("FocusDrive", Some(&focus)),
        ("Text CoT", text_cot.as_ref()),
    ] {
        let Some(r) = r else { continue };
        let _ = writeln!(md, "- {name} SFT: {}", r.sft.note().trim_end());
        if let Some(rl) = &r.rl {
            let _ = writeln!(md, "- {name} RFT: {}", rl.rft.note().trim_end());
            let _ = writeln!(
                md,
                "- {name} GRPO: {} steps of G = {}; greedy PDMS on the first {} training scenes {:.4} → {:.4}",
                rl.grpo.steps, a.grpo_group, a.grpo_eval_scenes, rl.train_before, rl.train_after
            );
        }
    }
    let cv = epdms_of(&focus.sft, 2);
    let fd = epdms_of(&focus.sft, 0);
    let _ = write!(
        md,
        "\n**EPDMS: FocusDrive SFT {fd:.4}{}, constant velocity {cv:.4}; FocusDrive parse rate {:.1} % (SFT)",
        text_cot
            .as_ref()
            .map(|c| format!(", text-CoT SFT {:.4}", epdms_of(&c.sft, 0)))
            .unwrap_or_default(),
        100.0 * focus.sft.rates.parse_rate()
    );
    if let Some(rl) = &focus.rl {
        let _ = write!(
            md,
            "; RFT EPDMS {:.4}, parse rate {:.1} %",
            epdms_of(&rl.rft, 0),
            100.0 * rl.rft.rates.parse_rate()
        );
    }
    md.push_str(".**\n\n");
    print!("{pdms}\n{epdms}\n{stage_table}");
    println!(
        "FocusDrive SFT: parse rate {:.1} %, EPDMS {fd:.4} vs constant velocity {cv:.4} ({} it)",
        100.0 * focus.sft.rates.parse_rate(),
        if fd > cv { "beats" } else { "does not beat" }
    );
    let recipe_json = |r: &Recipe| {
        let mut v = json!({"sft": r.sft.to_json()});
        if let Some(rl) = &r.rl {
            v["rft"] = rl.rft.to_json();
            v["grpo_steps"] = json!(rl.grpo.steps);
            v["train_scenes_pdms"] = json!({"before": rl.train_before, "after": rl.train_after});
        }
        v
    };
    let mut json = json!({"focusdrive": recipe_json(&focus),
                          "sft_beats_constant_velocity_on_epdms": fd > cv});
    if let Some(c) = &text_cot {
        json["text_cot"] = recipe_json(c);
    }
    Ok(PlanOutcome {
        seconds,
        report_md: md,
        json,
    })
}

/// Runs the demo.
pub fn run(a: DemoArgs) -> Result<()> {
    a.validate()?;
    let started = Instant::now();
    let world = a.out.join("world");
    if !world.join("w3da").is_dir() {
        println!(
            "1/5 generating {} synthetic scenes in {}",
            a.scenes,
            world.display()
        );
        let cfg = focusdrive_world::dataset::WorldConfig {
            scenes: a.scenes,
            seed: a.seed,
            // Single frames, as the demo has always trained on.
            log_share: 0.0,
            ..Default::default()
        };
        super::world::generate(&cfg, &world, focusdrive_world::dataset::Existing::Refuse)?;
    } else {
        println!("1/5 reusing the world in {}", world.display());
    }
    let world_s = started.elapsed().as_secs_f64();
    let overlays = a.out.join("overlays");
    let gaze = if a.planner_sft_only {
        None
    } else {
        Some(gaze_half(&a, &world, &overlays)?)
    };
    let plan = if a.gaze_only {
        None
    } else {
        Some(plan_half(&a, &overlays)?)
    };
    println!("5/5 writing the report");
    let total_s = started.elapsed().as_secs_f64();
    let mut md = String::new();
    let _ = writeln!(md, "# FocusDrive demo report\n");
    let _ = writeln!(md, "Synthetic world: {} scenes (seed {}), 512×288 frames; tiny Qwen3-VL models trained from noise on CPU.\n", a.scenes, a.seed);
    let mut times = format!("- world generation {world_s:.1} s");
    if let Some(g) = &gaze {
        let _ = write!(times, ", gaze {:.0} s", g.seconds);
    }
    if let Some(p) = &plan {
        let _ = write!(times, ", planning {:.0} s", p.seconds);
    }
    let _ = writeln!(md, "{times}, total {total_s:.0} s\n");
    let mut doc = json!({
        "scenes": a.scenes, "seed": a.seed,
        "seconds": {"world": world_s, "total": total_s},
    });
    if let Some(g) = &gaze {
        md.push_str(&g.report_md);
        doc["gaze"] = g.json.clone();
        doc["seconds"]["gaze"] = json!(g.seconds);
    }
    if let Some(p) = &plan {
        md.push_str(&p.report_md);
        doc["planning"] = p.json.clone();
        doc["seconds"]["planning"] = json!(p.seconds);
    }
    write_atomic(&a.out.join("report.md"), md.as_bytes())?;
    let text = serde_json::to_string_pretty(&doc).context("report JSON")? + "\n";
    write_atomic(&a.out.join("report.json"), text.as_bytes())?;
    if let Some(g) = &gaze {
        println!(
            "gaze: {} steps, loss {:.4} → {:.4}; CC {:.4} vs centre bias {:.4} ({} the baseline)",
            g.steps,
            g.loss.0,
            g.loss.1,
            g.cc.0,
            g.cc.1,
            if g.cc.0 > g.cc.1 {
                "beats"
            } else {
                "does not beat"
            },
        );
    }
    println!("report in {}", a.out.join("report.md").display());
    Ok(())
}
