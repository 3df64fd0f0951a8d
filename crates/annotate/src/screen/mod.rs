//! Screening: which scenes and objects a person should review (App. A.3.1, "candidate
//! construction").
//!
//! What it is: a set of [`CandidateSource`]s run over every sample of a split. Each source
//! proposes [`Candidate`]s — an object (or image location) with a suggested category and
//! description, the rule that fired, a score in [0, 1] for ranking and the cue values —
//! from one [`ScreenInput`]: the planning sample, its PDM scene, the image and the shared
//! ego-frame [`SceneView`]. [`screen_split`] fills in each candidate's cell on the sample's
//! own patch grid (the 34×60 planning grid at 1920×1080, [`PatchGrid::for_image`]), keeps
//! the best [`max_candidates`](crate::ScreenConfig::max_candidates) per scene and writes everything to the store,
//! where screening the same split twice changes nothing.
//!
//! The sources here are the physical ones: [`RiskSource`] (time to collision, safety field,
//! post-encroachment time) and [`TrafficControlSource`] (red lights on the route, crossing
//! and merging users the ego yields to). Where the paper asks a large external VLM for
//! traffic-control and yielding proposals we use these rules and, later, the FocusDrive
//! model's own focus span: a third source implementing [`CandidateSource`] with
//! [`Source::Model`], whose candidates the store and the review pages already handle.
//! What it is not: the human review (see [`crate::server`]).

mod risk;
mod traffic;
mod view;

pub use risk::RiskSource;
pub use traffic::TrafficControlSource;
pub use view::{class_of, ObjectView, RedLightView, SceneView, TRACK_DT};

use crate::config::ScreenConfig;
use crate::error::AnnotateError;
use crate::store::{SceneFacts, ScreenCounts, ScreenedScene, Store};
use focusdrive_data::sample::{FocusCategory, ObjectLabel};
use focusdrive_data::{PlanningSample, Split};
use focusdrive_format::PatchGrid;
use focusdrive_pdm::scene::Scene;
use serde::Serialize;
use std::path::Path;

/// Where a candidate came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// Physical risk cues: TTC, safety field, interaction.
    Risk,
    /// Traffic control and yielding: lights, crossing and merging users.
    TrafficControl,
    /// The FocusDrive model's own focus span.
    Model,
}

impl Source {
    /// Every source.
    pub const ALL: [Source; 3] = [Source::Risk, Source::TrafficControl, Source::Model];

    /// The stored name (`traffic_control`).
    pub fn name(self) -> &'static str {
        match self {
            Source::Risk => "risk",
            Source::TrafficControl => "traffic_control",
            Source::Model => "model",
        }
    }

    /// The printed name (`Traffic control`).
    pub fn label(self) -> &'static str {
        match self {
            Source::Risk => "Risk",
            Source::TrafficControl => "Traffic control",
            Source::Model => "Model",
        }
    }

    /// The source of a stored name.
    pub fn from_name(name: &str) -> Option<Source> {
        Source::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// A proposed focus object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Candidate {
    /// Its source.
    pub source: Source,
    /// Identifies the object within the scene and source (a track token, `light:<id>`,
    /// `cell:<n>`): what makes re-screening update rather than duplicate.
    pub object_key: String,
    /// The rule that fired (`ttc`, `safety_field`, `interaction`, `red_light`,
    /// `yield_crossing`, `yield_merging`, `yield_oncoming`, `focus_span`, …).
    pub rule: String,
    /// Suggested category.
    pub category: FocusCategory,
    /// Suggested description, e.g. `white car`.
    pub description: String,
    /// Relative position, e.g. `ahead in the ego lane, 18 m away`.
    pub relative_position: String,
    /// Image box `[u0, v0, u1, v1]`, px, when known.
    pub image_box: Option<[f64; 4]>,
    /// Normalised image location; when absent the box centre is used.
    pub location: Option<[f64; 2]>,
    /// Cell on the sample's grid (filled in by [`screen_split`]; sources leave it `None`).
    pub cell: Option<u32>,
    /// Score in [0, 1] (ranking only).
    pub score: f64,
    /// Time to collision, s.
    pub ttc_s: Option<f64>,
    /// Safety-field force.
    pub safety_field: Option<f64>,
    /// Post-encroachment time, s.
    pub pet_s: Option<f64>,
}

/// What a source sees of one sample.
#[derive(Debug, Clone, Copy)]
pub struct ScreenInput<'a> {
    /// The planning sample.
    pub sample: &'a PlanningSample,
    /// Its PDM scene.
    pub scene: &'a Scene,
    /// The front image on disk.
    pub image_path: &'a Path,
    /// The sample's patch grid.
    pub grid: &'a PatchGrid,
    /// The ego-frame view shared by the sources.
    pub view: &'a SceneView,
    /// The configuration.
    pub config: &'a ScreenConfig,
}

/// A proposer of candidates.
pub trait CandidateSource {
    /// Which source its candidates are.
    fn source(&self) -> Source;
    /// The candidates of one sample (any order; cells are filled in by the caller).
    fn propose(&self, input: &ScreenInput) -> Result<Vec<Candidate>, AnnotateError>;
}

/// A candidate for object `o`: box, description and category from the sample's own label
/// when it has one for this track (the warm-up objects carry boxes drawn on the image), else
/// the projection of its 3-D box and a generic noun; no cue values. `None` when the camera
/// shows no part of it.
pub(crate) fn object_candidate(
    input: &ScreenInput,
    o: &ObjectView,
    source: Source,
    rule: &str,
    score: f64,
) -> Option<Candidate> {
    let (category, description, image_box) =
        match input.sample.objects.iter().find(|l| l.token == o.token) {
            Some(label) => (
                label.category,
                label.description.clone(),
                Some(label.image_box),
            ),
            None => {
                let image_box = match &input.view.camera {
                    Some(cam) => Some(cam.image_box(o.pose, o.length, o.width, (0.0, o.height))?),
                    None => None,
                };
                (
                    focusdrive_world::describe::category(o.class),
                    o.class.noun().to_string(),
                    image_box,
                )
            }
        };
    Some(Candidate {
        source,
        object_key: o.token.clone(),
        rule: rule.into(),
        category,
        description,
        relative_position: focusdrive_world::describe::relative_position(
            o.pose,
            o.velocity,
            o.in_corridor(),
        ),
        image_box,
        location: None,
        cell: None,
        score,
        ttc_s: None,
        safety_field: None,
        pet_s: None,
    })
}

/// The labelled object of `category` nearest the image's vertical centre line.
pub(crate) fn labelled_near_centre(
    sample: &PlanningSample,
    category: FocusCategory,
) -> Option<&ObjectLabel> {
    sample
        .objects
        .iter()
        .filter(|o| o.category == category)
        .min_by(|a, b| {
            (a.location[0] - 0.5)
                .abs()
                .total_cmp(&(b.location[0] - 0.5).abs())
        })
}

/// The normalised location of a candidate (its own, else its box centre).
fn location_of(c: &Candidate, sample: &PlanningSample) -> Option<[f64; 2]> {
    c.location.or_else(|| {
        c.image_box.map(|[u0, v0, u1, v1]| {
            [
                ((u0 + u1) / 2.0 / sample.image_width as f64).clamp(0.0, 1.0),
                ((v0 + v1) / 2.0 / sample.image_height as f64).clamp(0.0, 1.0),
            ]
        })
    })
}

/// Whether a scene is queued twice: every n-th by a hash of its token.
fn double_review(token: &str, every: u32) -> bool {
    use sha2::Digest;
    let h = sha2::Sha256::digest(token.as_bytes());
    let x = u32::from_le_bytes([h[0], h[1], h[2], h[3]]);
    every > 0 && x % every == 0
}

/// Screens one sample: every source's candidates with cells, best first, truncated.
pub fn screen_sample(
    split: &Split,
    index: usize,
    sources: &[&dyn CandidateSource],
    config: &ScreenConfig,
) -> Result<ScreenedScene, AnnotateError> {
    let sample = &split.samples[index];
    let scene = &split.scenes[index];
    let sample_err = |field: &str, problem: String| AnnotateError::Sample {
        token: sample.token.clone(),
        field: field.into(),
        problem,
    };
    let grid = PatchGrid::for_image(sample.image_width, sample.image_height)
        .map_err(|e| sample_err("image_width", e.to_string()))?;
    let view = SceneView::new(sample, scene, config);
    let image_path = split.image_path(sample);
    let input = ScreenInput {
        sample,
        scene,
        image_path: &image_path,
        grid: &grid,
        view: &view,
        config,
    };
    let mut candidates = Vec::new();
    for source in sources {
        for mut c in source.propose(&input)? {
            if c.source != source.source() {
                return Err(AnnotateError::Source {
                    source_name: source.source().name(),
                    token: sample.token.clone(),
                    problem: format!("proposed a {} candidate", c.source.name()),
                });
            }
            let location = location_of(&c, sample);
            c.cell = match location {
                Some([u, v]) => {
                    Some(
                        grid.cell_of_normalised(u, v)
                            .map_err(|e| AnnotateError::Source {
                                source_name: c.source.name(),
                                token: sample.token.clone(),
                                problem: format!("candidate `{}`: {e}", c.object_key),
                            })?,
                    )
                }
                None => None,
            };
            c.location = location;
            candidates.push(c);
        }
    }
    candidates.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then_with(|| a.source.name().cmp(b.source.name()))
            .then_with(|| a.object_key.cmp(&b.object_key))
    });
    candidates.truncate(config.max_candidates);
    let ego_path = match &view.camera {
        Some(cam) => cam.ground_polyline(
            &view
                .ego_track
                .iter()
                .map(|p| p.pose.pos())
                .collect::<Vec<_>>(),
        ),
        None => Vec::new(),
    };
    Ok(ScreenedScene {
        token: sample.token.clone(),
        image: sample.image.clone(),
        facts: SceneFacts {
            image_width: sample.image_width,
            image_height: sample.image_height,
            grid_rows: grid.rows,
            grid_cols: grid.cols,
            speed_action: sample.meta_action.map(|m| m.speed.text().to_string()),
            plan: sample.meta_action.map(|m| m.plan_text()),
            ego_path,
        },
        double_review: !candidates.is_empty()
            && double_review(&sample.token, config.double_review_every),
        candidates,
    })
}

/// What a screening run did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScreenReport {
    /// The split.
    pub split: String,
    /// Samples screened.
    pub samples: usize,
    /// Samples with at least one candidate.
    pub with_candidates: usize,
    /// Candidates kept, per source name.
    pub by_source: Vec<(String, usize)>,
    /// What changed in the database.
    pub counts: ScreenCounts,
}

/// The data root a split folder belongs to (its parent, canonicalised).
fn data_root_of(split: &Split) -> Result<std::path::PathBuf, AnnotateError> {
    let dir = std::fs::canonicalize(&split.dir).map_err(|e| AnnotateError::io(&split.dir, e))?;
    Ok(dir.parent().map_or(dir.clone(), Path::to_path_buf))
}

/// The check every sample's image passes before screening or serving: a complete PNG or
/// JPEG of the sample's `image_width × image_height`, within the read limits
/// (`focusdrive_imageio::check_image`); its header gives the real MIME type.
pub fn check_sample_image(
    split: &Split,
    sample: &PlanningSample,
) -> Result<focusdrive_imageio::ImageHeader, AnnotateError> {
    focusdrive_imageio::check_image(
        &split.image_path(sample),
        Some((sample.image_width, sample.image_height)),
        &focusdrive_imageio::ReadLimits::default(),
    )
    .map_err(|e| AnnotateError::Sample {
        token: sample.token.clone(),
        field: "image".into(),
        problem: e.to_string(),
    })
}

/// Screens every sample of `split` (named `split_name`) with `sources` into `store`: every
/// image is checked first ([`check_sample_image`]), and an empty split is refused, before
/// anything is written; the database must not have been screened from another data root.
pub fn screen_split(
    store: &mut Store,
    split: &Split,
    split_name: &str,
    sources: &[&dyn CandidateSource],
    config: &ScreenConfig,
) -> Result<ScreenReport, AnnotateError> {
    let root = data_root_of(split)?;
    if split.samples.is_empty() {
        return Err(AnnotateError::DataFolder {
            path: split.dir.clone(),
            problem: "the split holds no samples; there is nothing to screen".into(),
        });
    }
    for sample in &split.samples {
        check_sample_image(split, sample)?;
    }
    let mut scenes = Vec::with_capacity(split.samples.len());
    for i in 0..split.samples.len() {
        scenes.push(screen_sample(split, i, sources, config)?);
    }
    let kinds: Vec<Source> = sources.iter().map(|s| s.source()).collect();
    let by_source = kinds
        .iter()
        .map(|k| {
            let n = scenes
                .iter()
                .flat_map(|s| &s.candidates)
                .filter(|c| c.source == *k)
                .count();
            (k.name().to_string(), n)
        })
        .collect();
    // The configuration is plain numbers: it always serialises.
    let config_json = serde_json::to_string(config).unwrap_or_default();
    let counts = store.write_screening(&root, split_name, &scenes, &kinds, &config_json)?;
    tracing::info!(split = split_name, ?counts, "screened");
    Ok(ScreenReport {
        split: split_name.into(),
        samples: scenes.len(),
        with_candidates: scenes.iter().filter(|s| !s.candidates.is_empty()).count(),
        by_source,
        counts,
    })
}
