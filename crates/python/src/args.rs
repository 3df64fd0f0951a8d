//! Scalar arguments from Python, checked in the user's terms.
//!
//! What it is: conversions that name the call, the argument and its expected type in a
//! `TypeError` (`Scorer(version: str): expected str, got int`), and the argument and its range in
//! a `ValueError` for integers out of range (`auc_b(seed: int): expected an integer in
//! [0, 4294967295], got -1`) — where PyO3's own extraction would say only "'int' object is not an
//! instance of 'str'" or raise a bare `OverflowError`. Used through `#[pyo3(from_py_with = …)]`.
//! What it is not: array conversion (`arrays`).

use crate::errors::{type_error, value_error};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyFloat, PyInt, PyString};

/// `type(obj).__name__`.
fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "object".into())
}

/// Whether `obj` is an integer for Python (`int` or anything with `__index__`, e.g. numpy
/// integers), bools excluded.
fn is_index(obj: &Bound<'_, PyAny>) -> bool {
    !obj.is_instance_of::<PyBool>()
        && (obj.is_instance_of::<PyInt>() || obj.hasattr("__index__").unwrap_or(false))
}

/// A `str` argument; `sig` is how the argument reads in the call, e.g. `Scorer(version: str)`.
pub(crate) fn text(obj: &Bound<'_, PyAny>, sig: &str) -> PyResult<String> {
    if obj.is_instance_of::<PyString>() {
        return obj.extract();
    }
    Err(type_error(format!(
        "{sig}: expected str, got {}",
        type_name(obj)
    )))
}

/// A `bool` argument (Python's or numpy's bool; not an int or a str).
pub(crate) fn flag(obj: &Bound<'_, PyAny>, sig: &str) -> PyResult<bool> {
    if obj.is_instance_of::<PyBool>() || type_name(obj) == "bool_" {
        return obj.is_truthy();
    }
    Err(type_error(format!(
        "{sig}: expected bool, got {}",
        type_name(obj)
    )))
}

/// A real-number argument (`float`, `int` or numpy scalar; not a bool or a str).
pub(crate) fn real(obj: &Bound<'_, PyAny>, sig: &str) -> PyResult<f64> {
    let numeric = obj.is_instance_of::<PyFloat>() || is_index(obj) || obj.hasattr("__float__")?;
    if numeric && !obj.is_instance_of::<PyBool>() && !obj.is_instance_of::<PyString>() {
        if let Ok(v) = obj.extract::<f64>() {
            return Ok(v);
        }
    }
    Err(type_error(format!(
        "{sig}: expected float, got {}",
        type_name(obj)
    )))
}

/// An integer argument in `[min, max]`: a `TypeError` for a non-integer, a `ValueError`
/// naming the range for one outside it.
pub(crate) fn int_in(obj: &Bound<'_, PyAny>, sig: &str, min: u64, max: u64) -> PyResult<u64> {
    if !is_index(obj) {
        return Err(type_error(format!(
            "{sig}: expected int, got {}",
            type_name(obj)
        )));
    }
    let index = obj.py().import("operator")?.call_method1("index", (obj,))?;
    let out_of_range = || {
        value_error(format!(
            "{sig}: expected an integer in [{min}, {max}], got {}",
            index.str().map(|s| s.to_string()).unwrap_or_default()
        ))
    };
    match index.extract::<u64>() {
        Ok(v) if (min..=max).contains(&v) => Ok(v),
        _ => Err(out_of_range()),
    }
}
