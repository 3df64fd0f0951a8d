//! The report's `grpo.png` on constructed results, checked by pixel counts on the drawing
//! crate's layout: per GRPO stage a row of three panels — the sampled reward per step, one line
//! per seed, over the SFT model's greedy PDMS dashed at its row; each seed's navtest EPDMS and
//! PDMS, SFT beside RFT, as bars whose heights are the scores.

use super::common::model_row;
use focusdrive_draw::chart::{pixels_per_row, plot_area, INK, PALETTE, PANEL_H, PANEL_W};
use focusdrive_experiment::claims::rows;
use focusdrive_experiment::{write_report, GrpoTrace, PlanScores, Recipe, Report, SeedResult};
use image::RgbImage;

/// A model row scoring `epdms` and `pdms` on each of 4 navtest scenes, with the greedy PDMS
/// `train_pdms` on training scenes.
fn row(name: &str, epdms: f64, pdms: f64, train_pdms: Option<f64>) -> PlanScores {
    model_row(name, vec![pdms; 4], vec![epdms; 4], train_pdms)
}

/// Seed `seed` with FocusDrive's SFT and RFT rows (`(EPDMS, PDMS)` each) and a GRPO trace of
/// 20 steps of sampled reward `reward(k)`.
fn seed(seed: u64, sft: (f64, f64), rft: (f64, f64), reward: fn(f64) -> f64) -> SeedResult {
    SeedResult {
        seed,
        test_scenes: 4,
        gaze: None,
        plans: vec![
            row(rows::FOCUSDRIVE_SFT, sft.0, sft.1, Some(0.25)),
            row(rows::FOCUSDRIVE_RFT, rft.0, rft.1, Some(0.3)),
        ],
        grpo: vec![GrpoTrace {
            row: rows::FOCUSDRIVE_RFT.into(),
            steps: 20,
            reward: (0..20).map(|k| reward(f64::from(k) / 19.0)).collect(),
            parse_rate: vec![1.0; 20],
            focus_rate: vec![0.5; 20],
            skipped: vec![0.0; 20],
            kl: vec![0.01; 20],
        }],
        seconds: Default::default(),
    }
}

/// The heights (pixels) of the bars of `colour` in the plot area `area`, left to right: one
/// per run of columns holding the colour, measured in its second column (clear of the
/// whisker in the middle).
fn bar_heights(img: &RgbImage, area: (f64, f64, f64, f64), colour: [u8; 3]) -> Vec<usize> {
    let (x0, y0, x1, y1) = (
        area.0 as u32 + 1,
        area.1 as u32 + 1,
        area.2 as u32,
        area.3 as u32,
    );
    let height = |x: u32| {
        (y0..y1)
            .filter(|&y| img.get_pixel(x, y).0 == colour)
            .count()
    };
    let mut heights = Vec::new();
    let mut x = x0;
    while x < x1 {
        if height(x) > 0 {
            heights.push(height(x + 1));
            while x < x1 && height(x) > 0 {
                x += 1;
            }
        }
        x += 1;
    }
    heights
}

#[test]
fn grpo_png_draws_each_seeds_reward_over_the_sft_level_and_its_navtest_scores() {
    let mut recipe = Recipe::demo();
    if let Some(p) = &mut recipe.plan {
        p.planners.retain(|s| s.row == rows::FOCUSDRIVE_SFT);
        assert!(
            p.planners.len() == 1 && p.planners[0].grpo,
            "{:?}",
            p.planners
        );
    }
    // Seed 3 gains on EPDMS and loses on PDMS, seed 4 the other way round; the rewards
    // rise from 0 to 1 and fall from 1 to 0.
    let results = vec![
        seed(3, (0.5, 0.6), (0.8, 0.3), |t| t),
        seed(4, (0.7, 0.9), (0.4, 0.6), |t| 1.0 - t),
    ];
    let report = Report::new(&recipe, results, 0.0);
    let tmp = tempfile::tempdir().unwrap();
    write_report(&report, tmp.path()).unwrap();
    let img = image::open(tmp.path().join("grpo.png")).unwrap().to_rgb8();
    // One GRPO stage: one row of three panels.
    assert_eq!(img.dimensions(), (3 * PANEL_W, PANEL_H));
    let area = |i: usize| plot_area(3, 3, i);
    // The reward panel: both seeds' lines, and the SFT greedy PDMS (0.25 on both seeds)
    // dashed a quarter of the way up the rewards' range 0 … 1.
    for colour in [PALETTE[0], PALETTE[1]] {
        let drawn: usize = pixels_per_row(&img, area(0), colour).iter().sum();
        assert!(drawn > 100, "a seed's reward line: {drawn} pixels");
    }
    let (x0, y0, x1, y1) = area(0);
    let want = (y1 - 0.25 * (y1 - y0)) as usize - (y0 as usize + 1);
    let dashed: Vec<usize> = pixels_per_row(&img, area(0), INK)
        .iter()
        .enumerate()
        .filter(|(_, &n)| n * 2 >= (x1 - x0) as usize)
        .map(|(r, _)| r)
        .collect();
    assert!(
        !dashed.is_empty() && dashed.iter().all(|r| r.abs_diff(want) <= 1),
        "dashed rows {dashed:?}, want {want}"
    );
    // The navtest panels: bars SFT (the palette's fifth colour), RFT (its sixth) per seed in
    // seed order,
    // heights in proportion to the scores (the range runs from 0 to the highest score).
    for (panel, scores) in [(1, [0.5, 0.8, 0.7, 0.4]), (2, [0.6, 0.3, 0.9, 0.6])] {
        let sft = bar_heights(&img, area(panel), PALETTE[4]);
        let rft = bar_heights(&img, area(panel), PALETTE[5]);
        assert_eq!(
            (sft.len(), rft.len()),
            (2, 2),
            "panel {panel}: {sft:?} {rft:?}"
        );
        let drawn = [sft[0], rft[0], sft[1], rft[1]];
        let top = scores.iter().copied().fold(0.0, f64::max);
        let full = y1 - y0;
        for (h, s) in drawn.iter().zip(scores) {
            let want = s / top * full;
            assert!(
                (*h as f64 - want).abs() <= 3.0,
                "panel {panel}: bar heights {drawn:?}, scores {scores:?} (full {full})"
            );
        }
    }
}
