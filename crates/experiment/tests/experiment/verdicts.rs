//! The claims' verdicts on constructed results: a clear gain holds, a clear loss is reversed,
//! a difference within the scenes' noise is not resolved; a claim whose rows a recipe lacks is
//! left out.

use super::common::model_row;
use focusdrive_experiment::claims::{rows, Metric, Verdict};
use focusdrive_experiment::{PlanScores, Recipe, Report, SeedResult};

/// A model row whose per-scene scores are `base[i] + shift`.
fn row(name: &str, base: &[f64], shift: f64) -> PlanScores {
    let per: Vec<f64> = base.iter().map(|b| (b + shift).clamp(0.0, 1.0)).collect();
    model_row(name, per.clone(), per, None)
}

/// Scene scores with a spread (a fixed pseudo-random pattern in [0.3, 0.9]).
fn scenes(seed: u64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| 0.3 + 0.6 * (((i as u64 * 7919 + seed * 104_729) % 1000) as f64 / 1000.0))
        .collect()
}

/// Noise of ±0.2 that averages to ~0 over the scenes.
fn noise(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| if i % 2 == 0 { 0.2 } else { -0.2 })
        .collect()
}

fn seed(seed: u64, plans: Vec<PlanScores>) -> SeedResult {
    SeedResult {
        seed,
        test_scenes: plans[0].per_scene_pdms.len(),
        gaze: None,
        plans,
        grpo: Vec::new(),
        seconds: Default::default(),
    }
}

fn verdict_of(report: &Report, claim: &str, metric: Metric) -> Verdict {
    report
        .claims
        .iter()
        .find(|c| c.spec.claim.starts_with(claim) && c.spec.metric == metric)
        .unwrap_or_else(|| panic!("no claim `{claim}` in {:?}", report.claims))
        .verdict
}

#[test]
fn a_clear_gain_holds_a_clear_loss_is_reversed_and_noise_is_not_resolved() {
    let n = 60;
    let results: Vec<SeedResult> = (0..3)
        .map(|s| {
            let base = scenes(s, n);
            // RFT − SFT for FocusDrive: +0.001 + noise, not resolved.
            let fd_rft: Vec<f64> = base
                .iter()
                .zip(noise(n))
                .map(|(b, e)| b + 0.06 + 0.001 + e)
                .collect();
            let mut fd_rft_row = row(rows::FOCUSDRIVE_RFT, &fd_rft, 0.0);
            fd_rft_row.per_scene_pdms = fd_rft.clone();
            fd_rft_row.per_scene_epdms = fd_rft;
            seed(
                s,
                vec![
                    row(rows::TEXT_COT_SFT, &base, 0.0),
                    // FocusDrive SFT is 0.06 above text CoT on every scene: holds.
                    row(rows::FOCUSDRIVE_SFT, &base, 0.06),
                    // text CoT RFT is 0.05 below its SFT on every scene: reversed.
                    row(rows::TEXT_COT_RFT, &base, -0.05),
                    fd_rft_row,
                ],
            )
        })
        .collect();
    let report = Report::new(&Recipe::demo(), results, 0.0);
    for metric in [Metric::Pdms, Metric::Epdms] {
        assert_eq!(
            verdict_of(&report, "FocusDrive > text CoT (SFT", metric),
            Verdict::Holds
        );
        assert_eq!(
            verdict_of(&report, "RFT > SFT, text CoT", metric),
            Verdict::Reversed
        );
        assert_eq!(
            verdict_of(&report, "RFT > SFT, FocusDrive", metric),
            Verdict::NotResolved
        );
    }
    // The Table 5 claims need rows this recipe's results lack: left out, not guessed.
    assert!(report
        .claims
        .iter()
        .all(|c| !c.spec.claim.contains("Table 5")));
    let gain = report
        .claims
        .iter()
        .find(|c| c.spec.claim.starts_with("FocusDrive > text CoT (SFT"))
        .expect("claim");
    assert!((gain.ours.mean - 0.06).abs() < 1e-9, "{:?}", gain.ours);
    let md = report.markdown();
    assert!(
        md.contains("| **holds** |") && md.contains("| **reversed** |"),
        "{md}"
    );
    assert!(md.contains("| **not resolved** |"), "{md}");
}
