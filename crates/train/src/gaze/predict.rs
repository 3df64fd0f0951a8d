//! Gaze inference: one forward pass to a heatmap, and the greedy focus explanation.
//!
//! What it is: App. A.2.2 at test time — the chat prompt with the frame and its scene, then the
//! fixed scaffold (`…safety-critical object `); the hidden state of the scaffold's last token is
//! read out (`Ĝ = σ(f_φ(P(I)·h_{t*}))`), and, for `explain`, the completion is decoded greedily
//! (focus span with its `<|VRT_k|>`, then the explanation).
//! What it is not: training ([`super::task`]) or scoring ([`super::eval`]).

use super::example::{prompt_ids, scaffold_ids};
use crate::error::Result;
use crate::frame::fit_frame;
use focusdrive_model::gaze::sigmoid;
use focusdrive_model::padt::generate_mixed;
use focusdrive_model::qwen3vl::SamplingOptions;
use focusdrive_model::FocusDriveModel;
use image::RgbImage;

/// `Ĝ` `(H_g, W_g)` in (0, 1), row-major, for a frame (resized to the model's frame first) and
/// its scene description.
pub fn predict(model: &FocusDriveModel, frame: &RgbImage, scene: &str) -> Result<Vec<f32>> {
    let frame = fit_frame(model, frame.clone());
    let image = model.codec.image(&frame, model.device())?;
    let mut ids = prompt_ids(model, &image, scene)?;
    ids.extend(scaffold_ids(model, &image)?);
    let out = model.forward_one(&ids, &image)?;
    let logits = model.gaze_logits(&out, 0, ids.len() - 1, &image)?;
    Ok(sigmoid(&logits.get(0)?)?.flatten_all()?.to_vec1::<f32>()?)
}

/// The greedy completion of the gaze prompt, as text with `<|VRT_k|>` printed; at most
/// `max_new_tokens` tokens.
pub fn explain(
    model: &FocusDriveModel,
    frame: &RgbImage,
    scene: &str,
    max_new_tokens: usize,
) -> Result<String> {
    let frame = fit_frame(model, frame.clone());
    let image = model.codec.image(&frame, model.device())?;
    let ids = prompt_ids(model, &image, scene)?;
    let params = SamplingOptions::greedy(max_new_tokens, model.codec.stop_ids());
    let out = generate_mixed(
        &model.network,
        &ids,
        &image.pixel_values,
        image.grid,
        &params,
        |_| Ok(()),
    )?;
    let ids: Vec<u32> = out.tokens.iter().map(|t| t.id).collect();
    Ok(model.codec.decode(&ids, &image)?)
}
