//! Parsing completions back into focus, plan and waypoints.
//!
//! What it is: a reader that takes *any* text (model samples included) and never panics.
//! It extracts the focus description and its target (a `<|VRT_n|>` reference or Text-2D
//! coordinates) — every `<focus>` span of the reasoning, in order, for multi-focus; the
//! first is the single-focus variants' focus, read exactly as before — the plan sentence and
//! the `<answer>` waypoints. As the paper's GRPO reward
//! does (App. A.3.3, "trajectory parsing pads incomplete tails when at least one waypoint is
//! available"), a short answer is padded to 8 waypoints; we pad by repeating the last
//! waypoint read (the paper does not say how; holding the last pose is the choice that
//! invents no motion). Waypoints are read in order from the start of the answer up to the
//! first group that is not three finite numbers; more than 8 are cut to 8.
//! What it is not: a validator of the paper's formatting rules (2 decimals are not enforced
//! on reading).

use crate::completion::{FocusTarget, WarmupObject};
use crate::error::FormatError;
use crate::vrt::find_vrt;
use crate::waypoint::{Waypoint, NUM_WAYPOINTS};
use serde::{Deserialize, Serialize};

/// A focus span as read (its target may be missing in a malformed sample).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParsedFocus {
    /// The object description (without "Ego should focus on the" and the target).
    pub description: String,
    /// The reference or Text-2D location, when one could be read.
    pub target: Option<FocusTarget>,
}

/// A planning completion as read.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParsedCompletion {
    /// The (first) focus span, when present.
    pub focus: Option<ParsedFocus>,
    /// The focus spans after the first, in order (multi-focus; empty, and then not
    /// serialised, for a completion with at most one span).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra_foci: Vec<ParsedFocus>,
    /// The plan text inside `<plan>…</plan>`, when present.
    pub plan: Option<String>,
    /// Exactly [`NUM_WAYPOINTS`] ego-frame waypoints (padded).
    pub waypoints: Vec<Waypoint>,
    /// How many waypoints were read before padding (1..=8).
    pub read: usize,
}

impl ParsedCompletion {
    /// How many focus spans were read (0 without a focus).
    pub fn focus_count(&self) -> usize {
        usize::from(self.focus.is_some()) + self.extra_foci.len()
    }
}

/// The text between `open` and the following `close` (or the end of `text` when unclosed).
fn span<'a>(text: &'a str, open: &str, close: &str) -> Option<&'a str> {
    let start = text.find(open)? + open.len();
    let rest = &text[start..];
    Some(rest.find(close).map_or(rest, |end| &rest[..end]))
}

/// Reads a focus span from `text` (a whole completion or just the span): the first one.
pub fn parse_focus(text: &str) -> Option<ParsedFocus> {
    span(text, "<focus>", "</focus>").map(focus_body)
}

/// Reads every focus span of `text`, in order. A span runs from `<focus>` to the next
/// `</focus>` (an unclosed one to the end of `text`, and it is the last), and stops at a
/// `<plan>` inside it.
pub fn parse_foci(text: &str) -> Vec<ParsedFocus> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(open) = rest.find("<focus>") {
        let after = &rest[open + "<focus>".len()..];
        let (inner, next) = match after.find("</focus>") {
            Some(end) => (&after[..end], &after[end + "</focus>".len()..]),
            None => (after, ""),
        };
        out.push(focus_body(inner));
        rest = next;
    }
    out
}

/// The focus of one span's inner text.
fn focus_body(inner: &str) -> ParsedFocus {
    let inner = inner.split("<plan>").next().unwrap_or(inner).trim();
    let body = inner
        .strip_prefix("Ego should focus on the ")
        .or_else(|| inner.strip_prefix("Ego should focus on "))
        .unwrap_or(inner);
    if let Some((start, _, n)) = find_vrt(body) {
        return ParsedFocus {
            description: body[..start].trim().to_string(),
            target: Some(FocusTarget::Reference(n)),
        };
    }
    if let Some(at) = body.rfind(" at (") {
        let coords = &body[at + 5..];
        let coords = coords.split(')').next().unwrap_or(coords);
        let mut it = coords.split(',').map(|s| s.trim().parse::<f64>());
        if let (Some(Ok(x)), Some(Ok(y)), None) = (it.next(), it.next(), it.next()) {
            if x.is_finite() && y.is_finite() {
                return ParsedFocus {
                    description: body[..at].trim().to_string(),
                    target: Some(FocusTarget::Text2D { x, y }),
                };
            }
        }
    }
    ParsedFocus {
        description: body.trim_end_matches('.').trim().to_string(),
        target: None,
    }
}

/// Reads the waypoints of an answer payload, in order, up to the first malformed group.
pub fn parse_waypoints(answer: &str) -> Vec<Waypoint> {
    let mut out = Vec::new();
    let mut rest = answer;
    while out.len() < NUM_WAYPOINTS {
        let Some(open) = rest.find('[') else { break };
        let after = &rest[open + 1..];
        let Some(close) = after.find(']') else { break };
        let group = &after[..close];
        let nums: Vec<Option<f64>> = group
            .split(',')
            .map(|s| s.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
            .collect();
        match nums.as_slice() {
            [Some(x), Some(y), Some(h)] => out.push(Waypoint::new(*x, *y, *h)),
            _ => break,
        }
        rest = &after[close + 1..];
    }
    out
}

/// Reads a planning completion (also the Text-2D and text-CoT variants).
pub fn parse_planning(text: &str) -> Result<ParsedCompletion, FormatError> {
    let answer = span(text, "<answer>", "</answer>").ok_or(FormatError::MissingAnswer)?;
    let mut waypoints = parse_waypoints(answer);
    let read = waypoints.len();
    let Some(&last) = waypoints.last() else {
        return Err(FormatError::NoWaypoint {
            answer: answer.chars().take(120).collect(),
        });
    };
    waypoints.resize(NUM_WAYPOINTS, last);
    let reasoning = text.split("<answer>").next().unwrap_or(text);
    let mut foci = parse_foci(reasoning).into_iter();
    Ok(ParsedCompletion {
        focus: foci.next(),
        extra_foci: foci.collect(),
        plan: span(reasoning, "<plan>", "</plan>").map(|p| p.trim().to_string()),
        waypoints,
        read,
    })
}

/// Reads a warm-up completion (`There is a {description}, {relative position} <|VRT_k|>.` …).
///
/// Objects whose text does not follow the pattern are skipped.
pub fn parse_warmup(text: &str) -> Vec<WarmupObject> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some((start, len, reference)) = find_vrt(rest) {
        let seg = rest[..start].trim();
        let seg = seg
            .rfind("There is a ")
            .map_or(seg, |i| &seg[i + "There is a ".len()..]);
        if let Some((description, relative_position)) = seg.split_once(", ") {
            out.push(WarmupObject {
                description: description.trim().to_string(),
                relative_position: relative_position.trim().to_string(),
                reference,
            });
        }
        rest = &rest[start + len..];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pads_incomplete_tail() {
        let p = parse_planning("<think><plan>Ego should stop.</plan></think>\n<answer>[1.00, 0.00, 0.00], [2.00, 0.10, 0.01], [3.0").expect("two waypoints");
        assert_eq!(p.read, 2);
        assert_eq!(p.waypoints.len(), 8);
        assert_eq!(p.waypoints[7], Waypoint::new(2.0, 0.1, 0.01));
        assert_eq!(p.plan.as_deref(), Some("Ego should stop."));
        assert_eq!(p.focus, None);
    }

    #[test]
    fn typed_errors() {
        assert_eq!(
            parse_planning("no answer here"),
            Err(FormatError::MissingAnswer)
        );
        assert!(matches!(
            parse_planning("<answer>[nan, 1, 2]</answer>"),
            Err(FormatError::NoWaypoint { .. })
        ));
        assert!(matches!(
            parse_planning("<answer>"),
            Err(FormatError::NoWaypoint { .. })
        ));
    }

    #[test]
    fn multi_focus_spans_in_order() {
        let p = parse_planning("<think><focus>Ego should focus on the red light <|VRT_3|>.</focus><focus>Ego should focus on the bus.</focus><focus>Ego should focus on the cyclist <|VRT_9|>.<plan>Ego should stop.</plan></think><answer>[1, 0, 0]</answer><focus>after the answer <|VRT_1|>.</focus>").expect("one waypoint");
        assert_eq!(p.focus_count(), 3);
        let f = p.focus.expect("first");
        assert_eq!(
            (f.description.as_str(), f.target),
            ("red light", Some(FocusTarget::Reference(3)))
        );
        assert_eq!(p.extra_foci[0].description, "bus");
        assert_eq!(p.extra_foci[0].target, None);
        // An unclosed span ends at `<plan>` and is the last.
        assert_eq!(p.extra_foci[1].description, "cyclist");
        assert_eq!(p.extra_foci[1].target, Some(FocusTarget::Reference(9)));
        assert_eq!(p.plan.as_deref(), Some("Ego should stop."));
    }

    #[test]
    fn focus_without_target() {
        let f = parse_focus("<focus>Ego should focus on the bus.</focus>").expect("span");
        assert_eq!(f.description, "bus");
        assert_eq!(f.target, None);
    }
}
