//! `focusdrive.json`: what a FocusDrive model directory holds beyond its Qwen3-VL part.
//!
//! What it is: the architecture of the FocusDrive heads — the format variant and reference
//! head ([`PadtConfig`]), the optional gaze adapter ([`GazeAdapterConfig`]) and the frame size
//! images are resized to before the processor — and nothing else. Training settings (learning
//! rates, loss weights, schedules) belong to a run's config, never here, so one model directory
//! serves gaze training, warm-up, SFT, GRPO and inference alike.
//! What it is not: the Qwen3-VL config (`config.json`, read by [`crate::qwen3vl`]).

use crate::error::{ModelError, Result};
use crate::gaze::{GazeAdapterConfig, MAX_ADAPTER_CHANNELS, MAX_ADAPTER_OUT_SIDE};
use crate::padt::PadtConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The name of the description in a model directory.
pub const DESCRIPTION_FILE: &str = "focusdrive.json";

/// The description format this build writes and reads.
pub const DESCRIPTION_VERSION: u32 = 2;

/// The FocusDrive part of a model directory (`focusdrive.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelDescription {
    /// [`DESCRIPTION_VERSION`] of the writer.
    pub format_version: u32,
    /// Format variant and reference head.
    pub padt: PadtConfig,
    /// The gaze readout, when the model has one (gaze models; `None` for planners).
    pub gaze_adapter: Option<GazeAdapterConfig>,
    /// `[W, H]` every image is resized to (Pillow bilinear) before the processor; the gaze
    /// model uses 1024×576 (App. A.2.1); `None` keeps images as they are (planning: the
    /// 1920×1080 front camera, processed at 1920×1088).
    pub frame: Option<[u32; 2]>,
}

impl Default for ModelDescription {
    /// A FocusDrive planner: prototype references, no gaze adapter, images as they are.
    fn default() -> Self {
        Self {
            format_version: DESCRIPTION_VERSION,
            padt: PadtConfig::default(),
            gaze_adapter: None,
            frame: None,
        }
    }
}

impl ModelDescription {
    /// Checks values a model cannot be built from, naming the field.
    pub fn validate(&self, path: &Path) -> Result<()> {
        let bad = |field: &str, message: String| {
            Err(ModelError::Description {
                path: path.to_path_buf(),
                field: field.into(),
                message,
            })
        };
        if self.format_version != DESCRIPTION_VERSION {
            return bad(
                "format_version",
                format!(
                    "{} is not supported; this build reads version {DESCRIPTION_VERSION}",
                    self.format_version
                ),
            );
        }
        if let Some([w, h]) = self.frame {
            let block = focusdrive_format::grid::FACTOR;
            if w < block || h < block {
                return bad(
                    "frame",
                    format!("[{w}, {h}]: both sides must be at least {block} px (one merged patch block)"),
                );
            }
            if let Err(e) = focusdrive_format::PatchGrid::for_image(w, h) {
                return bad("frame", format!("[{w}, {h}]: {e}"));
            }
        }
        if let Some(g) = &self.gaze_adapter {
            if g.channels == 0 {
                return bad("gaze_adapter.channels", "0; at least 1 is needed".into());
            }
            if g.channels > MAX_ADAPTER_CHANNELS {
                return bad(
                    "gaze_adapter.channels",
                    format!("{}: at most {MAX_ADAPTER_CHANNELS}", g.channels),
                );
            }
            if g.out_size.contains(&0) {
                return bad(
                    "gaze_adapter.out_size",
                    format!("{:?}: both sides must be at least 1", g.out_size),
                );
            }
            if g.out_size.iter().any(|&s| s > MAX_ADAPTER_OUT_SIDE) {
                return bad(
                    "gaze_adapter.out_size",
                    format!("{:?}: each side at most {MAX_ADAPTER_OUT_SIDE}", g.out_size),
                );
            }
            if !self.padt.has_references() {
                return bad(
                    "gaze_adapter",
                    format!(
                        "the gaze readout reads reference scores, but variant `{}` has no references",
                        self.padt.variant
                    ),
                );
            }
        }
        if self.padt.rank == 0 {
            return bad(
                "padt.rank",
                "0; the projector needs a rank ≥ 1 (PaDT uses 64)".into(),
            );
        }
        if self.padt.variant.learned_ids() && self.padt.learned_id_rows == 0 {
            return bad(
                "padt.learned_id_rows",
                "0; the learned-id variant needs one row per reference cell".into(),
            );
        }
        Ok(())
    }

    /// Reads and checks `dir/focusdrive.json`; `None` when the directory has none (a plain
    /// Hugging Face Qwen3-VL directory).
    pub fn read(dir: &Path) -> Result<Option<Self>> {
        let path = dir.join(DESCRIPTION_FILE);
        if !path.is_file() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path).map_err(|e| ModelError::io(&path, e))?;
        let mut de = serde_json::Deserializer::from_str(&text);
        let desc: Self =
            serde_path_to_error::deserialize(&mut de).map_err(|e| ModelError::Description {
                path: path.clone(),
                field: e.path().to_string(),
                message: e.inner().to_string(),
            })?;
        desc.validate(&path)?;
        Ok(Some(desc))
    }

    /// The JSON text written to `focusdrive.json`.
    pub fn to_json(&self) -> String {
        // Plain data (numbers, strings, enums) always serialises.
        serde_json::to_string_pretty(self).unwrap_or_default() + "\n"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use focusdrive_format::Variant;

    #[test]
    fn round_trips_and_names_bad_fields() {
        let dir = tempfile::tempdir().unwrap();
        let mut d = ModelDescription {
            gaze_adapter: Some(GazeAdapterConfig::default()),
            frame: Some([1024, 576]),
            ..ModelDescription::default()
        };
        std::fs::write(dir.path().join(DESCRIPTION_FILE), d.to_json()).unwrap();
        assert_eq!(ModelDescription::read(dir.path()).unwrap(), Some(d.clone()));
        d.frame = Some([0, 0]);
        std::fs::write(dir.path().join(DESCRIPTION_FILE), d.to_json()).unwrap();
        let err = ModelDescription::read(dir.path()).unwrap_err();
        assert!(
            matches!(&err, ModelError::Description { field, .. } if field == "frame"),
            "{err}"
        );
        d.frame = None;
        d.padt.variant = Variant::TextCot;
        std::fs::write(dir.path().join(DESCRIPTION_FILE), d.to_json()).unwrap();
        let err = ModelDescription::read(dir.path()).unwrap_err();
        assert!(
            matches!(&err, ModelError::Description { field, .. } if field == "gaze_adapter"),
            "{err}"
        );
        std::fs::write(
            dir.path().join(DESCRIPTION_FILE),
            r#"{"format_version": 2, "padt": {"rank": 64, "ln_eps": 1e-5, "variant": "focusdrive", "learned_id_rows": 2040}, "gaze_adapter": null, "frame": null, "gaze_weight": 3.0}"#,
        )
        .unwrap();
        let err = ModelDescription::read(dir.path()).unwrap_err().to_string();
        assert!(err.contains("gaze_weight"), "{err}");
        assert_eq!(
            ModelDescription::read(&dir.path().join("none")).unwrap(),
            None
        );
    }
}
