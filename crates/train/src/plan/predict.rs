//! Planning inference: the completion of one sample, read back into focus, plan and waypoints.
//!
//! What it is: App. A.3.3's evaluation protocol for one scene — the planning prompt with the
//! front image, deterministic (greedy) decoding of text and references
//! (`focusdrive_model::padt::generate_mixed_batch`, scenes batched), the completion printed with `<|VRT_k|>` and parsed
//! with the protocol's parser (`focusdrive_format::parse_planning`: a short answer is padded by
//! repeating its last waypoint when at least one was read; no waypoint → unparseable).
//! What it is not: scoring ([`super::eval`]).

use super::data::PlanSet;
use super::encode::plan_prompt;
use crate::error::Result;
use crate::frame::fit_frame;
use focusdrive_data::PlanningSample;
use focusdrive_format::{parse_planning, FocusTarget, ParsedCompletion, PatchGrid, Variant};
use focusdrive_model::model::ImageInput;
use focusdrive_model::padt::{generate_mixed_batch, FocusPrompt};
use focusdrive_model::qwen3vl::{Prompts, SamplingOptions, MAX_NEW_TOKENS};
use focusdrive_model::FocusDriveModel;
use serde::Serialize;

/// Decoding limits of plan inference (greedy).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct DecodeSettings {
    /// Upper bound on generated tokens (the paper's rollouts use 512).
    pub max_new_tokens: usize,
    /// Scenes decoded together as one padded batch (results do not depend on it).
    pub batch: usize,
}

impl Default for DecodeSettings {
    fn default() -> Self {
        Self {
            max_new_tokens: 512,
            batch: 8,
        }
    }
}

impl DecodeSettings {
    /// Checks the limits before any work, naming the field: `max_new_tokens` in
    /// 1..=[`MAX_NEW_TOKENS`] (the model crate's bound: the KV cache is allocated for it),
    /// `batch` at least 1.
    pub fn validate(&self) -> crate::Result<()> {
        if self.max_new_tokens == 0 {
            return Err(crate::TrainError::InvalidSetting {
                field: "max_new_tokens",
                value: "0".into(),
                expected: "at least 1",
            });
        }
        if self.max_new_tokens > MAX_NEW_TOKENS {
            return Err(crate::TrainError::TooLarge {
                field: "max_new_tokens",
                value: self.max_new_tokens.to_string(),
                max: MAX_NEW_TOKENS as u64,
            });
        }
        if self.batch == 0 {
            return Err(crate::TrainError::InvalidSetting {
                field: "batch",
                value: "0".into(),
                expected: "at least 1",
            });
        }
        Ok(())
    }
}

/// How a completion read back.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum ParseOutcome {
    /// All 8 waypoints were read.
    Parsed,
    /// 1–7 waypoints were read; the tail repeats the last one.
    Padded {
        /// Waypoints read before padding.
        read: usize,
    },
    /// No waypoint could be read; the scene scores 0.
    Unparseable {
        /// Why (the parser's typed error, printed).
        reason: String,
    },
}

/// One sample's prediction.
#[derive(Debug, Clone, Serialize)]
pub struct PlanPrediction {
    /// Sample token.
    pub token: String,
    /// The completion, references printed as `<|VRT_k|>`, stop token dropped.
    pub completion: String,
    /// Generated tokens (the stop token included when hit).
    pub generated_tokens: usize,
    /// How it parsed.
    pub outcome: ParseOutcome,
    /// The parsed completion (padded to 8 waypoints), unless unparseable.
    pub parsed: Option<ParsedCompletion>,
    /// The focus reference cell, when the completion has one that names a cell of the image.
    pub focus_cell: Option<u32>,
}

impl PlanPrediction {
    /// Reads a completion of `token` on an image of `n_cells` cells.
    pub fn from_completion(
        token: &str,
        completion: String,
        generated_tokens: usize,
        n_cells: usize,
    ) -> Self {
        let (outcome, parsed) = match parse_planning(&completion) {
            Ok(p) if p.read == focusdrive_format::NUM_WAYPOINTS => (ParseOutcome::Parsed, Some(p)),
            Ok(p) => (ParseOutcome::Padded { read: p.read }, Some(p)),
            Err(e) => (
                ParseOutcome::Unparseable {
                    reason: e.to_string(),
                },
                None,
            ),
        };
        let focus_cell = parsed
            .as_ref()
            .and_then(|p| p.focus.as_ref())
            .and_then(|f| match f.target {
                Some(FocusTarget::Reference(k)) if (k as usize) < n_cells => Some(k),
                _ => None,
            });
        Self {
            token: token.to_string(),
            completion,
            generated_tokens,
            outcome,
            parsed,
            focus_cell,
        }
    }

    /// Whether the completion carries a focus span.
    pub fn has_focus(&self) -> bool {
        self.parsed.as_ref().is_some_and(|p| p.focus.is_some())
    }

    /// How many focus spans the completion carries (0 when it did not parse).
    pub fn focus_count(&self) -> usize {
        self.parsed.as_ref().map_or(0, |p| p.focus_count())
    }
}

/// The prompt ids of sample `i` for `model`'s variant, with its processed image.
pub fn prompt_inputs(
    model: &FocusDriveModel,
    set: &PlanSet,
    i: usize,
    variant: Variant,
) -> Result<(Vec<u32>, ImageInput)> {
    let image = set.image(model, i)?;
    let ids = model
        .codec
        .prompt_ids(&plan_prompt(set.sample(i), variant)?, &image)?;
    Ok((ids, image))
}

/// Greedy prediction of sample `i`.
pub fn predict(
    model: &FocusDriveModel,
    set: &PlanSet,
    i: usize,
    decode: DecodeSettings,
) -> Result<PlanPrediction> {
    let mut one = predict_batch(model, set, &[i], decode)?;
    Ok(one.remove(0))
}

/// Greedy predictions of the samples `indices`, decoded as one padded batch (each row as it
/// would be alone: `focusdrive_model::padt::generate_mixed_batch`).
pub fn predict_batch(
    model: &FocusDriveModel,
    set: &PlanSet,
    indices: &[usize],
    decode: DecodeSettings,
) -> Result<Vec<PlanPrediction>> {
    let inputs = indices
        .iter()
        .map(|&i| {
            let (ids, image) = prompt_inputs(model, set, i, model.variant())?;
            Ok((set.sample(i).token.as_str(), ids, image))
        })
        .collect::<Result<Vec<_>>>()?;
    decode_rows(model, &inputs, decode)
}

/// Greedy prediction of `sample` from its front image `img` (any size: resized as the model's
/// frame setting says), with the patch grid its focus cell refers to — for a sample outside a
/// split folder, such as the annotation tool's model proposals.
pub fn predict_image(
    model: &FocusDriveModel,
    sample: &PlanningSample,
    img: image::RgbImage,
    decode: DecodeSettings,
) -> Result<(PlanPrediction, PatchGrid)> {
    let image = model.codec.image(&fit_frame(model, img), model.device())?;
    let ids = model
        .codec
        .prompt_ids(&plan_prompt(sample, model.variant())?, &image)?;
    let grid = image.cells;
    let mut out = decode_rows(model, &[(sample.token.as_str(), ids, image)], decode)?;
    Ok((out.remove(0), grid))
}

/// Greedy decoding of `(token, prompt ids, image)` rows as one padded batch, read back.
fn decode_rows(
    model: &FocusDriveModel,
    rows: &[(&str, Vec<u32>, ImageInput)],
    decode: DecodeSettings,
) -> Result<Vec<PlanPrediction>> {
    let prompts: Vec<FocusPrompt<'_>> = rows
        .iter()
        .map(|(_, ids, image)| FocusPrompt {
            ids,
            pixel_values: &image.pixel_values,
            grid: image.grid,
        })
        .collect();
    let stops = model.codec.stop_ids();
    let params = SamplingOptions::greedy(decode.max_new_tokens, stops.clone());
    let outs = generate_mixed_batch(&model.network, &Prompts::PerRow(&prompts), &params, &[])?;
    outs.into_iter()
        .zip(rows)
        .map(|(out, (token, _, image))| {
            let text_ids: Vec<u32> = out
                .tokens
                .iter()
                .map(|t| t.id)
                .filter(|id| !stops.contains(id))
                .collect();
            let completion = model.codec.decode(&text_ids, image)?;
            Ok(PlanPrediction::from_completion(
                token,
                completion,
                out.tokens.len(),
                image.num_cells(),
            ))
        })
        .collect()
}
