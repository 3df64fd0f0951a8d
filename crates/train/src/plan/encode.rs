//! Planning samples → prompts and target completions, per variant (paper Sec. 3.4.1, App. A.3.2).
//!
//! What it is: the planning prompt of App. A.3.2 (image, command, ego velocity and acceleration)
//! and its completion `<think>[<focus>Ego should focus on the {description} <|VRT_j|>.</focus>]
//! <plan>{plan}</plan></think>\n<answer>{8 waypoints}</answer>`, the focus span only on
//! focus-annotated samples; the cell j of the focus object's box centre on the grid of the
//! sample's own image (App. A.1; 34×60 at 1920×1080). Text-2D writes the same location as
//! normalised coordinates, text-CoT drops the span, the learned-ID control writes FocusDrive's
//! text; multi-focus (beyond the paper) writes one FocusDrive span per focus of the sample —
//! its focus, then its ordered `extra_foci` (at most K, as the labels were written). The plan is the sample's meta-action (recomputed from the future when the sample has
//! none). The reference warm-up completion lists the sample's objects, each with its relative
//! position and the reference of its box centre (no plan, no waypoints).
//! What it is not: tokenisation (the model's [`focusdrive_model::model::Codec`]).

use crate::error::{Result, TrainError};
use focusdrive_data::sample::FocusLabel;
use focusdrive_data::PlanningSample;
use focusdrive_format::{
    planning_prompt, warmup_completion, warmup_prompt, EgoDynamics, Focus, FocusTarget, MetaAction,
    PatchGrid, PixelBox, PlanningCompletion, Variant, WarmupObject,
};

/// The ego dynamics of a sample, as the prompt prints them.
pub fn ego_of(sample: &PlanningSample) -> EgoDynamics {
    EgoDynamics {
        vx: sample.ego.vx,
        vy: sample.ego.vy,
        ax: sample.ego.ax,
        ay: sample.ego.ay,
    }
}

/// The planning prompt of `sample` for `variant`.
pub fn plan_prompt(sample: &PlanningSample, variant: Variant) -> Result<String> {
    let command = sample.command().map_err(|e| TrainError::Sample {
        token: sample.token.clone(),
        field: "driving_command",
        message: e.to_string(),
    })?;
    Ok(planning_prompt(command, &ego_of(sample), variant))
}

/// The cell of a normalised location on `grid`.
fn cell_at(grid: &PatchGrid, location: [f64; 2], token: &str) -> Result<u32> {
    grid.cell_of_normalised(location[0], location[1])
        .map_err(|e| TrainError::Sample {
            token: token.to_string(),
            field: "location",
            message: format!("{location:?}: {e}"),
        })
}

/// The focus span of `sample` for `variant` (`None` without a focus label, and for text-CoT).
pub fn focus_of(
    sample: &PlanningSample,
    grid: &PatchGrid,
    variant: Variant,
) -> Result<Option<Focus>> {
    match sample.focus.as_ref().filter(|_| variant.has_focus()) {
        Some(label) => span_of(sample, label, grid, variant).map(Some),
        None => Ok(None),
    }
}

/// The spans after the first of `sample` for `variant`: its extra foci, in order, for
/// multi-focus (with a first focus); empty for every other variant.
pub fn extra_foci_of(
    sample: &PlanningSample,
    grid: &PatchGrid,
    variant: Variant,
) -> Result<Vec<Focus>> {
    if !variant.multi_focus() || sample.focus.is_none() {
        return Ok(Vec::new());
    }
    sample
        .extra_foci
        .iter()
        .map(|label| span_of(sample, label, grid, variant))
        .collect()
}

/// The span of one focus label of `sample`.
fn span_of(
    sample: &PlanningSample,
    label: &FocusLabel,
    grid: &PatchGrid,
    variant: Variant,
) -> Result<Focus> {
    let o = &label.object;
    let target = if variant.has_references() {
        FocusTarget::Reference(cell_at(grid, o.location, &sample.token)?)
    } else {
        FocusTarget::Text2D {
            x: o.location[0],
            y: o.location[1],
        }
    };
    Ok(Focus {
        description: o.description.clone(),
        target,
    })
}

/// The cells whose centres lie in `label`'s object box (the robust CE's object patches), or
/// the box centre's cell when none does.
fn object_cells(sample: &PlanningSample, label: &FocusLabel, grid: &PatchGrid) -> Vec<u32> {
    let [x0, y0, x1, y1] = label.object.image_box;
    // The box is in pixels of the stored image; the grid may be over a resized frame.
    let (sx, sy) = (
        grid.image_width as f64 / sample.image_width.max(1) as f64,
        grid.image_height as f64 / sample.image_height.max(1) as f64,
    );
    let b = PixelBox {
        x0: x0 * sx,
        y0: y0 * sy,
        x1: x1 * sx,
        y1: y1 * sy,
    };
    let inside = grid.cells_with_centre_in(&b);
    if inside.is_empty() {
        cell_at(grid, label.object.location, &sample.token)
            .map(|c| vec![c])
            .unwrap_or_default()
    } else {
        inside
    }
}

/// The object cells ([`object_cells`]) of every focus span `variant` writes for `sample`, in
/// the order of the completion's references: the focus, then for multi-focus its extra foci;
/// empty without a focus.
pub fn focus_cells(sample: &PlanningSample, grid: &PatchGrid, variant: Variant) -> Vec<Vec<u32>> {
    let Some(first) = &sample.focus else {
        return Vec::new();
    };
    let extra = if variant.multi_focus() {
        sample.extra_foci.as_slice()
    } else {
        &[]
    };
    std::iter::once(first)
        .chain(extra)
        .map(|label| object_cells(sample, label, grid))
        .collect()
}

/// The plan sentence of `sample`.
pub fn plan_of(sample: &PlanningSample) -> Result<String> {
    let action = match sample.meta_action {
        Some(a) => a,
        None => MetaAction::from_future(&sample.future).map_err(|e| TrainError::Sample {
            token: sample.token.clone(),
            field: "future",
            message: e.to_string(),
        })?,
    };
    Ok(action.plan_text())
}

/// The planning SFT target of `sample` for `variant` on `grid`.
pub fn plan_completion(
    sample: &PlanningSample,
    grid: &PatchGrid,
    variant: Variant,
) -> Result<PlanningCompletion> {
    Ok(PlanningCompletion {
        focus: focus_of(sample, grid, variant)?,
        extra_foci: extra_foci_of(sample, grid, variant)?,
        plan: plan_of(sample)?,
        waypoints: sample.future.clone(),
    })
}

/// The warm-up objects of `sample` with their references on `grid` (empty: no warm-up item).
pub fn warmup_objects(sample: &PlanningSample, grid: &PatchGrid) -> Result<Vec<WarmupObject>> {
    sample
        .objects
        .iter()
        .map(|o| {
            Ok(WarmupObject {
                description: o.description.clone(),
                relative_position: o.relative_position.clone(),
                reference: cell_at(grid, o.location, &sample.token)?,
            })
        })
        .collect()
}

/// The warm-up prompt and completion of `sample` (`None` when it has no objects).
pub fn warmup_texts(sample: &PlanningSample, grid: &PatchGrid) -> Result<Option<(String, String)>> {
    let objects = warmup_objects(sample, grid)?;
    if objects.is_empty() {
        return Ok(None);
    }
    Ok(Some((warmup_prompt(), warmup_completion(&objects))))
}

/// The texts a fresh tokenizer for planning is trained on: the chat roles, the prompt and
/// completion of every sample for each of the paper's variants ([`Variant::ALL`]), and the
/// warm-up texts (references left as `<|VRT_0|>`, which the reference tokenizer splits off
/// anyway). Multi-focus texts are left out so that the paper's variants keep their tokenizer
/// (and runs their identity): its spans are FocusDrive's, and the byte-level BPE encodes the
/// few words its prompt adds.
pub fn tokenizer_corpus(samples: &[PlanningSample]) -> Result<Vec<String>> {
    let mut texts = vec!["user\nassistant\n".to_string()];
    for s in samples {
        let grid = PatchGrid::for_image(s.image_width, s.image_height).map_err(|e| {
            TrainError::Sample {
                token: s.token.clone(),
                field: "image_width × image_height",
                message: e.to_string(),
            }
        })?;
        for v in Variant::ALL {
            texts.push(focusdrive_model::model::user_text(&plan_prompt(s, v)?).to_string());
            texts.push(plan_completion(s, &grid, v)?.text());
        }
        if let Some((p, c)) = warmup_texts(s, &grid)? {
            texts.push(focusdrive_model::model::user_text(&p).to_string());
            texts.push(c);
        }
    }
    Ok(texts)
}
