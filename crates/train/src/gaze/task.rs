//! The gaze task of the training loop (App. A.2.1): the joint loss of one W3DA frame, the two
//! learning rates, the Table-1 evaluation.
//!
//! What it is: `L = L_LM + λ_g·(BCE(Ĝ, G) + λ_KL·KL(G‖Ĝ))` with λ_g = 3, λ_KL = 0.5 (paper eq.
//! gaze-loss), where `L_LM` is PaDT's completion loss over the gaze completion and
//! `Ĝ = σ(f_φ(P(I)·h_{t*}))` reads the hidden state at the last scaffold token; the reference
//! cell of each frame is drawn from the item's own stream ([`Item::rng`]). Parameter groups:
//! Qwen3-VL + projector at `lr_vlm`, the adapter at `lr_adapter`, each split into the
//! Trainer's decay / no-decay halves ([`crate::decay_groups`]).
//! What it is not: the loop ([`crate::fit`](mod@crate::fit)).

use super::data::{frame_files, list_frames, load_example, GazeFrame, GazeSource};
use super::eval::{evaluate, EvalReport};
use super::example::encode_example;
use crate::error::{Result, TrainError};
use crate::fit::{Contribution, Evaluated, Item, Logged, MicroBatch, Part, StepContext, Task};
use crate::identity::files_identity;
use crate::param::{decay_groups, Param, ParamGroup};
use candle_core::Tensor;
use focusdrive_model::gaze::{gaze_loss, KL_WEIGHT};
use focusdrive_model::FocusDriveModel;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

/// The gaze task's settings (part of a run's identity).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GazeSettings {
    /// Learning rate of Qwen3-VL and the projector (paper: 1e-5).
    pub lr_vlm: f64,
    /// Learning rate of the gaze adapter (paper: 1e-4).
    pub lr_adapter: f64,
    /// AdamW weight decay of the decaying parameters (torch's default 0.01; the paper gives none).
    pub weight_decay: f64,
    /// PaDT's robust cross-entropy at the reference target.
    pub robust_ce: bool,
    /// `λ_g`, weight of the gaze loss (3).
    pub gaze_weight: f64,
    /// `λ_KL`, weight of the KL term inside the gaze loss (0.5).
    pub kl_weight: f64,
}

impl Default for GazeSettings {
    fn default() -> Self {
        Self {
            lr_vlm: 1e-5,
            lr_adapter: 1e-4,
            weight_decay: 0.01,
            robust_ce: false,
            gaze_weight: 3.0,
            kl_weight: KL_WEIGHT,
        }
    }
}

impl GazeSettings {
    /// The loss of one encoded frame (a batch of one: [`GazeSettings::batch_losses`]).
    pub fn loss(
        &self,
        model: &FocusDriveModel,
        enc: &super::example::EncodedGaze,
    ) -> Result<GazeLossTerms> {
        let mut terms = self.batch_losses(model, std::slice::from_ref(enc))?;
        Ok(terms.remove(0))
    }

    /// The losses of encoded frames run as one right-padded forward, in order.
    pub fn batch_losses(
        &self,
        model: &FocusDriveModel,
        encs: &[super::example::EncodedGaze],
    ) -> Result<Vec<GazeLossTerms>> {
        let (out, lms) =
            model.completion_losses(&encs.iter().map(|g| &g.encoded).collect::<Vec<_>>())?;
        encs.iter()
            .zip(lms)
            .enumerate()
            .map(|(s, (enc, lm))| self.terms(model, &out, s, enc, lm))
            .collect()
    }

    /// The loss terms of sample `sample` of a forward output whose completion loss is `lm`.
    fn terms(
        &self,
        model: &FocusDriveModel,
        out: &focusdrive_model::padt::FocusOutput,
        sample: usize,
        enc: &super::example::EncodedGaze,
        lm: Tensor,
    ) -> Result<GazeLossTerms> {
        let logits = model.gaze_logits(out, sample, enc.t_star, &enc.encoded.image)?;
        let g = gaze_loss(&logits, &enc.gaze)?;
        let gaze = g.total(self.kl_weight)?;
        let total = (&lm + (gaze * self.gaze_weight)?)?;
        Ok(GazeLossTerms {
            lm: lm.to_scalar::<f32>()? as f64,
            bce: g.bce.to_scalar::<f32>()? as f64,
            kl: g.kl.to_scalar::<f32>()? as f64,
            total,
        })
    }

    /// Checks every setting, naming the field.
    pub fn validate(&self) -> Result<()> {
        for (field, v) in [
            ("lr_vlm", self.lr_vlm),
            ("lr_adapter", self.lr_adapter),
            ("weight_decay", self.weight_decay),
            ("gaze_weight", self.gaze_weight),
            ("kl_weight", self.kl_weight),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(TrainError::InvalidSetting {
                    field,
                    value: v.to_string(),
                    expected: "a finite number ≥ 0",
                });
            }
        }
        Ok(())
    }
}

/// The loss terms of one frame (scalars; `total` carries gradients).
#[derive(Debug, Clone)]
pub struct GazeLossTerms {
    /// `L_LM + λ_g·(bce + λ_KL·kl)`.
    pub total: Tensor,
    /// PaDT completion loss.
    pub lm: f64,
    /// Gaze BCE.
    pub bce: f64,
    /// Gaze KL.
    pub kl: f64,
}

/// The evaluation split of a gaze run (not part of its identity: it does not change training).
#[derive(Debug, Clone, PartialEq)]
pub struct GazeEvalSet {
    /// Where the frames are.
    pub source: GazeSource,
    /// AUC-Borji seed (frame i uses seed + i, as `eval gaze`).
    pub seed: u32,
}

/// The gaze task over a W3DA-layout training split (and an optional evaluation split).
#[derive(Debug)]
pub struct GazeTask {
    settings: GazeSettings,
    train: GazeSource,
    frames: Vec<GazeFrame>,
    eval: Option<(GazeEvalSet, Vec<GazeFrame>)>,
    frame_size: Option<(u32, u32)>,
    gaze_size: (usize, usize),
}

impl GazeTask {
    /// The paper's gaze run (App. A.2.1): 3 epochs, 5 % warm-up then cosine, clip 1.
    pub fn preset() -> crate::RunConfig {
        crate::RunConfig {
            warmup: crate::Warmup::Ratio(0.05),
            ..crate::RunConfig::default()
        }
    }

    /// The task for `model` (which must have a gaze adapter) on `train`, evaluated on `eval`.
    pub fn new(
        model: &FocusDriveModel,
        settings: GazeSettings,
        train: GazeSource,
        eval: Option<GazeEvalSet>,
    ) -> Result<Self> {
        settings.validate()?;
        let adapter = model
            .description
            .gaze_adapter
            .as_ref()
            .ok_or(focusdrive_model::ModelError::NoGazeAdapter)?;
        let [h, w] = adapter.out_size;
        let frames = list_frames(&train)?;
        let eval = eval
            .map(|set| list_frames(&set.source).map(|f| (set, f)))
            .transpose()?;
        Ok(Self {
            settings,
            train,
            frames,
            eval,
            frame_size: model.description.frame.map(|[w, h]| (w, h)),
            gaze_size: (w, h),
        })
    }

    /// The training frames.
    pub fn frames(&self) -> &[GazeFrame] {
        &self.frames
    }

    /// What one training frame contributes: its joint loss, with its terms logged.
    pub fn contribution(&self, model: &FocusDriveModel, item: Item) -> Result<Contribution> {
        let terms = self.settings.loss(model, &self.encode_item(model, item)?)?;
        Ok(Contribution {
            loss: Some(terms.total),
            logged: vec![
                ("lm", terms.lm.into()),
                ("bce", terms.bce.into()),
                ("kl", terms.kl.into()),
            ],
        })
    }

    /// A training item loaded and encoded (its reference cell drawn from the item's stream).
    fn encode_item(
        &self,
        model: &FocusDriveModel,
        item: Item,
    ) -> Result<super::example::EncodedGaze> {
        let ex = load_example(
            &self.frames[item.index],
            &self.train,
            self.frame_size,
            self.gaze_size,
        )?;
        encode_example(model, &ex, &mut item.rng(), self.settings.robust_ce)
    }
}

impl Task for GazeTask {
    type Report = EvalReport;

    fn name(&self) -> &'static str {
        "gaze"
    }

    fn len(&self) -> usize {
        self.frames.len()
    }

    fn param_groups(&self, model: &FocusDriveModel) -> Vec<ParamGroup> {
        let (adapter, vlm): (Vec<Param>, Vec<Param>) = model
            .params()
            .into_iter()
            .map(|(n, v)| Param::new(n, v))
            .partition(|p| p.name.starts_with("gaze_adapter."));
        let wd = self.settings.weight_decay;
        let mut groups = decay_groups("vlm", vlm, self.settings.lr_vlm, wd);
        groups.extend(decay_groups(
            "adapter",
            adapter,
            self.settings.lr_adapter,
            wd,
        ));
        groups
    }

    /// One frame at a time, or with [`StepContext::padded_batches`] the micro-batch as one
    /// right-padded forward (one part).
    fn micro_batch(&self, ctx: &StepContext<'_>, items: &[Item]) -> Result<MicroBatch> {
        let model = ctx.model;
        if !ctx.padded_batches {
            return ctx.one_by_one(items, |item| self.contribution(model, item));
        }
        let encs = items
            .iter()
            .map(|&item| self.encode_item(model, item))
            .collect::<Result<Vec<_>>>()?;
        let terms = self.settings.batch_losses(model, &encs)?;
        let totals: Vec<Tensor> = terms.iter().map(|t| t.total.clone()).collect();
        let sum = |f: fn(&GazeLossTerms) -> f64| Logged::Mean(terms.iter().map(f).sum());
        let loss = Tensor::stack(&totals, 0)?.sum_all()?;
        let logged = vec![
            ("lm", sum(|t| t.lm)),
            ("bce", sum(|t| t.bce)),
            ("kl", sum(|t| t.kl)),
        ];
        Ok(MicroBatch {
            parts: vec![Part::new(Some(&loss), items.len(), logged)?],
        })
    }

    fn evaluate(
        &self,
        model: &FocusDriveModel,
        limit: Option<usize>,
    ) -> Result<Option<Evaluated<EvalReport>>> {
        let Some((set, frames)) = &self.eval else {
            return Ok(None);
        };
        let n = limit.unwrap_or(frames.len()).min(frames.len());
        let (report, _) = evaluate(model, &frames[..n], &set.source, set.seed, false, |_| {})?;
        let metrics = report
            .rows
            .last()
            .map(|all| vec![("cc".to_string(), all.1.cc), ("kld".to_string(), all.1.kld)])
            .unwrap_or_default();
        Ok(Some(Evaluated { metrics, report }))
    }

    fn identity(&self) -> Result<Value> {
        let files = frame_files(&self.frames);
        Ok(json!({
            "settings": self.settings,
            "train": {
                "split": self.train.split,
                "datasets": self.train.datasets,
                "template_start": self.train.template_start,
                "files": files_identity(&self.train.root, &files)?,
            },
        }))
    }
}
