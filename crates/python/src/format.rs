//! `focusdrive.format`: the FocusDrive answer parser (`focusdrive_format::parse_planning`).
//!
//! What it is: the parser the Rust side uses to read model completions (focus span, plan,
//! `<answer>` waypoints, an incomplete tail padded by repeating the last waypoint), so that a
//! Python reward reads answers exactly as our training and evaluation do.
//! What it is not: a second parser.

use crate::errors::value_error;
use focusdrive_format::{parse_planning as parse, FocusTarget};
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn text_arg(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    crate::args::text(obj, "parse_planning(text: str)")
}

/// Parses a planning completion. Returns `{"focus": {"description", "reference" | "text2d"} |
/// None, "plan": str | None, "waypoints": (8, 3) float64 array, "read": int}` where `read`
/// counts the waypoints read before padding; raises `ValueError` when there is no `<answer>`
/// or no complete `[x, y, heading]` in it.
#[pyfunction]
fn parse_planning<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = text_arg)] text: String,
) -> PyResult<Bound<'py, PyDict>> {
    let text = text.as_str();
    let parsed = parse(text).map_err(value_error)?;
    let d = PyDict::new(py);
    let focus = match &parsed.focus {
        None => None,
        Some(f) => {
            let fd = PyDict::new(py);
            fd.set_item("description", &f.description)?;
            match f.target {
                Some(FocusTarget::Reference(n)) => fd.set_item("reference", n)?,
                Some(FocusTarget::Text2D { x, y }) => fd.set_item("text2d", (x, y))?,
                None => {}
            }
            Some(fd)
        }
    };
    d.set_item("focus", focus)?;
    d.set_item("plan", parsed.plan.as_deref())?;
    let rows = parsed.waypoints.iter().map(|w| [w.x, w.y, w.heading]);
    d.set_item("waypoints", crate::arrays::matrix(py, rows)?)?;
    d.set_item("read", parsed.read)?;
    Ok(d)
}

/// Adds the parser to the extension module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(parse_planning, m)?)?;
    Ok(())
}
