//! `curves.png` of a GRPO log ([`write_curves_with`]): one panel per logged curve in
//! [`GRPO_CURVES`]' order after the loss, each drawing its own line; the SFT reference level
//! dashed at its row on the reward panels only; the moving mean drawn over the raw line and
//! unlike it. Checked by pixel counts on the drawing crate's known layout.

use focusdrive_draw::chart::{
    pixels_per_row, plot_area, raw_shade, INK, PALETTE, PANEL_H, PANEL_W,
};
use focusdrive_train::runs::{grpo_references, write_curves_with, GRPO_CURVES};
use focusdrive_train::LogEntry;
use std::collections::BTreeMap;

/// 30 steps of a GRPO-like log with three of [`GRPO_CURVES`]' values: `reward` a zig-zag
/// between 0 and 1, `parsed_reward` the same shifted by a step with every fifth step null
/// (NaN), `entropy` a ramp from 2 to 3.
fn history() -> Vec<LogEntry> {
    (1..=30u64)
        .map(|step| {
            let zig = (step % 2) as f64;
            let extra = BTreeMap::from([
                ("reward".to_string(), zig),
                (
                    "parsed_reward".to_string(),
                    if step % 5 == 0 { f64::NAN } else { 1.0 - zig },
                ),
                ("entropy".to_string(), 2.0 + step as f64 / 30.0),
            ]);
            LogEntry {
                step,
                epoch: 0,
                loss: 1.0 / step as f64,
                lr: 1e-5,
                grad_norm: 0.5,
                extra,
            }
        })
        .collect()
}

#[test]
fn curves_have_a_panel_per_logged_value_the_reference_at_its_row_and_a_moving_mean() {
    let tmp = tempfile::tempdir().unwrap();
    let path = write_curves_with(
        tmp.path(),
        &history(),
        &GRPO_CURVES,
        &grpo_references(Some(0.25)),
    )
    .unwrap();
    assert_eq!(path, tmp.path().join("curves.png"));
    let img = image::open(&path).unwrap().to_rgb8();
    // loss, reward, parsed_reward, entropy (the curves the log has): two rows of two.
    let names = ["loss", "reward", "parsed_reward", "entropy"];
    assert_eq!(img.dimensions(), (2 * PANEL_W, 2 * PANEL_H));
    let area = |i: usize| plot_area(names.len(), 2, i);
    let count =
        |i: usize, colour: [u8; 3]| -> usize { pixels_per_row(&img, area(i), colour).iter().sum() };
    for (i, name) in names.iter().enumerate() {
        // Each panel draws its own line in its colour, and no other panel's.
        assert!(count(i, PALETTE[i]) > 50, "{name}: its line");
        for j in (0..names.len()).filter(|&j| j != i) {
            assert_eq!(count(i, PALETTE[j]), 0, "{name}: {}'s colour", names[j]);
        }
    }
    // The reference 0.25 on the reward panels, whose values span 0 … 1: a dashed row a
    // quarter of the way up, inked over at least half its width; none on the others.
    let dashed_rows = |i: usize| -> Vec<usize> {
        let (x0, _, x1, _) = area(i);
        let width = (x1 - x0) as usize;
        pixels_per_row(&img, area(i), INK)
            .iter()
            .enumerate()
            .filter(|(_, &n)| n * 2 >= width)
            .map(|(r, _)| r)
            .collect()
    };
    for i in [1, 2] {
        let (_, y0, _, y1) = area(i);
        let want = (y1 - 0.25 * (y1 - y0)) as usize - (y0 as usize + 1);
        let rows = dashed_rows(i);
        assert!(
            !rows.is_empty() && rows.iter().all(|r| r.abs_diff(want) <= 1),
            "{}: dashed rows {rows:?}, want {want}",
            names[i]
        );
    }
    for i in [0, 3] {
        assert_eq!(dashed_rows(i), Vec::<usize>::new(), "{}", names[i]);
    }
    // The reward's raw zig-zag (its raw shade) reaches the top and bottom tenth of the plot
    // area; its moving mean (the line colour) stays out of both quarters.
    let raw = pixels_per_row(&img, area(1), raw_shade(PALETTE[1]));
    let mean = pixels_per_row(&img, area(1), PALETTE[1]);
    let h = raw.len();
    let sum = |v: &[usize]| v.iter().sum::<usize>();
    assert!(
        sum(&raw[..h / 10]) > 0 && sum(&raw[h - h / 10..]) > 0,
        "raw line"
    );
    assert!(sum(&mean[h / 4..h - h / 4]) > 50, "moving mean drawn");
    assert_eq!(
        sum(&mean[..h / 4]) + sum(&mean[h - h / 4..]),
        0,
        "moving mean"
    );
}

/// Without a finite SFT level there are no reference levels.
#[test]
fn no_reference_without_a_finite_sft_level() {
    assert!(grpo_references(None).is_empty());
    assert!(grpo_references(Some(f64::NAN)).is_empty());
    let refs = grpo_references(Some(0.7));
    let metrics: Vec<&str> = refs.iter().map(|r| r.metric).collect();
    assert_eq!(metrics, ["reward", "parsed_reward"]);
    assert!(refs.iter().all(|r| r.level == 0.7));
}
