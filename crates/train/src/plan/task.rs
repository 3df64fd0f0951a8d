//! Reference warm-up and planning SFT as tasks of the training loop (paper Sec. 3.4.1, eq.
//! planning-loss; App. A.3.3).
//!
//! What it is: token-level cross-entropy over the whole assistant completion — text, `<|VRT_k|>`
//! references and the closing `<|im_end|>` — with the prompt masked (PaDT's completion loss,
//! [`focusdrive_model::padt::lm_loss`]); the warm-up's items are the samples with warm-up objects (their multi-object
//! description + reference completion), SFT's every sample of the split (the focus span only on
//! focus-annotated ones). Optional robust CE at the focus references (PaDT's `use_sft_vp_mask`:
//! at each focus span's reference — for multi-focus every span's — the other cells of that
//! span's object box masked). One parameter group at `lr` split into the Trainer's
//! decay / no-decay halves; the paper's SFT: AdamW lr 4e-5, weight decay 0.05, 100 warm-up
//! steps then cosine, effective batch 64, 3 epochs (warm-up: 2 epochs before). SFT's evaluation
//! is plan evaluation (greedy decoding, PDMS / EPDMS) on a held-out split; the warm-up's is its
//! loss on the held-out samples that have objects.
//! What it is not: GRPO (a later task) or the loop ([`crate::fit`](mod@crate::fit)).

use super::data::PlanSet;
use super::encode::{focus_cells, plan_completion, plan_prompt, warmup_texts};
use super::eval::{evaluate_plans, PlanEval};
use super::predict::DecodeSettings;
use crate::error::{Result, TrainError};
use crate::fit::{Contribution, Evaluated, Item, MicroBatch, Part, StepContext, Task};
use crate::identity::files_identity;
use crate::param::{model_groups, ParamGroup};
use candle_core::Tensor;
use focusdrive_format::Variant;
use focusdrive_model::model::Encoded;
use focusdrive_model::FocusDriveModel;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

/// Which supervised stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LmKind {
    /// Reference warm-up: describe and reference the scene's objects.
    Warmup,
    /// Planning SFT: focus (when annotated), plan, waypoints.
    Sft,
}

/// Settings of a warm-up or SFT run (part of its identity).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LmSettings {
    /// Peak learning rate (paper: 4e-5).
    pub lr: f64,
    /// AdamW weight decay of the decaying parameters (paper: 0.05).
    pub weight_decay: f64,
    /// PaDT's robust CE at the focus references (every span's, for multi-focus).
    pub robust_ce: bool,
}

impl Default for LmSettings {
    fn default() -> Self {
        Self {
            lr: 4e-5,
            weight_decay: 0.05,
            robust_ce: false,
        }
    }
}

/// The held-out split of a run and how to decode it (not part of the identity).
#[derive(Debug, Clone)]
pub struct PlanEvalSet {
    /// The split (e.g. navtest).
    pub set: PlanSet,
    /// Decoding limits of the plan evaluation.
    pub decode: DecodeSettings,
}

/// What an evaluation of a warm-up or SFT run reports.
#[derive(Debug, Clone)]
pub enum LmReport {
    /// Warm-up: the mean completion loss on the held-out samples with objects.
    Loss {
        /// Mean loss.
        loss: f64,
        /// Samples.
        samples: usize,
    },
    /// SFT: plan evaluation.
    Plan(Box<PlanEval>),
}

/// Reference warm-up or planning SFT over a planning split.
#[derive(Debug)]
pub struct PlanTask {
    kind: LmKind,
    settings: LmSettings,
    variant: Variant,
    train: PlanSet,
    items: Vec<usize>,
    eval: Option<PlanEvalSet>,
}

/// Whether sample `i` of `set` is an item of `kind` (warm-up: it has objects).
fn is_item(kind: LmKind, set: &PlanSet, i: usize) -> bool {
    kind == LmKind::Sft || !set.sample(i).objects.is_empty()
}

impl PlanTask {
    /// The paper's run of `kind` (App. A.3.3): AdamW with an effective batch of 64 (2 per
    /// micro-batch × 32 accumulated here, 16 GPUs × 2 × 2 in the paper), 100 warm-up steps then
    /// cosine, clip 1; 2 epochs of warm-up, 3 of SFT.
    pub fn preset(kind: LmKind) -> crate::RunConfig {
        crate::RunConfig {
            epochs: Some(match kind {
                LmKind::Warmup => 2,
                LmKind::Sft => 3,
            }),
            batch_size: 2,
            grad_accum: 32,
            warmup: crate::Warmup::Steps(100),
            ..crate::RunConfig::default()
        }
    }

    /// The task for `model` (whose variant it trains) on `train`, evaluated on `eval`.
    pub fn new(
        model: &FocusDriveModel,
        kind: LmKind,
        settings: LmSettings,
        train: PlanSet,
        eval: Option<PlanEvalSet>,
    ) -> Result<Self> {
        for (field, v) in [("lr", settings.lr), ("weight_decay", settings.weight_decay)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(TrainError::InvalidSetting {
                    field,
                    value: v.to_string(),
                    expected: "a finite number ≥ 0",
                });
            }
        }
        let variant = model.variant();
        if kind == LmKind::Warmup && !variant.has_references() {
            return Err(TrainError::InvalidSetting {
                field: "variant",
                value: variant.to_string(),
                expected: "focusdrive or learned-id: the reference warm-up trains references",
            });
        }
        let items: Vec<usize> = (0..train.len())
            .filter(|&i| is_item(kind, &train, i))
            .collect();
        if items.is_empty() {
            return Err(TrainError::Layout {
                path: train.dir().to_path_buf(),
                message:
                    "no sample has warm-up objects (`objects`), so there is nothing to warm up on"
                        .into(),
            });
        }
        Ok(Self {
            kind,
            settings,
            variant,
            train,
            items,
            eval,
        })
    }

    /// Encodes sample `i` of `set`.
    pub fn encode(
        &self,
        model: &FocusDriveModel,
        set: &PlanSet,
        i: usize,
    ) -> Result<Option<Encoded>> {
        let sample = set.sample(i);
        let image = set.image(model, i)?;
        let (prompt, completion) = match self.kind {
            LmKind::Warmup => match warmup_texts(sample, &image.cells)? {
                Some(t) => t,
                None => return Ok(None),
            },
            LmKind::Sft => (
                plan_prompt(sample, self.variant)?,
                plan_completion(sample, &image.cells, self.variant)?.text(),
            ),
        };
        let cells = focus_cells(sample, &image.cells, self.variant);
        let mut enc = model.codec.encode(image, &prompt, &completion)?;
        if self.settings.robust_ce && self.kind == LmKind::Sft && self.variant.has_references() {
            // The completion's references are its focus spans' in order (plan and waypoints
            // are text): each gets its own object's cells.
            let v = model.codec.vrt_base();
            let refs = enc.targets.targets.iter_mut().filter(|t| t.id >= v);
            for (t, cells) in refs.zip(cells) {
                if cells.contains(&(t.id - v)) {
                    t.object_patches = cells;
                }
            }
        }
        Ok(Some(enc))
    }

    /// The encoded sample of a training item.
    fn encode_item(&self, model: &FocusDriveModel, item: Item) -> Result<Encoded> {
        let i = self.items[item.index];
        self.encode(model, &self.train, i)?
            .ok_or_else(|| TrainError::Item {
                task: self.name(),
                index: i.to_string(),
                message: "the sample has no warm-up objects (the split changed?)".into(),
            })
    }

    /// What one training item contributes: its completion loss, and its target tokens logged.
    pub fn contribution(&self, model: &FocusDriveModel, item: Item) -> Result<Contribution> {
        let enc = self.encode_item(model, item)?;
        let loss = self.loss(model, &enc)?;
        Ok(Contribution {
            loss: Some(loss),
            logged: vec![("tokens", (enc.targets.targets.len() as f64).into())],
        })
    }

    /// The completion loss of one encoded sample.
    fn loss(&self, model: &FocusDriveModel, enc: &Encoded) -> Result<Tensor> {
        Ok(model.completion_losses(&[enc])?.1.remove(0))
    }
}

impl Task for PlanTask {
    type Report = LmReport;

    fn name(&self) -> &'static str {
        match self.kind {
            LmKind::Warmup => "warmup",
            LmKind::Sft => "sft",
        }
    }

    fn len(&self) -> usize {
        self.items.len()
    }

    fn param_groups(&self, model: &FocusDriveModel) -> Vec<ParamGroup> {
        model_groups(model, self.settings.lr, self.settings.weight_decay)
    }

    /// One item at a time, or with [`StepContext::padded_batches`] the micro-batch as one
    /// right-padded forward (one part).
    fn micro_batch(&self, ctx: &StepContext<'_>, items: &[Item]) -> Result<MicroBatch> {
        let model = ctx.model;
        if !ctx.padded_batches {
            return ctx.one_by_one(items, |item| self.contribution(model, item));
        }
        let encoded = items
            .iter()
            .map(|&item| self.encode_item(model, item))
            .collect::<Result<Vec<_>>>()?;
        let (_, losses) = model.completion_losses(&encoded.iter().collect::<Vec<_>>())?;
        let tokens: usize = encoded.iter().map(|e| e.targets.targets.len()).sum();
        let loss = Tensor::stack(&losses, 0)?.sum_all()?;
        Ok(MicroBatch {
            parts: vec![Part::new(
                Some(&loss),
                items.len(),
                vec![("tokens", (tokens as f64).into())],
            )?],
        })
    }

    fn evaluate(
        &self,
        model: &FocusDriveModel,
        limit: Option<usize>,
    ) -> Result<Option<Evaluated<LmReport>>> {
        let Some(eval) = &self.eval else {
            return Ok(None);
        };
        match self.kind {
            LmKind::Sft => {
                let report = evaluate_plans(
                    model,
                    &eval.set,
                    self.variant.label(),
                    eval.decode,
                    limit,
                    false,
                    &|| {},
                )?;
                let m = &report.methods[0];
                let metric = |s: &focusdrive_pdm::dataset::Summary, col: &str| {
                    s.means
                        .iter()
                        .find(|x| x.0 == col)
                        .map_or(f64::NAN, |x| x.1)
                };
                let metrics = vec![
                    ("parse_rate".to_string(), report.rates.parse_rate()),
                    ("focus_rate".to_string(), report.rates.focus_rate()),
                    ("pdms".to_string(), metric(&m.pdms, "pdms")),
                    ("epdms".to_string(), metric(&m.epdms, "epdms")),
                ];
                Ok(Some(Evaluated {
                    metrics,
                    report: LmReport::Plan(Box::new(report)),
                }))
            }
            LmKind::Warmup => {
                let n = limit.unwrap_or(eval.set.len()).min(eval.set.len());
                let (mut sum, mut count) = (0.0, 0usize);
                for i in (0..n).filter(|&i| is_item(self.kind, &eval.set, i)) {
                    if let Some(enc) = self.encode(model, &eval.set, i)? {
                        sum += f64::from(self.loss(model, &enc)?.to_scalar::<f32>()?);
                        count += 1;
                    }
                }
                if count == 0 {
                    return Ok(None);
                }
                let loss = sum / count as f64;
                Ok(Some(Evaluated {
                    metrics: vec![("loss".to_string(), loss)],
                    report: LmReport::Loss {
                        loss,
                        samples: count,
                    },
                }))
            }
        }
    }

    fn identity(&self) -> Result<Value> {
        Ok(json!({
            "kind": self.kind,
            "variant": self.variant,
            "settings": self.settings,
            "train": {
                "split": self.train.dir().file_name().map(|n| n.to_string_lossy().to_string()),
                "files": files_identity(self.train.dir(), &self.train.files())?,
            },
        }))
    }
}
