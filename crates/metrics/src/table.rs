//! Dataset means for people and programs: the text table (the paper's Table 1 layout) that
//! `eval gaze`, `gaze eval` and the demo print, and its JSON.
//!
//! What it is: one row per group, then `All`; six means with 4 decimals, `–` for a mean that
//! is undefined, and under a row the metrics whose NaN values were left out of the mean and
//! those without any value, with the reason ([`MeanReport::undefined`]). The JSON of a row is
//! the [`MeanReport`] (an undefined mean is `null`) with an `undefined` object of reasons
//! when there is one.
//! What it is not: the means themselves ([`crate::DatasetMeans`]).

use crate::aggregate::METRICS;
use crate::MeanReport;
use serde_json::{Map, Value};
use std::fmt::Write as _;

/// What an undefined mean shows in the table.
pub const UNDEFINED: &str = "–";

fn cell(v: f64, width: usize) -> String {
    if v.is_nan() {
        format!("{UNDEFINED:>width$}")
    } else {
        format!("{v:>width$.4}")
    }
}

/// The text table of `rows` (group name, means), one line per row plus note lines.
pub fn render_table(rows: &[(String, MeanReport)]) -> String {
    let width = rows.iter().map(|(n, _)| n.len()).max().unwrap_or(5).max(5);
    let mut out = format!(
        "{:<width$} {:>6} {:>8} {:>7} {:>7} {:>7} {:>7} {:>7}\n",
        "group", "n", "KLdiv↓", "CC↑", "SIM↑", "AUC-J↑", "AUC-B↑", "NSS↑"
    );
    for (name, r) in rows {
        let _ = writeln!(
            out,
            "{name:<width$} {:>6} {} {} {} {} {} {}",
            r.count,
            cell(r.kld, 8),
            cell(r.cc, 7),
            cell(r.sim, 7),
            cell(r.auc_j, 7),
            cell(r.auc_b, 7),
            cell(r.nss, 7)
        );
        let undefined = r.undefined();
        let skipped: Vec<String> = METRICS
            .iter()
            .filter_map(|&(key, label)| {
                let (_, n) = r.metric(key)?;
                (n > 0 && !undefined.iter().any(|(k, _)| *k == key)).then(|| format!("{label} {n}"))
            })
            .collect();
        if !skipped.is_empty() {
            let _ = writeln!(
                out,
                "{:<width$}   (NaN, left out of the mean: {})",
                "",
                skipped.join(", ")
            );
        }
        if r.count == 0 {
            let _ = writeln!(out, "{:<width$}   ({UNDEFINED}: no pairs to average)", "");
        } else {
            for (key, why) in &undefined {
                let label = METRICS
                    .iter()
                    .find(|(k, _)| k == key)
                    .map_or(*key, |(_, l)| *l);
                let _ = writeln!(out, "{:<width$}   ({UNDEFINED} {label}: {why})", "");
            }
        }
    }
    out
}

/// The JSON of one row: the report's fields (`null` for an undefined mean), plus
/// `"undefined": {metric: reason}` when a mean is undefined.
pub fn report_json(r: &MeanReport) -> Value {
    // A struct of numbers always serialises (NaN as null).
    let mut v = serde_json::to_value(r).unwrap_or(Value::Null);
    let undefined = r.undefined();
    if let (Value::Object(m), false) = (&mut v, undefined.is_empty()) {
        let reasons: Map<String, Value> = undefined
            .into_iter()
            .map(|(k, why)| (k.to_string(), Value::String(why)))
            .collect();
        m.insert("undefined".into(), Value::Object(reasons));
    }
    v
}

/// The JSON object of `rows`: group name → [`report_json`].
pub fn rows_json(rows: &[(String, MeanReport)]) -> Value {
    Value::Object(
        rows.iter()
            .map(|(n, r)| (n.clone(), report_json(r)))
            .collect(),
    )
}

/// One JSON line per scored map (`--per-map`): its key, group and the six values (`null` where
/// a value was skipped), in the order given.
pub fn per_map_jsonl<'a>(
    maps: impl IntoIterator<Item = (&'a str, &'a str, &'a crate::Scores)>,
) -> String {
    let mut lines = String::new();
    for (key, group, s) in maps {
        let row = serde_json::json!({"key": key, "group": group, "kld": s.kld, "cc": s.cc,
            "sim": s.sim, "auc_j": s.auc_j, "auc_b": s.auc_b, "nss": s.nss});
        lines.push_str(&row.to_string());
        lines.push('\n');
    }
    lines
}
