//! The token layout of one gaze example (App. A.2.2) and the choice of its reference.
//!
//! What it is: `chat(<image> + gaze prompt) ++ completion ++ <|im_end|>`, the completion
//! `<think><focus>Ego should focus on the safety-critical object <|VRT_j|>.</focus><plan>{explanation}</plan></think>`
//! encoded piecewise around the reference (so its first piece is token for token the test
//! scaffold), the supervised positions (PaDT: every completion token, eos included), the
//! readout position `t*` (the last scaffold token, right before the reference) and the
//! ground-truth map as a tensor.
//!
//! The reference j is drawn uniformly from the cells whose centres fall inside the primary
//! box (App. A.2.1). Two cases the paper does not meet are ours: a box that holds no cell
//! centre uses the cell that contains its centre, and a frame without a box (plain W3DA)
//! uses the cell of the ground-truth map's maximum.
//! What it is not: the loss ([`super::model`]).

use super::data::{list_frames, GazeExample, GazeSource};
use super::model::GazeModel;
use crate::error::TrainError;
use candle_core::Tensor;
use focusdrive_data::w3da::scene_before;
use focusdrive_format::completion::{gaze_completion, GAZE_SCAFFOLD};
use focusdrive_format::prompt::{gaze_prompt, IMAGE_PLACEHOLDER};
use focusdrive_model::padt::{LmTargets, ReferenceTokenizer};
use focusdrive_model::qwen3vl::GridThw;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// One example ready for the forward pass.
#[derive(Debug, Clone)]
pub struct EncodedExample {
    /// Prompt and completion ids (references as `V + j`).
    pub ids: Vec<u32>,
    /// Number of prompt ids.
    pub prompt_len: usize,
    /// The processor's pixel rows.
    pub pixel_values: Tensor,
    /// The image grid (patches).
    pub grid: GridThw,
    /// Merged cells `(H_p, W_p)`.
    pub cells: (usize, usize),
    /// The reference cell j.
    pub reference: u32,
    /// Supervised completion tokens.
    pub targets: LmTargets,
    /// The readout position: the last scaffold token.
    pub t_star: usize,
    /// Ground truth `(1, H_g, W_g)` in [0, 1].
    pub gaze: Tensor,
}

/// The user text after the image: the prompt without its leading `<image>` (the chat
/// template puts the image there).
pub fn user_text(prompt: &str) -> &str {
    prompt.strip_prefix(IMAGE_PLACEHOLDER).unwrap_or(prompt)
}

/// Cells `(row-major index)` of an `rows × cols` grid over a `w × h` frame whose centres lie
/// inside `b` (`[u0, v0, u1, v1]`, frame px, edges included).
pub fn cells_in_box(b: &[f64; 4], (w, h): (u32, u32), (rows, cols): (usize, usize)) -> Vec<u32> {
    let (cw, ch) = (w as f64 / cols as f64, h as f64 / rows as f64);
    (0..rows * cols)
        .filter(|&k| {
            let (x, y) = (
                ((k % cols) as f64 + 0.5) * cw,
                ((k / cols) as f64 + 0.5) * ch,
            );
            x >= b[0] && x <= b[2] && y >= b[1] && y <= b[3]
        })
        .map(|k| k as u32)
        .collect()
}

/// The cell that contains frame point `(x, y)` (clamped to the grid).
fn cell_of_point(x: f64, y: f64, (w, h): (u32, u32), (rows, cols): (usize, usize)) -> u32 {
    let c = ((x / w as f64 * cols as f64).floor().max(0.0) as usize).min(cols - 1);
    let r = ((y / h as f64 * rows as f64).floor().max(0.0) as usize).min(rows - 1);
    (r * cols + c) as u32
}

/// The candidate cells of an example's reference (module doc), never empty.
pub fn reference_cells(ex: &GazeExample, cells: (usize, usize)) -> Vec<u32> {
    let frame = ex.image.dimensions();
    if let Some(b) = ex.boxes.first() {
        let inside = cells_in_box(b, frame, cells);
        if !inside.is_empty() {
            return inside;
        }
        return vec![cell_of_point(
            (b[0] + b[2]) / 2.0,
            (b[1] + b[3]) / 2.0,
            frame,
            cells,
        )];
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
        gx / gw as f64 * frame.0 as f64,
        gy / gh as f64 * frame.1 as f64,
        frame,
        cells,
    )]
}

/// The texts a fresh tokenizer for the gaze task is trained on: the chat roles, then every
/// frame's user text and completion (the reference left as `<|VRT_0|>`, which the reference
/// tokenizer splits off anyway).
pub fn tokenizer_corpus(source: &GazeSource) -> Result<Vec<String>, TrainError> {
    let mut texts = vec!["user\nassistant\n".to_string()];
    for f in list_frames(source)? {
        let scene = scene_before(&f.frame.record.questions, &source.template_start);
        texts.push(user_text(&gaze_prompt(scene)).to_string());
        texts.push(gaze_completion(0, f.frame.record.answers.trim()));
    }
    Ok(texts)
}

/// The model inputs of the gaze prompt (App. A.2.2) for a resized frame and its scene.
#[derive(Debug, Clone)]
pub struct PromptInputs {
    /// Chat-template ids of the user turn with the image and the generation prompt.
    pub ids: Vec<u32>,
    /// The processor's pixel rows.
    pub pixel_values: Tensor,
    /// The image grid (patches).
    pub grid: GridThw,
    /// Merged cells `(H_p, W_p)`.
    pub cells: (usize, usize),
}

/// Processes `frame` and renders the gaze prompt for `scene`.
pub fn prompt_inputs(
    model: &GazeModel,
    frame: &image::RgbImage,
    scene: &str,
) -> Result<PromptInputs, TrainError> {
    let processed = model.processor.process(frame)?;
    let grid = processed.grid;
    let vlm = model.focus.vlm();
    let merge = vlm.config().vision_config.spatial_merge_size;
    let cells = (grid.h / merge, grid.w / merge);
    let pixel_values = model
        .processor
        .pixel_values(&processed.levels, vlm.device())?;
    let ids = model
        .tokenizer
        .chat_ids(user_text(&gaze_prompt(scene)), cells.0 * cells.1)?;
    Ok(PromptInputs {
        ids,
        pixel_values,
        grid,
        cells,
    })
}

/// The scaffold ids appended after the chat prompt at test time (App. A.2.2).
pub fn scaffold_ids(model: &GazeModel, n_cells: usize) -> Result<Vec<u32>, TrainError> {
    let tok = ReferenceTokenizer::new(&model.tokenizer, model.focus.vrt_base(), n_cells)?;
    Ok(tok.encode(GAZE_SCAFFOLD)?)
}

/// Encodes `ex` for `model`; `rng` draws the reference cell. With `robust_ce` the other
/// candidate cells of the box are masked at the reference target (PaDT's `use_sft_vp_mask`).
pub fn encode_example(
    model: &GazeModel,
    ex: &GazeExample,
    rng: &mut ChaCha8Rng,
    robust_ce: bool,
) -> Result<EncodedExample, TrainError> {
    let PromptInputs {
        ids: prompt,
        pixel_values,
        grid,
        cells,
    } = prompt_inputs(model, &ex.image, &ex.scene)?;
    let n_cells = cells.0 * cells.1;
    let device = model.focus.vlm().device();
    let candidates = reference_cells(ex, cells);
    let reference = candidates[rng.gen_range(0..candidates.len())];
    let tok = ReferenceTokenizer::new(&model.tokenizer, model.focus.vrt_base(), n_cells)?;
    let mut completion = tok.encode(&gaze_completion(reference, &ex.explanation))?;
    let eos = model.tokenizer.im_end_id.ok_or_else(|| {
        TrainError::Data("the tokenizer has no `<|im_end|>` to end the completion".into())
    })?;
    completion.push(eos);
    let vrt = model.focus.vrt_base() + reference;
    let at = completion
        .iter()
        .position(|&t| t == vrt)
        .expect("the completion holds its reference");
    let prompt_len = prompt.len();
    let mut targets = LmTargets::completion(prompt_len, &completion)?;
    if robust_ce {
        if let Some(t) = targets.targets.iter_mut().find(|t| t.id == vrt) {
            t.object_patches = candidates.clone();
        }
    }
    let mut ids = prompt;
    ids.extend(&completion);
    let (gw, gh) = ex.gaze_size;
    let gaze = Tensor::from_slice(&ex.gaze, (1, gh, gw), device)?;
    Ok(EncodedExample {
        ids,
        prompt_len,
        pixel_values,
        grid,
        cells,
        reference,
        targets,
        t_star: prompt_len + at - 1,
        gaze,
    })
}
