//! `focusdrive.metrics`: the W3DA gaze metrics (`focusdrive-metrics`) on numpy arrays.
//!
//! What it is: each metric of one (prediction, ground truth) pair, the six-metric evaluation
//! of a pair, many pairs in parallel, the reference's dataset means, map reading as the
//! reference's loader reads files, and folder evaluation with groups as `focusdrive eval gaze`
//! does — all with the GIL released.
//! What it is not: its own implementation; values are `focusdrive_metrics`'s, computed on
//! float32 maps (the reference's tensors are float32; other dtypes are converted).
//! Reference: LLada `utils/sal_metrics.py`, `../shared/spec/gaze-metrics-and-data.md` §1.

use crate::args;
use crate::arrays;
use crate::errors::{os_error, type_error, value_error};
use focusdrive_metrics::dataset::{DatasetError, Groups};
use focusdrive_metrics::folders::{evaluate_folders, FolderError, FolderOptions};
use focusdrive_metrics::{
    auc_borji, auc_judd, correlation, evaluate_pair, kl_divergence, min_max_normalise, nss,
    pair_seed, read_map as read_map_file, similarity, similarity_mit, AucInputs, BorjiFlavour,
    DatasetMeans, GazeMap, MapReadError, MeanReport, MetricError, MetricOptions, NumpyLegacyRng,
    Scores, Variant,
};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;
use std::path::PathBuf;

fn seed_arg(obj: &Bound<'_, PyAny>) -> PyResult<u32> {
    // NumPy's legacy seed range.
    Ok(args::int_in(obj, "seed: int", 0, u64::from(u32::MAX))? as u32)
}

fn splits_arg(obj: &Bound<'_, PyAny>) -> PyResult<usize> {
    Ok(args::int_in(obj, "splits: int", 1, 1_000_000)? as usize)
}

fn variant_arg(obj: &Bound<'_, PyAny>) -> PyResult<Variant> {
    parse_variant(&args::text(obj, "variant: str")?)
}

fn allow_missing_arg(obj: &Bound<'_, PyAny>) -> PyResult<bool> {
    args::flag(obj, "evaluate_dirs(allow_missing: bool)")
}

/// `size`: `(width, height)` of positive ints, or None for the maps' own size.
fn size_arg(obj: &Bound<'_, PyAny>) -> PyResult<Option<(usize, usize)>> {
    if obj.is_none() {
        return Ok(None);
    }
    let sig = "size: tuple[int, int] | None";
    let items: Vec<Bound<'_, PyAny>> = match obj.extract() {
        Ok(items) if !obj.is_instance_of::<pyo3::types::PyString>() => items,
        _ => {
            return Err(type_error(format!(
                "{sig}: expected (width, height) or None, got {}",
                obj.get_type().name()?
            )))
        }
    };
    if items.len() != 2 {
        return Err(value_error(format!(
            "{sig}: expected (width, height), got {} values",
            items.len()
        )));
    }
    let w = args::int_in(&items[0], "size: width", 1, 1 << 20)? as usize;
    let h = args::int_in(&items[1], "size: height", 1, 1 << 20)? as usize;
    Ok(Some((w, h)))
}

fn parse_variant(variant: &str) -> PyResult<Variant> {
    match variant {
        "benchmark" => Ok(Variant::Benchmark),
        "mit" => Ok(Variant::Mit),
        other => Err(value_error(format!(
            "variant: expected `benchmark` (the W3DA code) or `mit` (MIT benchmark SIM and AUC-Borji), got `{other}`"
        ))),
    }
}

fn options(variant: Variant, splits: usize) -> MetricOptions {
    MetricOptions {
        variant,
        borji_splits: splits,
    }
}

/// A (prediction, ground truth) pair as maps of the same size.
fn pair(pred: &Bound<'_, PyAny>, gt: &Bound<'_, PyAny>) -> PyResult<(GazeMap, GazeMap)> {
    let (pw, ph, p) = arrays::map(pred, "pred")?;
    let (gw, gh, g) = arrays::map(gt, "gt")?;
    if (pw, ph) != (gw, gh) {
        return Err(value_error(MetricError::SizeMismatch {
            pred: (pw, ph),
            gt: (gw, gh),
        }));
    }
    let pred = GazeMap::new(pw, ph, p).map_err(value_error)?;
    let gt = GazeMap::new(gw, gh, g).map_err(value_error)?;
    Ok((pred, gt))
}

/// The six metrics' names, in the order of [`values`].
const METRICS: [&str; 6] = ["kld", "cc", "sim", "nss", "auc_j", "auc_b"];

fn values(s: &Scores) -> [f64; 6] {
    [s.kld, s.cc, s.sim, s.nss, s.auc_j, s.auc_b]
}

fn scores_dict<'py>(py: Python<'py>, s: &Scores) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in METRICS.iter().zip(values(s)) {
        d.set_item(*k, v)?;
    }
    Ok(d)
}

/// KL divergence of the ground truth from the prediction (lower is better).
#[pyfunction]
fn kld(py: Python<'_>, pred: &Bound<'_, PyAny>, gt: &Bound<'_, PyAny>) -> PyResult<f64> {
    let (p, g) = pair(pred, gt)?;
    Ok(py.detach(|| kl_divergence(p.values(), g.values())))
}

/// Pearson correlation (a constant map gives 0, as the reference).
#[pyfunction]
fn cc(py: Python<'_>, pred: &Bound<'_, PyAny>, gt: &Bound<'_, PyAny>) -> PyResult<f64> {
    let (p, g) = pair(pred, gt)?;
    Ok(py.detach(|| correlation(p.values(), g.values())))
}

/// Similarity (histogram intersection). `benchmark`: the prediction min-max normalised, the
/// ground truth only divided by its sum (the W3DA code's quirk); `mit`: both min-max normalised.
#[pyfunction]
#[pyo3(
    signature = (pred, gt, *, variant = Variant::Benchmark),
    text_signature = "(pred, gt, *, variant='benchmark')"
)]
fn sim(
    py: Python<'_>,
    pred: &Bound<'_, PyAny>,
    gt: &Bound<'_, PyAny>,
    #[pyo3(from_py_with = variant_arg)] variant: Variant,
) -> PyResult<f64> {
    let (p, g) = pair(pred, gt)?;
    // As `evaluate_pair`: the benchmark SIM takes mm(P) and the raw GT.
    Ok(py.detach(|| match variant {
        Variant::Benchmark => similarity(&min_max_normalise(p.values()), g.values()),
        Variant::Mit => similarity_mit(p.values(), g.values()),
    }))
}

/// Normalised scanpath saliency on the raw ground truth ≥ 0.7 mask.
#[pyfunction(name = "nss")]
fn nss_py(py: Python<'_>, pred: &Bound<'_, PyAny>, gt: &Bound<'_, PyAny>) -> PyResult<f64> {
    let (p, g) = pair(pred, gt)?;
    Ok(py.detach(|| nss(p.values(), g.values())))
}

/// AUC-Judd (NaN for a constant prediction, where the reference aborts).
#[pyfunction]
fn auc_j(py: Python<'_>, pred: &Bound<'_, PyAny>, gt: &Bound<'_, PyAny>) -> PyResult<f64> {
    let (p, g) = pair(pred, gt)?;
    Ok(py.detach(|| auc_judd(&AucInputs::new(&p, &g))))
}

/// AUC-Borji over `splits` random splits drawn from NumPy's legacy MT19937 seeded with `seed`:
/// the value the reference's `AUC_B` gives right after `np.random.seed(seed)`.
#[pyfunction]
#[pyo3(
    signature = (pred, gt, *, seed = 0, splits = 100, variant = Variant::Benchmark),
    text_signature = "(pred, gt, *, seed=0, splits=100, variant='benchmark')"
)]
fn auc_b(
    py: Python<'_>,
    pred: &Bound<'_, PyAny>,
    gt: &Bound<'_, PyAny>,
    #[pyo3(from_py_with = seed_arg)] seed: u32,
    #[pyo3(from_py_with = splits_arg)] splits: usize,
    #[pyo3(from_py_with = variant_arg)] variant: Variant,
) -> PyResult<f64> {
    let opts = options(variant, splits);
    let flavour = match opts.variant {
        Variant::Benchmark => BorjiFlavour::Benchmark,
        Variant::Mit => BorjiFlavour::Mit,
    };
    let (p, g) = pair(pred, gt)?;
    Ok(py.detach(|| {
        auc_borji(
            &AucInputs::new(&p, &g),
            flavour,
            splits,
            &mut NumpyLegacyRng::new(seed),
        )
    }))
}

/// The six metrics of one pair: `{"kld", "cc", "sim", "nss", "auc_j", "auc_b"}`; NaN marks a
/// value the reference skips when averaging. AUC-Borji draws from `seed` as `auc_b` does.
#[pyfunction]
#[pyo3(
    signature = (pred, gt, *, seed = 0, splits = 100, variant = Variant::Benchmark),
    text_signature = "(pred, gt, *, seed=0, splits=100, variant='benchmark')"
)]
fn evaluate<'py>(
    py: Python<'py>,
    pred: &Bound<'py, PyAny>,
    gt: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = seed_arg)] seed: u32,
    #[pyo3(from_py_with = splits_arg)] splits: usize,
    #[pyo3(from_py_with = variant_arg)] variant: Variant,
) -> PyResult<Bound<'py, PyDict>> {
    let opts = options(variant, splits);
    let (p, g) = pair(pred, gt)?;
    let s = py
        .detach(|| evaluate_pair(&p, &g, &opts, &mut NumpyLegacyRng::new(seed)))
        .map_err(value_error)?;
    scores_dict(py, &s)
}

/// Many pairs in parallel: pair `i` draws AUC-Borji from `seed + i`, as `focusdrive eval gaze`
/// does (so any pair reproduces alone). Returns a dict of float64 arrays, one per metric.
#[pyfunction]
#[pyo3(
    signature = (preds, gts, *, seed = 0, splits = 100, variant = Variant::Benchmark),
    text_signature = "(preds, gts, *, seed=0, splits=100, variant='benchmark')"
)]
fn evaluate_many<'py>(
    py: Python<'py>,
    preds: Vec<Bound<'py, PyAny>>,
    gts: Vec<Bound<'py, PyAny>>,
    #[pyo3(from_py_with = seed_arg)] seed: u32,
    #[pyo3(from_py_with = splits_arg)] splits: usize,
    #[pyo3(from_py_with = variant_arg)] variant: Variant,
) -> PyResult<Bound<'py, PyDict>> {
    let opts = options(variant, splits);
    if preds.len() != gts.len() {
        return Err(value_error(format!(
            "evaluate_many: {} predictions for {} ground-truth maps",
            preds.len(),
            gts.len()
        )));
    }
    let pairs: Vec<(GazeMap, GazeMap)> = preds
        .iter()
        .zip(&gts)
        .enumerate()
        .map(|(i, (p, g))| {
            pair(p, g).map_err(|e| value_error(format!("pair {i}: {}", e.value(py))))
        })
        .collect::<PyResult<_>>()?;
    let scores: Vec<Scores> = py
        .detach(|| {
            pairs
                .par_iter()
                .enumerate()
                .map(|(i, (p, g))| {
                    evaluate_pair(p, g, &opts, &mut NumpyLegacyRng::new(pair_seed(seed, i)))
                })
                .collect::<Result<_, _>>()
        })
        .map_err(value_error)?;
    let d = PyDict::new(py);
    for (i, name) in METRICS.iter().enumerate() {
        let column: Vec<f64> = scores.iter().map(|s| values(s)[i]).collect();
        d.set_item(*name, PyArray1::from_vec(py, column))?;
    }
    Ok(d)
}

fn mean_report<'py>(py: Python<'py>, r: &MeanReport) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(r).map_err(value_error)?;
    py.import("json")?.call_method1("loads", (text,))
}

/// Dataset means exactly as the reference averages (NaN values skipped and counted,
/// `sum / (count + 1e-5)`, SIM summed in float32): `scores` is a sequence of `evaluate`
/// dicts. Returns `{"kld", "cc", "sim", "auc_j", "auc_b", "nss", "count", "skipped": {…}}`.
#[pyfunction]
fn dataset_means<'py>(
    py: Python<'py>,
    scores: Vec<Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let mut means = DatasetMeans::new();
    for (i, d) in scores.iter().enumerate() {
        let get = |k: &str| -> PyResult<f64> {
            d.get_item(k)?
                .ok_or_else(|| value_error(format!("scores[{i}]: missing `{k}`")))?
                .extract::<f64>()
                .map_err(|_| value_error(format!("scores[{i}].{k}: expected a number")))
        };
        means.add(&Scores {
            kld: get("kld")?,
            cc: get("cc")?,
            sim: get("sim")?,
            nss: get("nss")?,
            auc_j: get("auc_j")?,
            auc_b: get("auc_b")?,
        });
    }
    mean_report(py, &means.report())
}

/// The error and its causes, `: `-joined (as the CLI prints an error chain).
fn chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

fn map_read_error(e: MapReadError) -> PyErr {
    match e {
        MapReadError::Image(focusdrive_imageio::ImageIoError::Open { .. }) => os_error(chain(&e)),
        other => value_error(chain(&other)),
    }
}

/// Reads a gaze map as the reference's loader does (8-bit → /255, 16-bit → /65535, RGB → gray
/// with BT.601, Pillow-bilinear resize to `size` = (width, height) unless None). Returns a
/// float32 array of shape (height, width).
#[pyfunction]
#[pyo3(
    signature = (path, *, size = Some((256, 256))),
    text_signature = "(path, *, size=(256, 256))"
)]
fn read_map<'py>(
    py: Python<'py>,
    path: PathBuf,
    #[pyo3(from_py_with = size_arg)] size: Option<(usize, usize)>,
) -> PyResult<Bound<'py, PyAny>> {
    let (map, _) = py
        .detach(|| read_map_file(&path, size))
        .map_err(map_read_error)?;
    let (w, h) = (map.width(), map.height());
    let flat = PyArray1::from_vec(py, map.values().to_vec());
    Ok(flat.reshape([h, w])?.into_any())
}

fn folder_error(e: FolderError) -> PyErr {
    match e {
        FolderError::Dataset(DatasetError::Folder { .. }) => os_error(e),
        other => value_error(other),
    }
}

/// Scores every prediction under `pred` against its ground truth under `gt` (paired by relative
/// path without extension), per scenario group, as `focusdrive eval gaze` does. `groups`: a
/// groups file (`PREFIX GROUP` lines or a JSON object), a dict prefix → group, or None (one
/// group `All`). Returns `{"groups": {name: means}, "pairs": [{"key", "group", <metrics>}],
/// "variant", "seed", "size", "paired", "missing": {"pred_only", "gt_only", "unreadable"}}`.
#[pyfunction]
#[pyo3(
    signature = (pred, gt, *, groups = None, seed = 0, size = Some((256, 256)), variant = Variant::Benchmark, allow_missing = false),
    text_signature = "(pred, gt, *, groups=None, seed=0, size=(256, 256), variant='benchmark', allow_missing=False)"
)]
#[allow(clippy::too_many_arguments)]
fn evaluate_dirs<'py>(
    py: Python<'py>,
    pred: PathBuf,
    gt: PathBuf,
    groups: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = seed_arg)] seed: u32,
    #[pyo3(from_py_with = size_arg)] size: Option<(usize, usize)>,
    #[pyo3(from_py_with = variant_arg)] variant: Variant,
    #[pyo3(from_py_with = allow_missing_arg)] allow_missing: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let options = FolderOptions {
        metrics: options(variant, MetricOptions::default().borji_splits),
        seed,
        size,
        allow_missing,
    };
    let groups = match groups {
        None => Groups::new(vec![(String::new(), "All".into())]),
        Some(g) => match g.cast::<PyDict>() {
            Ok(d) => {
                let mut rules = Vec::new();
                for (k, v) in d.iter() {
                    let prefix: String = k.extract()?;
                    let group: String = v.extract()?;
                    rules.push((if prefix == "*" { String::new() } else { prefix }, group));
                }
                if rules.is_empty() {
                    return Err(value_error("groups: no `PREFIX GROUP` rules given"));
                }
                Groups::new(rules)
            }
            Err(_) => {
                let path: PathBuf = g.extract()?;
                Groups::read(&path).map_err(value_error)?
            }
        },
    };
    let report = py
        .detach(|| evaluate_folders(&pred, &gt, &groups, &options))
        .map_err(folder_error)?;
    let d = PyDict::new(py);
    let by_group = PyDict::new(py);
    for (name, r) in &report.groups {
        by_group.set_item(name, mean_report(py, r)?)?;
    }
    d.set_item("groups", by_group)?;
    let pairs = PyList::empty(py);
    for p in &report.pairs {
        let row = scores_dict(py, &p.scores)?;
        row.set_item("key", &p.key)?;
        row.set_item("group", &p.group)?;
        pairs.append(row)?;
    }
    d.set_item("pairs", pairs)?;
    d.set_item(
        "variant",
        match variant {
            Variant::Benchmark => "benchmark",
            Variant::Mit => "mit",
        },
    )?;
    d.set_item("seed", seed)?;
    d.set_item("size", size)?;
    d.set_item("paired", report.paired)?;
    let missing = PyDict::new(py);
    missing.set_item("pred_only", report.pred_only.len())?;
    missing.set_item("gt_only", report.gt_only.len())?;
    missing.set_item("unreadable", report.failures.len())?;
    d.set_item("missing", missing)?;
    Ok(d)
}

/// Adds the metric functions to the extension module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(kld, m)?)?;
    m.add_function(wrap_pyfunction!(cc, m)?)?;
    m.add_function(wrap_pyfunction!(sim, m)?)?;
    m.add_function(wrap_pyfunction!(nss_py, m)?)?;
    m.add_function(wrap_pyfunction!(auc_j, m)?)?;
    m.add_function(wrap_pyfunction!(auc_b, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_many, m)?)?;
    m.add_function(wrap_pyfunction!(dataset_means, m)?)?;
    m.add_function(wrap_pyfunction!(read_map, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_dirs, m)?)?;
    Ok(())
}
