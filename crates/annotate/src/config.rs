//! Screening configuration: every threshold of the candidate sources, the camera mount used
//! to project boxes and paths into the front image, and how many scenes get a second review.
//!
//! What it is: one serde struct whose defaults are the library's (the CLI passes a JSON file
//! through [`ScreenConfig::from_json_file`] and never repeats a default). The risk defaults
//! are the world's ([`focusdrive_world::risk`]: TTC 3 s, field force 30); the camera defaults
//! are the world's front camera, whose focal length follows NAVSIM's CAM_F0. The rest are
//! ours and named as such where they are defined.
//! What it is not: the server's settings (see [`crate::server::ServerConfig`]).

use crate::error::AnnotateError;
use focusdrive_world::risk::{self, interaction};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Thresholds and settings of the screening.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScreenConfig {
    /// Time to collision below which the `ttc` rule fires, s.
    pub ttc_s: f64,
    /// Safety-field force above which the `safety_field` rule fires (the world's units).
    pub safety_field: f64,
    /// Post-encroachment time below which the `interaction` rule fires, s.
    pub pet_s: f64,
    /// Margin added to both bodies' half-widths for the post-encroachment discs, m (ours).
    pub pet_margin_m: f64,
    /// Margin beyond the two half-widths that makes the ego's lane corridor, m (the world's 0.3).
    pub corridor_margin_m: f64,
    /// Lateral band beyond the corridor where the safety field applies, m (the world's 1.0).
    pub near_path_m: f64,
    /// A red light is a candidate when its lane connector starts at most this far ahead of
    /// the ego's front bumper along the route, m (ours: the world flags lights within 60 m of
    /// its stop line, which lies 4 m — crosswalk and margin — before the connector).
    pub light_range_m: f64,
    /// Crossing or merging users are yielding candidates when they enter the ego's route at
    /// most this far ahead of its front bumper, m (ours).
    pub yield_range_m: f64,
    /// …and the recorded ego reaches that point no earlier than this many seconds before them
    /// (or never within the 4 s recording), s (ours).
    pub yield_lead_s: f64,
    /// Most candidates kept per scene, highest score first.
    pub max_candidates: usize,
    /// Every n-th scene (by a hash of its token) is queued twice, for two annotators, so that
    /// agreement can be measured; 0 queues every scene once (the paper's single annotator).
    pub double_review_every: u32,
    /// The front camera.
    pub camera: CameraMount,
}

impl Default for ScreenConfig {
    fn default() -> Self {
        Self {
            ttc_s: risk::TAU_TTC,
            safety_field: risk::TAU_FIELD,
            pet_s: interaction::TAU_PET,
            pet_margin_m: 0.5,
            corridor_margin_m: 0.3,
            near_path_m: risk::NEAR_PATH_M,
            light_range_m: 64.0,
            yield_range_m: 40.0,
            yield_lead_s: 1.0,
            max_candidates: 6,
            double_review_every: 0,
            camera: CameraMount::default(),
        }
    }
}

/// Where the front camera sits on the ego: a pinhole looking along the heading, no pitch or
/// roll; the intrinsics come from each sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraMount {
    /// Distance ahead of the rear axle, m.
    pub forward_m: f64,
    /// Height above the ground, m.
    pub height_m: f64,
    /// Near clipping distance, m.
    pub near_m: f64,
}

impl Default for CameraMount {
    fn default() -> Self {
        Self {
            forward_m: focusdrive_world::camera::MOUNT_X,
            height_m: focusdrive_world::camera::MOUNT_HEIGHT,
            near_m: focusdrive_world::camera::NEAR,
        }
    }
}

impl ScreenConfig {
    /// Reads a JSON configuration; missing fields take their defaults, unknown ones are errors.
    pub fn from_json_file(path: &Path) -> Result<Self, AnnotateError> {
        let text = std::fs::read_to_string(path).map_err(|e| AnnotateError::io(path, e))?;
        let mut de = serde_json::Deserializer::from_str(&text);
        let config: ScreenConfig = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let parts = focusdrive_pdm::scene::json_error_parts(&e);
            AnnotateError::Config {
                path: path.to_path_buf(),
                field: parts.field,
                problem: format!(
                    "{} (line {}, column {})",
                    parts.problem,
                    e.inner().line(),
                    e.inner().column()
                ),
            }
        })?;
        config
            .validate()
            .map_err(|(field, problem)| AnnotateError::Config {
                path: path.to_path_buf(),
                field: field.into(),
                problem,
            })?;
        Ok(config)
    }

    /// Checks that every threshold is finite and of the right sign.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let positive = [
            ("ttc_s", self.ttc_s),
            ("safety_field", self.safety_field),
            ("pet_s", self.pet_s),
            ("light_range_m", self.light_range_m),
            ("yield_range_m", self.yield_range_m),
            ("camera.height_m", self.camera.height_m),
            ("camera.near_m", self.camera.near_m),
        ];
        let non_negative = [
            ("pet_margin_m", self.pet_margin_m),
            ("corridor_margin_m", self.corridor_margin_m),
            ("near_path_m", self.near_path_m),
            ("yield_lead_s", self.yield_lead_s),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((field, format!("expected a positive number, got {v}")));
            }
        }
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err((field, format!("expected a number ≥ 0, got {v}")));
            }
        }
        if !self.camera.forward_m.is_finite() {
            return Err(("camera.forward_m", "expected a finite number".into()));
        }
        if self.max_candidates == 0 {
            return Err(("max_candidates", "expected at least 1".into()));
        }
        Ok(())
    }
}
