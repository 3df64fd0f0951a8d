//! Statistics of a reviewed split: the paper's App. A.3.1 figures and inter-annotator agreement.
//!
//! What it is: from the store alone — the share of scenes with an accepted focus (13.1 % of
//! Navtrain in the paper), the category distribution in the layout of Table 6 (all six
//! categories, shares of the accepted labels, two decimals), the share of labels from
//! risk versus traffic-control candidates (37.0 / 63.0 % in the paper; model proposals and
//! locations marked without a candidate are their own rows), the share of annotated plans
//! that decelerate (89.2 %: the recorded future's meta-action is *slow down* or *stop*),
//! and, over scenes whose two passes were both decided, Cohen's κ on accept / reject, κ on
//! the category where both accepted, and the median distance in cells between the two
//! selected cells. κ is scikit-learn's `cohen_kappa_score` (unweighted), NaN when the
//! chance agreement is 1 (both annotators used one label); medians are NumPy's (the mean of
//! the middle two for an even count); both are checked against those libraries
//! (`tools/golden/agreement.py`).
//! What it is not: the rendering of the chart (see [`crate::chart`]).

use crate::error::AnnotateError;
use crate::screen::Source;
use crate::store::{ItemState, ItemStatus, Store};
use focusdrive_data::sample::FocusCategory;
use focusdrive_format::SpeedAction;
use serde::Serialize;
use std::fmt::Write as _;

/// Key of labels whose location was marked without a candidate.
pub const ANNOTATOR_SOURCE: &str = "annotator";

/// A count and its share of a whole.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Share {
    /// Stable key (`traffic_light`, `risk`, …).
    pub key: String,
    /// Printed name.
    pub label: String,
    /// Count.
    pub count: usize,
    /// Percentage of the whole; `None` when the whole is empty.
    pub percent: Option<f64>,
}

fn share(key: &str, label: &str, count: usize, whole: usize) -> Share {
    Share {
        key: key.into(),
        label: label.into(),
        count,
        percent: (whole > 0).then(|| 100.0 * count as f64 / whole as f64),
    }
}

/// Inter-annotator agreement over double-reviewed scenes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Agreement {
    /// Scenes with both passes decided.
    pub pairs: usize,
    /// κ on accept / reject (`None`: no pairs; NaN as `None` in JSON too).
    pub decision_kappa: Option<f64>,
    /// Pairs where both accepted.
    pub both_accepted: usize,
    /// κ on the category over those.
    pub category_kappa: Option<f64>,
    /// Median Euclidean distance between the selected cells, in cells.
    pub median_cell_distance: Option<f64>,
}

/// The statistics of one split.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Statistics {
    /// The split.
    pub split: String,
    /// Screened samples.
    pub scenes: usize,
    /// Samples with candidates (queued for review).
    pub queued: usize,
    /// Samples with a decided pass.
    pub decided: usize,
    /// Samples with an accepted focus.
    pub annotated: Share,
    /// Category distribution of the accepted labels (Table 6 order).
    pub categories: Vec<Share>,
    /// Where the accepted labels came from.
    pub sources: Vec<Share>,
    /// Accepted labels whose recorded plan decelerates.
    pub decelerating: Share,
    /// Speed meta-actions of the accepted labels' recorded plans.
    pub speed_actions: Vec<Share>,
    /// Agreement between the two passes.
    pub agreement: Agreement,
}

/// Cohen's κ of paired labels (first annotator, second annotator), as scikit-learn
/// computes it (`1 − Σ w·C / Σ w·E` with `w = 1 − I`, `E = outer(col sums, row sums) / n`);
/// NaN when the chance agreement is 1, `None` for no pairs.
pub fn cohen_kappa<T: Ord + Clone>(pairs: &[(T, T)]) -> Option<f64> {
    if pairs.is_empty() {
        return None;
    }
    let mut labels: Vec<T> = pairs
        .iter()
        .flat_map(|(a, b)| [a.clone(), b.clone()])
        .collect();
    labels.sort();
    labels.dedup();
    let k = labels.len();
    let index = |x: &T| labels.binary_search(x).unwrap_or(0);
    let mut confusion = vec![0.0f64; k * k];
    for (x, y) in pairs {
        confusion[index(x) * k + index(y)] += 1.0;
    }
    let col: Vec<f64> = (0..k)
        .map(|j| (0..k).map(|i| confusion[i * k + j]).sum())
        .collect();
    let row: Vec<f64> = (0..k)
        .map(|i| (0..k).map(|j| confusion[i * k + j]).sum())
        .collect();
    let n: f64 = col.iter().sum();
    let (mut observed, mut expected) = (0.0, 0.0);
    for i in 0..k {
        for j in (0..k).filter(|&j| j != i) {
            observed += confusion[i * k + j];
            expected += col[i] * row[j] / n;
        }
    }
    Some(1.0 - observed / expected)
}

/// NumPy's median (`None` for no values).
pub fn median(values: &[f64]) -> Option<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2]),
        _ => Some((v[n / 2 - 1] + v[n / 2]) / 2.0),
    }
}

/// Distance between two cells of a `cols`-wide grid, in cells.
pub fn cell_distance(a: u32, b: u32, cols: u32) -> f64 {
    let (ra, ca) = ((a / cols) as f64, (a % cols) as f64);
    let (rb, cb) = ((b / cols) as f64, (b % cols) as f64);
    (ra - rb).hypot(ca - cb)
}

fn agreement(pairs: &[(ItemState, ItemState, u32)]) -> Agreement {
    let accepted = |s: &ItemState| s.status == ItemStatus::Accepted;
    let decisions: Vec<(bool, bool)> = pairs
        .iter()
        .map(|(a, b, _)| (accepted(a), accepted(b)))
        .collect();
    let both: Vec<&(ItemState, ItemState, u32)> = pairs
        .iter()
        .filter(|(a, b, _)| accepted(a) && accepted(b))
        .collect();
    let categories: Vec<(&str, &str)> = both
        .iter()
        .map(|(a, b, _)| {
            (
                a.category.map_or("", FocusCategory::name),
                b.category.map_or("", FocusCategory::name),
            )
        })
        .collect();
    let distances: Vec<f64> = both
        .iter()
        .filter_map(|(a, b, cols)| Some(cell_distance(a.cell?, b.cell?, *cols)))
        .collect();
    let finite = |k: Option<f64>| k.filter(|x| x.is_finite());
    Agreement {
        pairs: pairs.len(),
        decision_kappa: finite(cohen_kappa(&decisions)),
        both_accepted: both.len(),
        category_kappa: finite(cohen_kappa(&categories)),
        median_cell_distance: median(&distances),
    }
}

impl Statistics {
    /// Computes the statistics of `split` from the store.
    pub fn compute(store: &Store, split: &str) -> Result<Self, AnnotateError> {
        let outcomes = store.scene_outcomes(split)?;
        let labels: Vec<_> = outcomes
            .iter()
            .filter_map(|o| o.label.as_ref().map(|l| (o, l)))
            .collect();
        let n = labels.len();
        let categories = FocusCategory::ALL
            .iter()
            .map(|c| {
                let count = labels
                    .iter()
                    .filter(|(_, l)| l.focus.category == *c)
                    .count();
                share(c.name(), c.label(), count, n)
            })
            .collect();
        let source_of = |l: &crate::store::AcceptedLabel| {
            l.focus
                .candidate
                .as_ref()
                .map_or(ANNOTATOR_SOURCE, |c| c.candidate.source.name())
        };
        let mut sources: Vec<Share> = Source::ALL
            .iter()
            .map(|s| {
                let count = labels
                    .iter()
                    .filter(|(_, l)| source_of(l) == s.name())
                    .count();
                share(s.name(), s.label(), count, n)
            })
            .collect();
        let by_annotator = labels
            .iter()
            .filter(|(_, l)| source_of(l) == ANNOTATOR_SOURCE)
            .count();
        sources.push(share(
            ANNOTATOR_SOURCE,
            "Marked by the annotator",
            by_annotator,
            n,
        ));
        let speed_of = |o: &crate::store::SceneOutcome| o.speed_action.clone().unwrap_or_default();
        let speed_actions = SpeedAction::ALL
            .iter()
            .map(|a| {
                let count = labels
                    .iter()
                    .filter(|(o, _)| speed_of(o) == a.text())
                    .count();
                share(a.text(), a.text(), count, n)
            })
            .collect();
        let slowing = [SpeedAction::SlowDown.text(), SpeedAction::Stop.text()];
        let decelerating = labels
            .iter()
            .filter(|(o, _)| slowing.contains(&speed_of(o).as_str()))
            .count();
        let pairs: Vec<(ItemState, ItemState, u32)> = store
            .reviewed_pairs(split)?
            .into_iter()
            .map(|p| (p.first, p.second, p.grid_cols))
            .collect();
        Ok(Statistics {
            split: split.into(),
            scenes: outcomes.len(),
            queued: outcomes.iter().filter(|o| o.queued).count(),
            decided: outcomes.iter().filter(|o| o.decided).count(),
            annotated: share("annotated", "Scenes with a focus label", n, outcomes.len()),
            categories,
            sources,
            decelerating: share("decelerating", "Plans that decelerate", decelerating, n),
            speed_actions,
            agreement: agreement(&pairs),
        })
    }

    /// The text report: a summary, Table 6, the sources and the agreement.
    pub fn to_text(&self) -> String {
        let pct = |s: &Share| s.percent.map_or("–".to_string(), |p| format!("{p:.2}"));
        let num = |x: Option<f64>, digits: usize| {
            x.map_or("–".to_string(), |v| format!("{v:.digits$}"))
        };
        let mut t = String::new();
        // Writing to a String cannot fail.
        let _ = writeln!(
            t,
            "Split {}: {} scenes screened, {} queued, {} decided",
            self.split, self.scenes, self.queued, self.decided
        );
        let _ = writeln!(
            t,
            "Focus annotations: {} of {} scenes ({} %)",
            self.annotated.count,
            self.scenes,
            pct(&self.annotated)
        );
        let _ = writeln!(t);
        let _ = writeln!(
            t,
            "{:<24} {:>9} {:>6}",
            "Object category", "Share (%)", "Count"
        );
        for c in &self.categories {
            let _ = writeln!(t, "{:<24} {:>9} {:>6}", c.label, pct(c), c.count);
        }
        let _ = writeln!(t);
        let _ = writeln!(
            t,
            "{:<24} {:>9} {:>6}",
            "Candidate source", "Share (%)", "Count"
        );
        for s in &self.sources {
            let _ = writeln!(t, "{:<24} {:>9} {:>6}", s.label, pct(s), s.count);
        }
        let _ = writeln!(t);
        let _ = writeln!(
            t,
            "Annotated plans that decelerate: {} of {} ({} %)",
            self.decelerating.count,
            self.annotated.count,
            pct(&self.decelerating)
        );
        let a = &self.agreement;
        let _ = writeln!(
            t,
            "Agreement over {} double-reviewed scenes: κ(accept/reject) {}, κ(category) {} over {} both accepted, median cell distance {}",
            a.pairs,
            num(a.decision_kappa, 3),
            num(a.category_kappa, 3),
            a.both_accepted,
            num(a.median_cell_distance, 2)
        );
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kappa_of_a_textbook_table() {
        // 50 items: yes/yes 20, yes/no 5, no/yes 10, no/no 15 → p_o = 0.7, p_e = 0.5, κ = 0.4.
        let mut pairs = Vec::new();
        for (x, y, n) in [(1, 1, 20), (1, 0, 5), (0, 1, 10), (0, 0, 15)] {
            pairs.extend(std::iter::repeat_n((x, y), n));
        }
        let k = cohen_kappa(&pairs).expect("pairs");
        assert!((k - 0.4).abs() < 1e-12, "{k}");
        assert!(cohen_kappa(&[(1, 1), (1, 1)]).expect("pairs").is_nan());
        assert_eq!(cohen_kappa::<u8>(&[]), None);
    }

    #[test]
    fn medians_and_cell_distances() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(&[]), None);
        // Cells 0 and 63 of a 60-wide grid: one row down, three columns right.
        assert!((cell_distance(0, 63, 60) - 10f64.sqrt()).abs() < 1e-12);
    }
}
