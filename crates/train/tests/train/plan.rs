//! The planning tasks on a small synthetic world: encoding (every completion parses back),
//! prompt masking, the robust CE at every focus reference, SFT's bit-exact resume, and plan evaluation equal to scoring its own
//! trajectory file.

use super::world::{planner, tiny_world, write_scenes, write_split, SMALL};
use focusdrive_format::{parse_planning, parse_warmup, FocusTarget, PatchGrid, Variant};
use focusdrive_model::model::Encoded;
use focusdrive_model::FocusDriveModel;
use focusdrive_pdm::dataset::{score_all, summarize, Row};
use focusdrive_pdm::geometry::Se2;
use focusdrive_pdm::metrics::Version;
use focusdrive_pdm::scene::parse_trajectories;
use focusdrive_pdm::score::ScoreOptions;
use focusdrive_train::plan::encode::{plan_completion, tokenizer_corpus, warmup_objects};
use focusdrive_train::plan::eval::scorers;
use focusdrive_train::plan::{
    score_predictions, LmKind, LmSettings, PlanPrediction, PlanSet, PlanTask,
};
use focusdrive_train::{fit, Bookkeeping, RunConfig, Warmup};
use focusdrive_world::scene::generate_log;
use std::collections::HashMap;
use std::path::Path;

#[test]
fn every_completion_the_encoder_writes_parses_back() {
    let tmp = tempfile::tempdir().unwrap();
    write_split(tmp.path(), "navtrain", 0..30);
    let set = PlanSet::read(tmp.path(), "navtrain").unwrap();
    let mut focused = 0;
    for s in &set.split.samples {
        let grid = PatchGrid::for_image(s.image_width, s.image_height).unwrap();
        for v in Variant::ALL {
            let c = plan_completion(s, &grid, v).unwrap();
            let back = parse_planning(&c.text()).unwrap();
            assert_eq!(back.read, 8, "{}: {v}", s.token);
            let rounded: Vec<_> = s.future.iter().map(|w| w.rounded()).collect();
            assert_eq!(back.waypoints, rounded, "{}: {v}", s.token);
            assert_eq!(back.plan.as_deref(), Some(c.plan.as_str()));
            match (&c.focus, &back.focus) {
                (None, None) => assert!(s.focus.is_none() || v == Variant::TextCot),
                (Some(f), Some(p)) => {
                    focused += 1;
                    assert_eq!(p.description, f.description);
                    match (f.target, p.target) {
                        (FocusTarget::Reference(a), Some(FocusTarget::Reference(b))) => {
                            assert_eq!(a, b);
                            assert!(v.has_references());
                            assert!(a < grid.num_cells());
                        }
                        (
                            FocusTarget::Text2D { x, y },
                            Some(FocusTarget::Text2D { x: px, y: py }),
                        ) => {
                            assert_eq!(v, Variant::Text2d);
                            assert!(
                                (x - px).abs() <= 0.005 + 1e-12 && (y - py).abs() <= 0.005 + 1e-12
                            );
                        }
                        other => panic!("{}: {v}: {other:?}", s.token),
                    }
                }
                other => panic!("{}: {v}: focus {other:?}", s.token),
            }
        }
        let objects = warmup_objects(s, &grid).unwrap();
        let text = focusdrive_format::warmup_completion(&objects);
        assert_eq!(parse_warmup(&text), objects, "{}", s.token);
    }
    assert!(focused > 0, "some world scenes carry a focus");
}

/// Sample `i`'s SFT encoding by a fresh `variant` planner on `base`, and the reference cells of
/// its completion in order.
fn sft_encoding(
    base: &Path,
    set: &PlanSet,
    variant: Variant,
    i: usize,
) -> (FocusDriveModel, Encoded, Vec<u32>) {
    let model = planner(base, variant);
    let task = PlanTask::new(
        &model,
        LmKind::Sft,
        LmSettings::default(),
        set.clone(),
        None,
    )
    .unwrap();
    let enc = task.encode(&model, set, i).unwrap().unwrap();
    let v = model.codec.vrt_base();
    let refs = enc
        .completion()
        .iter()
        .filter(|&&t| t >= v)
        .map(|t| t - v)
        .collect();
    (model, enc, refs)
}

#[test]
fn sft_masks_the_prompt_and_points_at_the_focus_cell() {
    let r = tiny_world(12);
    let set = PlanSet::read(&r.root, "navtrain").unwrap();
    let i = (0..set.len())
        .find(|&i| set.sample(i).focus.is_some())
        .expect("a focus-annotated scene");
    let (model, enc, refs) = sft_encoding(&r.base, &set, Variant::FocusDrive, i);
    // Only the completion is supervised, every token of it, <|im_end|> last.
    assert_eq!(enc.targets.targets.len(), enc.ids.len() - enc.prompt_len);
    assert_eq!(enc.targets.targets[0].position, enc.prompt_len - 1);
    assert_eq!(*enc.ids.last().unwrap(), model.codec.eos());
    // The one reference is the focus box centre's cell on the sample's own grid (144 cells here).
    let loc = set.sample(i).focus.as_ref().unwrap().object.location;
    let grid = PatchGrid::for_image(256, 144).unwrap();
    assert_eq!(refs, vec![grid.cell_of_normalised(loc[0], loc[1]).unwrap()]);
    assert_eq!(enc.image.num_cells(), grid.num_cells() as usize);
    // Text-CoT writes no reference at all, and its model has no reference head.
    let cot = planner(&r.base, Variant::TextCot);
    let task = PlanTask::new(&cot, LmKind::Sft, LmSettings::default(), set.clone(), None).unwrap();
    let enc = task.encode(&cot, &set, i).unwrap().unwrap();
    assert!(enc.completion().iter().all(|&t| t < model.codec.vrt_base()));
    assert!(!cot.params().iter().any(|(n, _)| n.starts_with("vis_")));
    // The warm-up is for reference variants only.
    let err = PlanTask::new(&cot, LmKind::Warmup, LmSettings::default(), set, None).unwrap_err();
    assert!(
        matches!(&err, focusdrive_train::TrainError::InvalidSetting { field: "variant", value, .. } if value == "text-cot"),
        "{err:?}"
    );
}

/// Multi-focus: the SFT target holds every focus of the sample in order, each reference its
/// object's cell; the paper's variants write only the first, and their tokenizer corpus does
/// not depend on the extra foci.
#[test]
fn multi_focus_sft_writes_every_focus_in_order() {
    let r = tiny_world(16);
    let set = PlanSet::read(&r.root, "navtrain").unwrap();
    let grid = PatchGrid::for_image(256, 144).unwrap();
    let i = (0..set.len())
        .find(|&i| !set.sample(i).extra_foci.is_empty())
        .expect("a scene with more than one focus");
    let sample = set.sample(i);
    let cells: Vec<u32> = sample
        .foci()
        .map(|f| {
            grid.cell_of_normalised(f.object.location[0], f.object.location[1])
                .unwrap()
        })
        .collect();
    let multi = plan_completion(sample, &grid, Variant::MultiFocus).unwrap();
    let single = plan_completion(sample, &grid, Variant::FocusDrive).unwrap();
    assert_eq!(multi.focus, single.focus);
    assert!(single.extra_foci.is_empty());
    let back = parse_planning(&multi.text()).unwrap();
    assert_eq!(back.focus_count(), cells.len());
    let descriptions: Vec<&str> = back
        .focus
        .iter()
        .chain(&back.extra_foci)
        .map(|f| f.description.as_str())
        .collect();
    let want: Vec<&str> = sample
        .foci()
        .map(|f| f.object.description.as_str())
        .collect();
    assert_eq!(descriptions, want);
    // The encoded completion carries the references in the same order.
    let (model, _, refs) = sft_encoding(&r.base, &set, Variant::MultiFocus, i);
    assert_eq!(refs, cells);
    // A scene with one focus reads exactly as FocusDrive.
    let j = (0..set.len())
        .find(|&j| set.sample(j).focus.is_some() && set.sample(j).extra_foci.is_empty())
        .expect("a scene with one focus");
    let s = set.sample(j);
    assert_eq!(
        plan_completion(s, &grid, Variant::MultiFocus)
            .unwrap()
            .text(),
        plan_completion(s, &grid, Variant::FocusDrive)
            .unwrap()
            .text()
    );
    // The paper's variants train the same tokenizer with or without the extra foci.
    let mut stripped = set.split.samples.clone();
    for s in &mut stripped {
        s.extra_foci.clear();
    }
    assert_eq!(
        tokenizer_corpus(&set.split.samples).unwrap(),
        tokenizer_corpus(&stripped).unwrap()
    );
    // The warm-up is open to multi-focus (it trains references).
    PlanTask::new(&model, LmKind::Warmup, LmSettings::default(), set, None).unwrap();
}

/// The robust CE at every focus reference: with `robust_ce`, a multi-focus sample's encoded
/// references each carry the cells of their own focus object's box (cells whose centre lies in
/// the box, on the planner's grid of the frame; the location's cell for a box holding no
/// centre), in order; FocusDrive marks its one
/// reference with the first focus's cells; without `robust_ce` nothing is marked.
#[test]
fn robust_ce_marks_every_focus_reference_with_its_object() {
    let r = tiny_world(16);
    let set = PlanSet::read(&r.root, "navtrain").unwrap();
    // The planner sees the frame resized: its grid (rows × cols cells over the whole frame).
    let probe = planner(&r.base, Variant::MultiFocus);
    let grid = set.image(&probe, 0).unwrap().cells;
    let (rows, cols) = (grid.rows, grid.cols);
    // The cells whose centre ((c + ½)/cols, (r + ½)/rows), in frame fractions, lies in the box
    // (pixels of the 256×144 sample), by hand…
    let box_cells = |b: [f64; 4]| -> Vec<u32> {
        let mut cells = Vec::new();
        for row in 0..rows {
            for col in 0..cols {
                let x = (col as f64 + 0.5) / cols as f64 * 256.0;
                let y = (row as f64 + 0.5) / rows as f64 * 144.0;
                if x >= b[0] && x <= b[2] && y >= b[1] && y <= b[3] {
                    cells.push(row * cols + col);
                }
            }
        }
        cells
    };
    // …or, for a box holding no centre (a small object), the cell of its location.
    let object_cells = |f: &focusdrive_data::sample::FocusLabel| {
        let cells = box_cells(f.object.image_box);
        if cells.is_empty() {
            let [u, v] = f.object.location;
            vec![(v * rows as f64).floor() as u32 * cols + (u * cols as f64).floor() as u32]
        } else {
            cells
        }
    };
    // A scene of several foci whose first focus covers several cells (so its mask bites).
    let i = (0..set.len())
        .find(|&i| {
            let s = set.sample(i);
            !s.extra_foci.is_empty()
                && box_cells(s.focus.as_ref().unwrap().object.image_box).len() > 1
        })
        .expect("a scene with more than one focus, the first one large");
    let sample = set.sample(i);
    assert_eq!((sample.image_width, sample.image_height), (256, 144));
    let want: Vec<Vec<u32>> = sample.foci().map(object_cells).collect();
    let marked = |variant: Variant, robust_ce: bool| -> Vec<Vec<u32>> {
        let model = planner(&r.base, variant);
        let settings = LmSettings {
            robust_ce,
            ..LmSettings::default()
        };
        let task = PlanTask::new(&model, LmKind::Sft, settings, set.clone(), None).unwrap();
        let enc = task.encode(&model, &set, i).unwrap().unwrap();
        let v = model.codec.vrt_base();
        enc.targets
            .targets
            .iter()
            .filter(|t| t.id >= v)
            .map(|t| {
                assert!(t.object_patches.is_empty() || t.object_patches.contains(&(t.id - v)));
                t.object_patches.clone()
            })
            .collect()
    };
    assert_eq!(marked(Variant::MultiFocus, true), want);
    assert_eq!(marked(Variant::FocusDrive, true), want[..1]);
    assert!(marked(Variant::MultiFocus, false).iter().all(Vec::is_empty));
}

#[test]
fn sft_resume_is_bit_exact() {
    let r = tiny_world(4);
    let set = PlanSet::read(&r.root, "navtrain").unwrap();
    let run = RunConfig {
        epochs: None,
        steps: Some(4),
        batch_size: 1,
        grad_accum: 1,
        warmup: Warmup::Steps(1),
        seed: 3,
        ..PlanTask::preset(LmKind::Sft)
    };
    let settings = LmSettings {
        lr: 1e-3,
        ..LmSettings::default()
    };
    let train = |out: &Path| {
        let model = planner(&r.base, Variant::FocusDrive);
        let task = PlanTask::new(&model, LmKind::Sft, settings.clone(), set.clone(), None).unwrap();
        let book = Bookkeeping {
            save_every: 2,
            ..Bookkeeping::new(out)
        };
        fit(&model, &task, &run, &book, |_| {}).unwrap()
    };
    let dir = r.root.parent().unwrap();
    let (a, b) = (dir.join("a"), dir.join("b"));
    let straight = train(&a);
    train(&b);
    std::fs::remove_dir_all(b.join("checkpoint-4")).unwrap();
    std::fs::remove_dir_all(b.join("model")).unwrap();
    let resumed = train(&b);
    assert_eq!(resumed.resumed_from, 2);
    let weights = |p: &Path| std::fs::read(p.join("model/model.safetensors")).unwrap();
    assert!(weights(&a) == weights(&b), "resumed SFT weights differ");
    let bits = |s: &focusdrive_train::FitSummary<_>| {
        s.history
            .iter()
            .map(|e| e.loss.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&straight), bits(&resumed));
    assert!(straight
        .history
        .iter()
        .all(|e| e.loss.is_finite() && e.loss > 0.0));
}

#[test]
fn plan_eval_tables_equal_scoring_its_own_trajectory_file() {
    let tmp = tempfile::tempdir().unwrap();
    write_split(tmp.path(), "navtest", 200..212);
    let set = PlanSet::read(tmp.path(), "navtest").unwrap();
    // Predictions of every kind: the logged future (parsed), a short answer (padded), garbage.
    let predictions: Vec<PlanPrediction> = (0..set.len())
        .map(|i| {
            let s = set.sample(i);
            let grid = PatchGrid::for_image(s.image_width, s.image_height).unwrap();
            let mut text = plan_completion(s, &grid, Variant::FocusDrive)
                .unwrap()
                .text();
            match i % 3 {
                0 => {}
                1 => {
                    text =
                        text.split("], [").take(3).collect::<Vec<_>>().join("], [") + "]</answer>"
                }
                _ => text = "<think><plan>Ego should stop.</plan></think>\n<answer>".into(),
            }
            PlanPrediction::from_completion(&s.token, text, 1, grid.num_cells() as usize)
        })
        .collect();
    let report = score_predictions(&set, "test", predictions, true).unwrap();
    assert_eq!(report.rates.scenes, 12);
    assert_eq!(
        (
            report.rates.parsed,
            report.rates.padded,
            report.rates.unparseable
        ),
        (4, 4, 4)
    );
    // The written trajectory file, scored as `pdm score --allow-missing --failed-as-zero` does.
    let lines = parse_trajectories(&report.trajectories_jsonl(), "trajectories.jsonl").unwrap();
    assert_eq!(lines.len(), 8, "unparseable scenes have no trajectory");
    let by_token: HashMap<&str, &[Se2]> = lines
        .iter()
        .map(|l| (l.token.as_str(), l.poses.as_slice()))
        .collect();
    let scorers = scorers(&set, set.len()).unwrap();
    let lookup: Vec<Option<&[Se2]>> = set
        .split
        .samples
        .iter()
        .map(|s| by_token.get(s.token.as_str()).copied())
        .collect();
    for (version, ours) in [
        (Version::V1, &report.methods[0].pdms),
        (Version::V2, &report.methods[0].epdms),
    ] {
        let rows = score_all(&scorers, &lookup, ScoreOptions::new(version));
        assert_eq!(rows.len(), 12);
        assert_eq!(ours.failed, 4);
        // Each column's mean summed here from the file's rows: a scored row its field, a failed
        // (unparseable) row 0; EC has no row (single frames, no previous frame).
        let field = |r: &Row, col: &str| -> Option<f64> {
            let Row::Scored(s) = r else {
                return (col != "ec").then_some(0.0);
            };
            let v = &s.scores;
            Some(match col {
                "nc" => v.nc,
                "dac" => v.dac,
                "ddc" => v.ddc,
                "tlc" => v.tlc,
                "ep" => v.ep,
                "ttc" => v.ttc,
                "lk" => v.lk,
                "hc" | "comfort" => v.comfort,
                "ec" => return s.ec,
                "pdms" | "epdms" => s.score,
                _ => panic!("column {col}"),
            })
        };
        let cols: &[&str] = match version {
            Version::V1 => &["nc", "dac", "ddc", "ttc", "comfort", "ep", "pdms"],
            Version::V2 => &[
                "nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "ec", "epdms",
            ],
        };
        assert_eq!(ours.means.len(), cols.len(), "{version:?}");
        for (&col, &(name, mean, n)) in cols.iter().zip(&ours.means) {
            assert_eq!(name, col);
            let vals: Vec<f64> = rows.iter().filter_map(|r| field(r, col)).collect();
            if col == "ec" {
                assert!(
                    vals.is_empty() && n == 0 && mean.is_nan(),
                    "ec {mean} n {n}"
                );
                continue;
            }
            assert_eq!(n, 12, "{version:?} {col}: every scene counts");
            let want = vals.iter().sum::<f64>() / 12.0;
            assert!(
                (mean - want).abs() <= 1e-12,
                "{version:?} {col}: table {mean}, rows {want}"
            );
        }
        // A table where the failed rows count nothing would differ: the 0s pull the mean down.
        let scored: Vec<f64> = rows
            .iter()
            .filter(|r| matches!(r, Row::Scored(_)))
            .filter_map(|r| field(r, cols[cols.len() - 1]))
            .collect();
        let skipping = scored.iter().sum::<f64>() / scored.len() as f64;
        assert!(ours.mean_of(cols[cols.len() - 1]) < skipping, "{version:?}");
    }
    // The human row is the logged future: it beats constant velocity, and the tables say so.
    let epdms = |m: usize| {
        report.methods[m]
            .epdms
            .means
            .iter()
            .find(|c| c.0 == "epdms")
            .unwrap()
            .1
    };
    assert_eq!(report.methods[1].label, "Human");
    assert!(
        epdms(1) > epdms(2),
        "human {} vs constant velocity {}",
        epdms(1),
        epdms(2)
    );
    let text = report.epdms_text();
    assert!(
        text.contains("4 unparseable (counted as 0 in every column)"),
        "{text}"
    );
}

/// Extended comfort with an unparseable frame in a log: both pairs the frame is in score EC 0
/// (the failed frame's row and the next frame's, whose EPDMS then takes that 0); NAVSIM's
/// skipping means leave both pairs out.
#[test]
fn plan_eval_scores_a_pair_with_an_unparseable_frame_ec_0() {
    let tmp = tempfile::tempdir().unwrap();
    write_scenes(tmp.path(), "navtest", generate_log(7, 4, SMALL));
    let set = PlanSet::read(tmp.path(), "navtest").unwrap();
    // Every frame drives its logged future, except frame 1 (unparseable).
    let predictions: Vec<PlanPrediction> = (0..set.len())
        .map(|i| {
            let s = set.sample(i);
            let grid = PatchGrid::for_image(s.image_width, s.image_height).unwrap();
            let text = match i {
                1 => "<think><plan>Ego should stop.</plan></think>\n<answer>".to_string(),
                _ => plan_completion(s, &grid, Variant::FocusDrive)
                    .unwrap()
                    .text(),
            };
            PlanPrediction::from_completion(&s.token, text, 1, grid.num_cells() as usize)
        })
        .collect();
    let report = score_predictions(&set, "test", predictions, false).unwrap();
    assert_eq!(report.rates.unparseable, 1);
    let scored = |i: usize| match &report.v2[i] {
        Row::Scored(r) => r.as_ref(),
        other => panic!("frame {i}: {other:?}"),
    };
    let (f0, f2, f3) = (scored(0), scored(2), scored(3));
    assert!(matches!(report.v2[1], Row::Failed { paired: true, .. }));
    assert!(
        f0.ec.is_none() && !f0.previous_failed,
        "frame 0 has no pair"
    );
    assert!(f2.ec.is_none() && f2.previous_failed);
    let ec3 = f3.ec.expect("frames 2 and 3 are both scored");
    assert!(!f3.previous_failed);
    // Frame 2's EPDMS with EC 0, from its sub-scores: NC·DAC·DDC·TLC·(5 EP + 5 TTC + 2 LK + 2 HC + 2·0)/16.
    let v = &f2.scores;
    let weighted = 5.0 * v.ep + 5.0 * v.ttc + 2.0 * v.lk + 2.0 * v.comfort;
    let multiplier = v.nc * v.dac * v.ddc * v.tlc;
    assert!(
        (f2.score - multiplier * weighted / 14.0).abs() <= 1e-12,
        "the row stays as scored"
    );
    let f2_zero = multiplier * weighted / 16.0;
    let table = &report.methods[0].epdms;
    let col =
        |t: &focusdrive_pdm::dataset::Summary, c: &str| *t.means.iter().find(|m| m.0 == c).unwrap();
    let (_, ec, n) = col(table, "ec");
    assert_eq!(n, 3, "frames 1, 2 and 3 have a previous frame");
    assert!(
        (ec - ec3 / 3.0).abs() <= 1e-12,
        "EC {ec}, pairs 0, 0, {ec3}"
    );
    let (_, epdms, n) = col(table, "epdms");
    assert_eq!(n, 4);
    let want = (f0.score + 0.0 + f2_zero + f3.score) / 4.0;
    assert!((epdms - want).abs() <= 1e-12, "EPDMS {epdms}, rows {want}");
    let per_scene = report.per_scene(Version::V2, "epdms");
    assert_eq!(per_scene, [f0.score, 0.0, f2_zero, f3.score]);
    let per_scene_ec = report.per_scene(Version::V2, "ec");
    assert!(per_scene_ec[0].is_nan());
    assert_eq!(per_scene_ec[1..], [0.0, 0.0, ec3]);
    // NAVSIM's means (`pdm score --allow-missing`) leave the failed frame and its pairs out.
    let navsim = summarize(&report.v2, Version::V2);
    assert_eq!(col(&navsim, "ec"), ("ec", ec3, 1));
    let (_, epdms, n) = col(&navsim, "epdms");
    assert_eq!(n, 3);
    assert!((epdms - (f0.score + f2.score + f3.score) / 3.0).abs() <= 1e-12);
}

/// Per-scene focus counts: every span of a parsed completion counts, an unparseable one
/// counts none, and scenes with several spans are counted apart.
#[test]
fn plan_eval_counts_focus_spans_per_scene() {
    let span = |d: &str, j: u32| format!("<focus>Ego should focus on the {d} <|VRT_{j}|>.</focus>");
    let answer = "<plan>Ego should stop.</plan></think>\n<answer>[1.00, 0.00, 0.00]</answer>";
    let texts = [
        format!("<think>{answer}"),
        format!("<think>{}{answer}", span("bus", 3)),
        format!(
            "<think>{}{}{answer}",
            span("bus", 3),
            span("red traffic light", 7)
        ),
        format!(
            "<think>{}{}{}{answer}",
            span("bus", 3),
            span("cyclist", 1),
            span("car", 2)
        ),
        format!("<think>{}{}<plan>no answer", span("bus", 3), span("car", 2)),
    ];
    let predictions: Vec<PlanPrediction> = texts
        .iter()
        .enumerate()
        .map(|(i, t)| PlanPrediction::from_completion(&format!("t{i}"), t.clone(), 1, 8))
        .collect();
    let counts: Vec<usize> = predictions.iter().map(|p| p.focus_count()).collect();
    assert_eq!(counts, [0, 1, 2, 3, 0]);
    let r = focusdrive_train::plan::Rates::of(&predictions);
    assert_eq!((r.scenes, r.focus, r.foci, r.multi_focus), (5, 3, 6, 2));
    assert!((r.mean_foci() - 1.2).abs() < 1e-12);
    assert!((r.focus_rate() - 0.6).abs() < 1e-12);
}
