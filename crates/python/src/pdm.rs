//! `focusdrive.pdm`: NAVSIM's PDM scorer (`focusdrive-pdm`) for Python.
//!
//! What it is: [`PyScene`] (one PDM scene, validated and prepared once, its PDM-Closed and human
//! baselines cached per version), [`PyScorer`] (version, human filter, pre-#151 aggregation)
//! that scores one trajectory, a GRPO group of proposals or a batch of scenes in parallel with
//! the GIL released, and [`PyBatch`], the scored rows with NAVSIM's dataset table.
//! Trajectories carry their sampling (`interval`, `horizon`: NAVSIM's `TrajectorySampling`,
//! default 8 poses at 0.5 s) and are resampled to the scorer's 0.1 s grid as NAVSIM does; one
//! that does not fit its sampling is refused before any scoring. A missing number (EC without
//! a previous frame, a failed row's columns) is NaN in every return.
//! What it is not: a second scorer — every number comes from `focusdrive_pdm`; result names
//! and the table are `focusdrive_pdm::dataset`'s, as `focusdrive pdm score` prints them.
//! Reference: `../shared/spec/navsim-pdm.md`, `../shared/spec/pdm-scene-format.md`.

use crate::args;
use crate::arrays;
use crate::errors::{os_error, type_error, value_error};
use focusdrive_format::parse_planning;
use focusdrive_format::waypoint::NUM_WAYPOINTS;
use focusdrive_pdm::dataset::{column_value, columns, score_rows, summarize, Row, Summary};
use focusdrive_pdm::geometry::Se2;
use focusdrive_pdm::metrics::Version;
use focusdrive_pdm::prepare::PreparedScene;
use focusdrive_pdm::sampling::{Sampling, NAVSIM_HORIZON_S, NAVSIM_INTERVAL_S};
use focusdrive_pdm::scene::{
    read_scenes_numbered, read_trajectories, FieldError, Scene, SceneError,
};
use focusdrive_pdm::score::{ScoreOptions, ScoreResult, Scorer};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

/// A PDM scene, validated and prepared for scoring (`pdm-scene-format.md`).
///
/// Build it from a scene dict or one JSON line; bad input raises `ValueError` naming the
/// field, as `focusdrive pdm score` does. Preparing costs about as much as scoring a few
/// proposals; a scene keeps its PDM-Closed and human baselines once computed, so score
/// many trajectories on the same object.
#[pyclass(name = "Scene", module = "focusdrive.pdm", frozen)]
pub struct PyScene {
    scorer: Arc<Scorer>,
}

impl PyScene {
    fn scene(&self) -> &Scene {
        &self.scorer.scene().scene
    }
}

/// A scene's JSON text and whether the user gave a dict: a `str` as it is, anything else
/// through `json.dumps` (NaN kept as the `NaN` literal, so that the scene reader names the
/// field).
fn scene_json(obj: &Bound<'_, PyAny>) -> PyResult<(String, bool)> {
    if obj.is_instance_of::<PyString>() {
        return Ok((obj.extract::<String>()?, false));
    }
    if !obj.is_instance_of::<PyDict>() {
        return Err(type_error(format!(
            "Scene(scene: dict | str): expected a scene dict or one JSON line, got {}",
            obj.get_type().name()?
        )));
    }
    let json = obj.py().import("json")?;
    json.call_method1("dumps", (obj,))
        .and_then(|s| s.extract::<String>())
        .map(|s| (s, true))
        .map_err(|e| type_error(format!("Scene(scene: dict): not JSON-serialisable ({e})")))
}

/// A reader path (`frames[3].objects[0].type`) as the user wrote it in a dict:
/// `scene["frames"][3]["objects"][0]["type"]`.
fn key_path(field: &str) -> String {
    let mut out = String::from("scene");
    for part in field.split('.').filter(|p| !p.is_empty()) {
        let (name, indices) = part.split_at(part.find('[').unwrap_or(part.len()));
        if !name.is_empty() {
            out.push_str(&format!("[{name:?}]"));
        }
        out.push_str(indices);
    }
    out
}

/// A scene dict's problem in the dict's terms: the key path as written, no column of the
/// internal JSON text, serde's "missing field" as a missing key.
fn dict_error(e: &FieldError) -> String {
    let mut problem = e.problem.clone();
    if let (Some(start), Some(end)) = (problem.find(" (column "), problem.find(')')) {
        if end > start {
            problem.replace_range(start..=end, "");
        }
    }
    if problem.starts_with("expected value") {
        problem = "expected a finite number (NaN and infinities are not allowed)".into();
    }
    if e.missing {
        // The field names the missing key itself; the path said is the dict that lacks it.
        let (parent, key) = e.field.rsplit_once('.').unwrap_or(("", e.field.as_str()));
        return format!("{}: missing key {key:?}", key_path(parent));
    }
    format!("{}: {problem}", key_path(&e.field))
}

fn prepare(line: &str, from_dict: bool) -> PyResult<PyScene> {
    let scene = Scene::from_json_line(line).map_err(|e| {
        if from_dict {
            value_error(dict_error(&e))
        } else {
            value_error(e)
        }
    })?;
    let prepared = PreparedScene::new(scene).map_err(value_error)?;
    Ok(PyScene {
        scorer: Arc::new(Scorer::new(prepared)),
    })
}

#[pymethods]
impl PyScene {
    /// Validates and prepares a scene from a dict or a JSON line; a problem names the key path
    /// as written (`scene["frames"][3]["objects"][0]["type"]`) or, for a line, its field and
    /// column.
    #[new]
    fn new(py: Python<'_>, scene: &Bound<'_, PyAny>) -> PyResult<Self> {
        let (line, from_dict) = scene_json(scene)?;
        py.detach(|| prepare(&line, from_dict))
    }

    /// The scene token.
    #[getter]
    fn token(&self) -> &str {
        &self.scene().token
    }

    /// The log the frame belongs to.
    #[getter]
    fn log_name(&self) -> &str {
        &self.scene().log_name
    }

    /// Time of the current frame (µs).
    #[getter]
    fn timestamp_us(&self) -> i64 {
        self.scene().timestamp_us
    }

    /// `"original"` or `"synthetic"`.
    #[getter]
    fn scene_type(&self) -> &'static str {
        match self.scene().scene_type {
            focusdrive_pdm::scene::SceneType::Original => "original",
            focusdrive_pdm::scene::SceneType::Synthetic => "synthetic",
        }
    }

    /// Number of observation frames (41 suffice for v2, v1 needs 51).
    #[getter]
    fn num_frames(&self) -> usize {
        self.scene().frames.len()
    }

    /// The scene as one JSON line (shortest round-trip numbers).
    fn to_json(&self) -> String {
        self.scene().to_json_line()
    }

    fn __repr__(&self) -> String {
        format!(
            "Scene(token={:?}, log_name={:?}, timestamp_us={}, frames={})",
            self.scene().token,
            self.scene().log_name,
            self.scene().timestamp_us,
            self.scene().frames.len()
        )
    }
}

fn version_arg(obj: &Bound<'_, PyAny>) -> PyResult<Version> {
    match args::text(obj, "Scorer(version: str)")?.as_str() {
        "v1" => Ok(Version::V1),
        "v2" => Ok(Version::V2),
        other => Err(value_error(format!(
            "Scorer(version: str): expected `v1` (PDMS, NAVSIM v1.1) or `v2` (EPDMS, NAVSIM v2), got `{other}`"
        ))),
    }
}

fn human_filter_arg(obj: &Bound<'_, PyAny>) -> PyResult<bool> {
    args::flag(obj, "Scorer(human_filter: bool)")
}

fn pre_151_arg(obj: &Bound<'_, PyAny>) -> PyResult<bool> {
    args::flag(obj, "Scorer(pre_151: bool)")
}

fn details_arg(obj: &Bound<'_, PyAny>) -> PyResult<bool> {
    args::flag(obj, "Scorer.score(details: bool)")
}

fn interval_arg(obj: &Bound<'_, PyAny>) -> PyResult<f64> {
    args::real(obj, "interval: float")
}

fn horizon_arg(obj: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    if obj.is_none() {
        return Ok(None);
    }
    args::real(obj, "horizon: float | None").map(Some)
}

fn failure_arg(obj: &Bound<'_, PyAny>) -> PyResult<f64> {
    args::real(obj, "Scorer.rewards(failure: float)")
}

fn column_arg(obj: &Bound<'_, PyAny>) -> PyResult<Option<String>> {
    if obj.is_none() {
        return Ok(None);
    }
    args::text(obj, "column: str | None").map(Some)
}

/// The trajectories' sampling from `interval` and `horizon`, as a `ValueError` naming both when
/// it cannot be.
fn sampling(interval: f64, horizon: Option<f64>) -> PyResult<Sampling> {
    Sampling::new(interval, horizon).map_err(|e| {
        value_error(format!(
            "interval={interval:?}, horizon={}: {e}",
            horizon.map_or("None".to_string(), |h| format!("{h:?}"))
        ))
    })
}

/// `check` of one trajectory of `n` poses, naming `what` (the scene token, the group).
fn check_sampling(sampling: &Sampling, n: usize, what: &str) -> PyResult<()> {
    sampling
        .check(n)
        .map_err(|e| value_error(format!("{what}: {e}")))
}

fn version_name(version: Version) -> &'static str {
    match version {
        Version::V1 => "v1",
        Version::V2 => "v2",
    }
}

/// How to score: PDMS (`"v1"`) or EPDMS (`"v2"`), NAVSIM's human-agent filter (v2, on by
/// default as in NAVSIM's `pdm_scorer.yaml`), and the pre-#151 aggregation (v2).
#[pyclass(name = "Scorer", module = "focusdrive.pdm", frozen)]
pub struct PyScorer {
    options: ScoreOptions,
    human_filter: bool,
}

/// What a scoring call needs, `Copy` so that it moves into GIL-free closures.
#[derive(Clone, Copy)]
struct Settings {
    options: ScoreOptions,
    human_filter: bool,
}

impl Settings {
    fn with_sampling(self, sampling: Sampling) -> Self {
        Self {
            options: self.options.with_sampling(sampling),
            ..self
        }
    }

    fn score(&self, scorer: &Scorer, poses: &[Se2]) -> Result<ScoreResult, String> {
        let mut r = scorer
            .score(poses, self.options)
            .map_err(|e| e.to_string())?;
        self.finish(&mut r);
        Ok(r)
    }

    fn finish(&self, r: &mut ScoreResult) {
        if !self.human_filter {
            r.disable_human_filter();
        }
    }

    fn columns(&self) -> &'static [&'static str] {
        columns(self.options.version)
    }
}

impl PyScorer {
    fn settings(&self) -> Settings {
        Settings {
            options: self.options,
            human_filter: self.human_filter,
        }
    }
}

/// A missing value (EC without a previous frame) as NaN, the one missing-value convention.
fn or_nan(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

/// The sub-scores of a [`focusdrive_pdm::score::SubScores`] under the version's names.
fn sub_scores<'py>(
    py: Python<'py>,
    s: &focusdrive_pdm::score::SubScores,
    version: Version,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for col in columns(version) {
        if let Some(v) = s.get(col) {
            d.set_item(*col, v)?;
        }
    }
    Ok(d)
}

fn result_dict<'py>(
    py: Python<'py>,
    r: &ScoreResult,
    settings: Settings,
    details: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("token", &r.token)?;
    for col in settings.columns() {
        d.set_item(*col, or_nan(column_value(r, col)))?;
    }
    if details {
        let version = settings.options.version;
        d.set_item("unfiltered", sub_scores(py, &r.unfiltered, version)?)?;
        let human = match &r.human {
            Some(h) => Some(sub_scores(py, h, version)?),
            None => None,
        };
        d.set_item("human", human)?;
        d.set_item("filter_changed", r.filter_changed.clone())?;
        d.set_item("agent_raw_progress", r.agent_raw_progress)?;
        d.set_item("pdm_raw_progress", r.pdm_raw_progress)?;
        let reference = r.reference.iter().map(|p| [p.x, p.y, p.heading]);
        d.set_item("reference", arrays::matrix(py, reference)?)?;
        d.set_item("states", arrays::matrix(py, r.states)?)?;
    }
    Ok(d)
}

/// Trajectories for a batch: a sequence aligned with the scenes (`None` = missing) or a dict
/// from token to poses (absent tokens are missing).
fn batch_trajectories(
    trajectories: &Bound<'_, PyAny>,
    scenes: &[Arc<Scorer>],
    sampling: &Sampling,
) -> PyResult<Vec<Option<Vec<Se2>>>> {
    let one = |obj: Option<Bound<'_, PyAny>>, token: &str| -> PyResult<Option<Vec<Se2>>> {
        match obj {
            Some(o) if !o.is_none() => {
                let poses = arrays::trajectory(&o)
                    .map_err(|e| value_error(format!("token `{token}`: {}", e.value(o.py()))))?;
                check_sampling(sampling, poses.len(), &format!("token `{token}`"))?;
                Ok(Some(poses))
            }
            _ => Ok(None),
        }
    };
    if let Ok(map) = trajectories.cast::<PyDict>() {
        return scenes
            .iter()
            .map(|s| {
                let token = &s.scene().scene.token;
                one(map.get_item(token)?, token)
            })
            .collect();
    }
    let items: Vec<Bound<'_, PyAny>> = trajectories.extract().map_err(|_| {
        type_error(
            "Scorer.score_batch(trajectories: Sequence | Mapping): expected a sequence aligned with the scenes or a dict token → poses",
        )
    })?;
    if items.len() != scenes.len() {
        return Err(value_error(format!(
            "trajectories: {} given for {} scenes; give one per scene (None for a missing one) or a dict token → poses",
            items.len(),
            scenes.len()
        )));
    }
    items
        .into_iter()
        .zip(scenes)
        .map(|(t, s)| one(Some(t), &s.scene().scene.token))
        .collect()
}

/// A `Scene` argument (its scorer).
fn scene_arg(obj: &Bound<'_, PyAny>) -> PyResult<Arc<Scorer>> {
    obj.cast::<PyScene>()
        .map(|s| Arc::clone(&s.get().scorer))
        .map_err(|_| {
            type_error(format!(
                "scene: Scene: expected a focusdrive.pdm.Scene (build one with pdm.Scene(scene_dict)), got {}",
                obj.get_type().name().map(|n| n.to_string()).unwrap_or_default()
            ))
        })
}

/// A sequence of `Scene`s (their scorers), naming the first item that is none.
fn scene_list(obj: &Bound<'_, PyAny>) -> PyResult<Vec<Arc<Scorer>>> {
    let items = sequence(obj, "scenes: Sequence[Scene]")?;
    items
        .iter()
        .enumerate()
        .map(|(i, item)| {
            item.cast::<PyScene>()
                .map(|s| Arc::clone(&s.get().scorer))
                .map_err(|_| {
                    type_error(format!(
                        "scenes: Sequence[Scene]: item {i} is {}, expected a focusdrive.pdm.Scene",
                        item.get_type()
                            .name()
                            .map(|n| n.to_string())
                            .unwrap_or_default()
                    ))
                })
        })
        .collect()
}

/// A sequence of `str` completions, naming the first item that is none.
fn completion_list(obj: &Bound<'_, PyAny>) -> PyResult<Vec<String>> {
    let items = sequence(obj, "completions: Sequence[str]")?;
    items
        .iter()
        .enumerate()
        .map(|(i, item)| args::text(item, &format!("completions: Sequence[str]: item {i}")))
        .collect()
}

/// The items of a list or tuple (a `str` is refused: it is no sequence of items here).
fn sequence<'py>(obj: &Bound<'py, PyAny>, sig: &str) -> PyResult<Vec<Bound<'py, PyAny>>> {
    if obj.is_instance_of::<PyString>() {
        return Err(type_error(format!("{sig}: expected a sequence, got str")));
    }
    obj.try_iter()
        .map_err(|_| {
            type_error(format!(
                "{sig}: expected a sequence, got {}",
                obj.get_type()
                    .name()
                    .map(|n| n.to_string())
                    .unwrap_or_default()
            ))
        })?
        .collect()
}

#[pymethods]
impl PyScorer {
    /// A scorer for `version` (`"v1"`: PDMS, NAVSIM v1.1; `"v2"`: EPDMS, NAVSIM v2).
    ///
    /// `human_filter` (v2): set an agent sub-score to 1 wherever the logged human scores 0, as
    /// NAVSIM's default config does; `pre_151` (v2): aggregate EPDMS from the unfiltered
    /// sub-scores, as NAVSIM did before its issue #151 was fixed.
    #[new]
    #[pyo3(
        signature = (version = Version::V2, *, human_filter = true, pre_151 = false),
        text_signature = "(version='v2', *, human_filter=True, pre_151=False)"
    )]
    fn new(
        #[pyo3(from_py_with = version_arg)] version: Version,
        #[pyo3(from_py_with = human_filter_arg)] human_filter: bool,
        #[pyo3(from_py_with = pre_151_arg)] pre_151: bool,
    ) -> PyResult<Self> {
        if pre_151 && version == Version::V1 {
            return Err(value_error("pre_151 applies to EPDMS (version `v2`) only"));
        }
        Ok(Self {
            options: ScoreOptions {
                pre_151,
                ..ScoreOptions::new(version)
            },
            human_filter,
        })
    }

    /// `"v1"` or `"v2"`.
    #[getter]
    fn version(&self) -> &'static str {
        version_name(self.options.version)
    }

    /// Whether the v2 human-agent filter is applied.
    #[getter]
    fn human_filter(&self) -> bool {
        self.human_filter
    }

    /// Whether EPDMS is aggregated as before navsim #151.
    #[getter]
    fn pre_151(&self) -> bool {
        self.options.pre_151
    }

    /// The result columns, as NAVSIM names them (the last is the aggregate).
    #[getter]
    fn columns(&self) -> Vec<&'static str> {
        self.settings().columns().to_vec()
    }

    /// Scores one trajectory: `poses` is an `(N, 3)` array of ego-frame rear-axle
    /// `[x, y, heading]` every `interval` seconds (the first one interval after t0) over
    /// `horizon` seconds — NAVSIM's `TrajectorySampling(time_horizon, interval_length)`,
    /// default 8 poses at 0.5 s; `horizon=None` takes any number of poses, as NAVSIM's
    /// `pdm_score` does. The poses are resampled to the scorer's 0.1 s grid as NAVSIM does; a
    /// trajectory whose length does not fit raises `ValueError` naming both. Returns
    /// `{"token", <columns>}` (`ec` is NaN: one frame has no previous frame); with `details`,
    /// also `unfiltered`, `human` (None without a logged human), `filter_changed`, the raw
    /// progress of the agent and of PDM-Closed (m), the 41 `reference` poses and simulated
    /// `states`.
    #[pyo3(
        signature = (scene, poses, *, interval = NAVSIM_INTERVAL_S, horizon = Some(NAVSIM_HORIZON_S), details = false),
        text_signature = "($self, scene, poses, *, interval=0.5, horizon=4.0, details=False)"
    )]
    fn score<'py>(
        &self,
        py: Python<'py>,
        #[pyo3(from_py_with = scene_arg)] scene: Arc<Scorer>,
        poses: &Bound<'py, PyAny>,
        #[pyo3(from_py_with = interval_arg)] interval: f64,
        #[pyo3(from_py_with = horizon_arg)] horizon: Option<f64>,
        #[pyo3(from_py_with = details_arg)] details: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let sampling = sampling(interval, horizon)?;
        let poses = arrays::trajectory(poses)?;
        check_sampling(
            &sampling,
            poses.len(),
            &format!("scene `{}`", scene.scene().scene.token),
        )?;
        let settings = self.settings().with_sampling(sampling);
        let scorer = scene;
        let r = py
            .detach(|| settings.score(&scorer, &poses))
            .map_err(value_error)?;
        result_dict(py, &r, settings, details)
    }

    /// Scores a group of proposals on one scene in parallel (the GRPO group of one prompt):
    /// `proposals` is a `(G, N, 3)` array, each proposal sampled as `interval` and `horizon`
    /// say (see `score`). Returns a dict of float64 arrays of length G, one per column (`ec`
    /// is NaN).
    #[pyo3(
        signature = (scene, proposals, *, interval = NAVSIM_INTERVAL_S, horizon = Some(NAVSIM_HORIZON_S)),
        text_signature = "($self, scene, proposals, *, interval=0.5, horizon=4.0)"
    )]
    fn score_group<'py>(
        &self,
        py: Python<'py>,
        #[pyo3(from_py_with = scene_arg)] scene: Arc<Scorer>,
        proposals: &Bound<'py, PyAny>,
        #[pyo3(from_py_with = interval_arg)] interval: f64,
        #[pyo3(from_py_with = horizon_arg)] horizon: Option<f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let sampling = sampling(interval, horizon)?;
        let proposals = arrays::proposals(proposals)?;
        if let Some(first) = proposals.first() {
            check_sampling(&sampling, first.len(), "proposals")?;
        }
        let settings = self.settings().with_sampling(sampling);
        let scorer = scene;
        let columns = settings.columns();
        let table: Vec<Vec<f64>> = py
            .detach(|| {
                let refs: Vec<&[Se2]> = proposals.iter().map(Vec::as_slice).collect();
                let mut table = vec![Vec::with_capacity(refs.len()); columns.len()];
                for r in scorer.score_many(&refs, settings.options) {
                    let mut r = r.map_err(|e| e.to_string())?;
                    settings.finish(&mut r);
                    for (c, col) in columns.iter().enumerate() {
                        table[c].push(column_value(&r, col).unwrap_or(f64::NAN));
                    }
                }
                Ok::<_, String>(table)
            })
            .map_err(value_error)?;
        let d = PyDict::new(py);
        for (col, values) in columns.iter().zip(table) {
            d.set_item(*col, PyArray1::from_vec(py, values))?;
        }
        Ok(d)
    }

    /// Scores many scenes in parallel, as `focusdrive pdm score` does: one trajectory per
    /// scene (a sequence aligned with `scenes`, None for a missing one, or a dict token →
    /// poses), each sampled as `interval` and `horizon` say (see `score`; a trajectory that
    /// does not fit raises before any scoring), failures as failed rows, and (v2) extended
    /// comfort from the previous frame of the same log within 0.55 s. Returns a `Batch`.
    #[pyo3(
        signature = (scenes, trajectories, *, interval = NAVSIM_INTERVAL_S, horizon = Some(NAVSIM_HORIZON_S)),
        text_signature = "($self, scenes, trajectories, *, interval=0.5, horizon=4.0)"
    )]
    fn score_batch(
        &self,
        py: Python<'_>,
        #[pyo3(from_py_with = scene_list)] scenes: Vec<Arc<Scorer>>,
        trajectories: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = interval_arg)] interval: f64,
        #[pyo3(from_py_with = horizon_arg)] horizon: Option<f64>,
    ) -> PyResult<PyBatch> {
        let sampling = sampling(interval, horizon)?;
        let scorers = scenes;
        let trajectories = batch_trajectories(trajectories, &scorers, &sampling)?;
        let settings = self.settings().with_sampling(sampling);
        let rows = py.detach(|| {
            let refs: Vec<Option<&[Se2]>> = trajectories.iter().map(|t| t.as_deref()).collect();
            let mut rows = score_rows(&scorers, &refs, settings.options, &|| {});
            for row in &mut rows {
                if let Row::Scored(r) = row {
                    settings.finish(r);
                }
            }
            rows
        });
        Ok(PyBatch {
            rows,
            version: settings.options.version,
        })
    }

    /// GRPO rewards: completion `i` is parsed with the FocusDrive answer parser (its 8
    /// waypoints, an incomplete answer padded by repeating its last waypoint) and scored on
    /// `scenes[i]`, the waypoints sampled as `interval` and `horizon` say (see `score`; the
    /// protocol's are NAVSIM's 8 at 0.5 s); the reward is `column` (default: the aggregate,
    /// PDMS or EPDMS). A completion that cannot be parsed or scored gets `failure` (0.0).
    /// Settings that cannot be (a column the version lacks, a sampling of other than 8
    /// waypoints) raise `ValueError` before any parsing, even for empty lists. Returns a
    /// float64 array; scoring runs in parallel.
    #[pyo3(
        signature = (scenes, completions, *, column = None, failure = 0.0, interval = NAVSIM_INTERVAL_S, horizon = Some(NAVSIM_HORIZON_S)),
        text_signature = "($self, scenes, completions, *, column=None, failure=0.0, interval=0.5, horizon=4.0)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn rewards<'py>(
        &self,
        py: Python<'py>,
        #[pyo3(from_py_with = scene_list)] scenes: Vec<Arc<Scorer>>,
        #[pyo3(from_py_with = completion_list)] completions: Vec<String>,
        #[pyo3(from_py_with = column_arg)] column: Option<String>,
        #[pyo3(from_py_with = failure_arg)] failure: f64,
        #[pyo3(from_py_with = interval_arg)] interval: f64,
        #[pyo3(from_py_with = horizon_arg)] horizon: Option<f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let sampling = sampling(interval, horizon)?;
        check_sampling(&sampling, NUM_WAYPOINTS, "the answer parser's 8 waypoints")?;
        let column = column.as_deref();
        if scenes.len() != completions.len() {
            return Err(value_error(format!(
                "rewards: {} scenes for {} completions; give one scene per completion",
                scenes.len(),
                completions.len()
            )));
        }
        let settings = self.settings().with_sampling(sampling);
        let columns = settings.columns();
        if column == Some("ec") {
            return Err(value_error(
                "column: `ec` (extended comfort) compares a frame's trajectory with the previous frame's, which a single completion has not; use the aggregate or another column",
            ));
        }
        let column = match column {
            None => columns[columns.len() - 1],
            Some(c) => *columns.iter().find(|k| **k == c).ok_or_else(|| {
                value_error(format!(
                    "column: `{c}` is not a {} column; expected one of {}",
                    version_name(settings.options.version),
                    columns.join(", ")
                ))
            })?,
        };
        let scorers = scenes;
        let rewards = py.detach(|| {
            scorers
                .par_iter()
                .zip(completions.par_iter())
                .map(|(scorer, text)| {
                    let Ok(parsed) = parse_planning(text) else {
                        return failure;
                    };
                    let poses: Vec<Se2> = parsed
                        .waypoints
                        .iter()
                        .map(|w| Se2::new(w.x, w.y, w.heading))
                        .collect();
                    settings
                        .score(scorer, &poses)
                        .ok()
                        .and_then(|r| column_value(&r, column))
                        .filter(|v| v.is_finite())
                        .unwrap_or(failure)
                })
                .collect::<Vec<f64>>()
        });
        Ok(PyArray1::from_vec(py, rewards))
    }

    fn __repr__(&self) -> String {
        format!(
            "Scorer(version={:?}, human_filter={}, pre_151={})",
            self.version(),
            if self.human_filter { "True" } else { "False" },
            if self.options.pre_151 {
                "True"
            } else {
                "False"
            }
        )
    }
}

fn batch_column_arg(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    args::text(obj, "Batch.column(name: str)")
}

/// Scored rows of a batch, in the scenes' order, with NAVSIM's dataset table.
#[pyclass(name = "Batch", module = "focusdrive.pdm", frozen)]
pub struct PyBatch {
    rows: Vec<Row>,
    version: Version,
}

impl PyBatch {
    fn summary(&self) -> Summary {
        summarize(&self.rows, self.version)
    }
}

#[pymethods]
impl PyBatch {
    /// The number of rows (one per scene).
    fn __len__(&self) -> usize {
        self.rows.len()
    }

    /// `"v1"` or `"v2"`.
    #[getter]
    fn version(&self) -> &'static str {
        version_name(self.version)
    }

    /// One dict per scene, as the lines of `focusdrive pdm score --out`: `token`, `valid`,
    /// the columns (NaN when failed, and for `ec` without a previous frame, where the lines
    /// hold `null`) and, for a failed row, `error`.
    fn rows<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for r in &self.rows {
            let d = PyDict::new(py);
            d.set_item("token", r.token())?;
            d.set_item("valid", matches!(r, Row::Scored(_)))?;
            for col in columns(self.version) {
                let v = match r {
                    Row::Scored(s) => column_value(s, col),
                    Row::Failed { .. } => None,
                };
                d.set_item(*col, or_nan(v))?;
            }
            if let Row::Failed { reason, .. } = r {
                d.set_item("error", reason)?;
            }
            list.append(d)?;
        }
        Ok(list)
    }

    /// One column over all rows as a float64 array (NaN where failed or absent).
    fn column<'py>(
        &self,
        py: Python<'py>,
        #[pyo3(from_py_with = batch_column_arg)] name: String,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let name = name.as_str();
        let cols = columns(self.version);
        if !cols.contains(&name) {
            return Err(value_error(format!(
                "column: `{name}` is not a {} column; expected one of {}",
                version_name(self.version),
                cols.join(", ")
            )));
        }
        let values = self
            .rows
            .iter()
            .map(|r| match r {
                Row::Scored(s) => column_value(s, name).unwrap_or(f64::NAN),
                Row::Failed { .. } => f64::NAN,
            })
            .collect();
        Ok(PyArray1::from_vec(py, values))
    }

    /// Failed rows: token → reason.
    fn errors(&self) -> HashMap<String, String> {
        self.rows
            .iter()
            .filter_map(|r| match r {
                Row::Failed { token, reason, .. } => Some((token.clone(), reason.clone())),
                Row::Scored(_) => None,
            })
            .collect()
    }

    /// The dataset table as NAVSIM computes it (the mean of every column over the valid rows,
    /// EC over the rows that have one): `{"version", "rows", "failed", "means": {column:
    /// mean}, "counts": {column: n}}`; a mean over no value is NaN.
    fn summary_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.summary();
        let d = PyDict::new(py);
        d.set_item("version", self.version())?;
        d.set_item("rows", s.rows)?;
        d.set_item("failed", s.failed)?;
        let means = PyDict::new(py);
        let counts = PyDict::new(py);
        for (col, mean, n) in &s.means {
            means.set_item(*col, *mean)?;
            counts.set_item(*col, *n)?;
        }
        d.set_item("means", means)?;
        d.set_item("counts", counts)?;
        Ok(d)
    }

    /// The table as `focusdrive pdm score` prints it.
    fn table(&self) -> String {
        self.summary().to_string()
    }

    fn __repr__(&self) -> String {
        let s = self.summary();
        format!(
            "Batch(version={:?}, rows={}, failed={})",
            self.version(),
            s.rows,
            s.failed
        )
    }
}

fn scene_read_error(e: SceneError) -> PyErr {
    match e {
        SceneError::Io { .. } => os_error(e),
        other => value_error(other),
    }
}

/// Reads and prepares every scene of a JSONL file in parallel; errors name the file and line.
#[pyfunction]
#[pyo3(text_signature = "(path)")]
fn read_scenes(py: Python<'_>, path: PathBuf) -> PyResult<Vec<PyScene>> {
    py.detach(|| {
        let scenes = read_scenes_numbered(&path).map_err(scene_read_error)?;
        let file = path.display().to_string();
        scenes
            .into_par_iter()
            .map(|(line, s)| {
                let prepared = PreparedScene::new(s)
                    .map_err(|e| value_error(format!("{file} line {line}: {e}")))?;
                Ok(PyScene {
                    scorer: Arc::new(Scorer::new(prepared)),
                })
            })
            .collect()
    })
}

/// Reads a trajectory JSONL file (`{"token", "poses"}` per line): token → `(N, 3)` array.
#[pyfunction]
#[pyo3(name = "read_trajectories", text_signature = "(path)")]
fn read_trajectories_file<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let lines = py
        .detach(|| read_trajectories(&path))
        .map_err(scene_read_error)?;
    let d = PyDict::new(py);
    for t in lines {
        let poses = t.poses.iter().map(|p| [p.x, p.y, p.heading]);
        d.set_item(t.token, arrays::matrix(py, poses)?)?;
    }
    Ok(d)
}

/// Adds the scorer's classes and functions to the extension module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScene>()?;
    m.add_class::<PyScorer>()?;
    m.add_class::<PyBatch>()?;
    m.add_function(wrap_pyfunction!(read_scenes, m)?)?;
    m.add_function(wrap_pyfunction!(read_trajectories_file, m)?)?;
    Ok(())
}
