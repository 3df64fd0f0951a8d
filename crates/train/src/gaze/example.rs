//! The token layout of one gaze example (App. A.2.2) and the choice of its reference.
//!
//! What it is: `chat(<image> + gaze prompt) ++ completion ++ <|im_end|>`, the completion
//! `<think><focus>Ego should focus on the safety-critical object <|VRT_j|>.</focus><plan>{explanation}</plan></think>`
//! encoded through the model's [`Codec`] (the reference splits the text, so the completion's
//! first piece is token for token the test scaffold), the supervised positions (PaDT: every
//! completion token, eos included), the readout position `t*` (the last scaffold token, right
//! before the reference) and the ground-truth map as a tensor.
//!
//! The reference j is drawn uniformly from the cells whose centres fall inside the primary
//! box (App. A.2.1, [`PatchGrid::cells_with_centre_in`]). Two cases the paper does not meet are
//! ours: a box that holds no cell centre uses the cell that contains its centre, and a frame
//! without a box (plain W3DA) uses the cell of the ground-truth map's maximum.
//! What it is not: the loss ([`super::task`]).

use super::data::{list_frames, GazeExample, GazeSource};
use crate::error::{Result, TrainError};
use candle_core::Tensor;
use focusdrive_data::w3da::scene_before;
use focusdrive_format::completion::{gaze_completion, GAZE_SCAFFOLD};
use focusdrive_format::prompt::gaze_prompt;
use focusdrive_format::{PatchGrid, PixelBox};
use focusdrive_model::model::{user_text, Encoded, ImageInput};
use focusdrive_model::FocusDriveModel;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// One gaze example ready for the forward pass.
#[derive(Debug, Clone)]
pub struct EncodedGaze {
    /// Ids, image, targets.
    pub encoded: Encoded,
    /// The reference cell j.
    pub reference: u32,
    /// The readout position: the last scaffold token.
    pub t_star: usize,
    /// Ground truth `(1, H_g, W_g)` in [0, 1].
    pub gaze: Tensor,
}

/// The cell that contains frame point `(x, y)`, clamped to the frame.
fn cell_of_point(grid: &PatchGrid, x: f64, y: f64) -> u32 {
    let u = (x / grid.image_width as f64).clamp(0.0, 1.0);
    let v = (y / grid.image_height as f64).clamp(0.0, 1.0);
    // In [0, 1]² by construction, so always a cell.
    grid.cell_of_normalised(u, v).unwrap_or(0)
}

/// The candidate cells of an example's reference (module doc), never empty.
pub fn reference_cells(ex: &GazeExample, grid: &PatchGrid) -> Vec<u32> {
    if let Some(b) = ex.boxes.first() {
        let pb = PixelBox {
            x0: b[0],
            y0: b[1],
            x1: b[2],
            y1: b[3],
        };
        let inside = grid.cells_with_centre_in(&pb);
        if !inside.is_empty() {
            return inside;
        }
        let (cx, cy) = pb.centre();
        return vec![cell_of_point(grid, cx, cy)];
    }
    // No box: the cell under the ground truth's maximum (first maximum, row-major).
    let (gw, gh) = ex.gaze_size;
    let arg = ex
        .gaze
        .iter()
        .enumerate()
        .fold(
            (0, f32::MIN),
            |best, (i, &v)| if v > best.1 { (i, v) } else { best },
        )
        .0;
    let (gx, gy) = ((arg % gw) as f64 + 0.5, (arg / gw) as f64 + 0.5);
    vec![cell_of_point(
        grid,
        gx / gw as f64 * grid.image_width as f64,
        gy / gh as f64 * grid.image_height as f64,
    )]
}

/// The texts a fresh tokenizer for the gaze task is trained on: the chat roles, then every
/// frame's user text and completion (the reference left as `<|VRT_0|>`, which the reference
/// tokenizer splits off anyway).
pub fn tokenizer_corpus(source: &GazeSource) -> Result<Vec<String>> {
    let mut texts = vec!["user\nassistant\n".to_string()];
    for f in list_frames(source)? {
        let scene = scene_before(&f.frame.record.questions, &source.template_start);
        texts.push(user_text(&gaze_prompt(scene)).to_string());
        texts.push(gaze_completion(0, f.frame.record.answers.trim()));
    }
    Ok(texts)
}

/// The prompt ids of the gaze task (App. A.2.2) for a processed frame and its scene.
pub fn prompt_ids(model: &FocusDriveModel, image: &ImageInput, scene: &str) -> Result<Vec<u32>> {
    Ok(model.codec.prompt_ids(&gaze_prompt(scene), image)?)
}

/// The scaffold ids appended after the chat prompt at test time (App. A.2.2).
pub fn scaffold_ids(model: &FocusDriveModel, image: &ImageInput) -> Result<Vec<u32>> {
    Ok(model.codec.text_ids(GAZE_SCAFFOLD, image)?)
}

/// Encodes `ex` (its image already at the model's frame size); `rng` draws the reference
/// cell. With `robust_ce` the other candidate cells of the box are masked at the reference
/// target (PaDT's `use_sft_vp_mask`).
pub fn encode_example(
    model: &FocusDriveModel,
    ex: &GazeExample,
    rng: &mut ChaCha8Rng,
    robust_ce: bool,
) -> Result<EncodedGaze> {
    let image = model.codec.image(&ex.image, model.device())?;
    let candidates = reference_cells(ex, &image.cells);
    let reference = candidates[rng.gen_range(0..candidates.len())];
    let mut encoded = model.codec.encode(
        image,
        &gaze_prompt(&ex.scene),
        &gaze_completion(reference, &ex.explanation),
    )?;
    let vrt = model.codec.vrt_base() + reference;
    let at = encoded
        .completion()
        .iter()
        .position(|&t| t == vrt)
        .ok_or_else(|| TrainError::Item {
            task: "gaze",
            index: ex.frame.key.clone(),
            message: format!(
                "the gaze completion lost its reference <|VRT_{reference}|> in encoding"
            ),
        })?;
    if robust_ce {
        if let Some(t) = encoded.targets.targets.iter_mut().find(|t| t.id == vrt) {
            t.object_patches = candidates.clone();
        }
    }
    let (gw, gh) = ex.gaze_size;
    let gaze = Tensor::from_slice(&ex.gaze, (1, gh, gw), model.device())?;
    let t_star = encoded.prompt_len + at - 1;
    Ok(EncodedGaze {
        encoded,
        reference,
        t_star,
        gaze,
    })
}
