//! The FocusDrive gaze model: Qwen3-VL + visual references + gaze adapter, loaded as one set
//! of named trainable parameters, with its training loss and its one-pass prediction.
//!
//! What it is: paper Sec. 3.4 and App. A.2. A model directory is a Hugging Face Qwen3-VL
//! directory (config, tokenizer, processor config, safetensors) plus `focusdrive.json`
//! ([`GazeModelConfig`]); its safetensors hold the VLM under transformers' names, the
//! projector under PaDT's (`vis_norm.*`, `vis_proj.*`) and the adapter under `gaze_adapter.*`.
//! A plain Qwen3-VL directory (no `focusdrive.json`) loads too: projector and adapter then
//! start from their initialisation (PaDT's zero LayerNorm; PyTorch's Kaiming-uniform
//! convolutions), drawn from a seed.
//!
//! Loss of one example (paper eq. gaze-loss): `L = L_LM + λ_g·(BCE(Ĝ, G) + λ_KL·KL(G‖Ĝ))`,
//! λ_g = 3, λ_KL = 0.5, where `L_LM` is PaDT's completion loss over the gaze completion and
//! `Ĝ = σ(f_φ(P(I)·h_{t*}))` reads the hidden state at the last scaffold token.
//! What it is not: the optimisation loop ([`super::train`]).

use super::data::GazeExample;
use super::example::{encode_example, prompt_inputs, scaffold_ids, EncodedExample, PromptInputs};
use crate::error::TrainError;
use crate::param::{Param, ParamGroup};
use candle_core::{DType, Device, Tensor};
use candle_nn::{Init, VarBuilder, VarMap};
use focusdrive_model::gaze::{gaze_loss, sigmoid, GazeAdapter, GazeAdapterConfig, KL_WEIGHT};
use focusdrive_model::padt::{
    generate_mixed, lm_loss, FocusInput, FocusModel, FocusOutput, PadtConfig, ReferenceTokenizer,
};
use focusdrive_model::qwen3vl::checkpoint::{load_config, load_preprocessor, safetensors_files};
use focusdrive_model::qwen3vl::{
    reinit_seeded, ChatTokenizer, GridThw, ImageProcessor, Qwen3Vl, SamplingParams,
};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::path::Path;

/// The FocusDrive part of a model directory (`focusdrive.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GazeModelConfig {
    /// Reference head.
    pub padt: PadtConfig,
    /// Gaze adapter.
    pub gaze_adapter: GazeAdapterConfig,
    /// Frame size `[W, H]` every image is resized to first (App. A.2.1: 1024×576).
    pub frame: [u32; 2],
    /// `λ_g`, weight of the gaze loss (3).
    pub gaze_weight: f64,
    /// `λ_KL`, weight of the KL term inside the gaze loss (0.5).
    pub kl_weight: f64,
}

impl Default for GazeModelConfig {
    fn default() -> Self {
        Self {
            padt: PadtConfig::default(),
            gaze_adapter: GazeAdapterConfig::default(),
            frame: [1024, 576],
            gaze_weight: 3.0,
            kl_weight: KL_WEIGHT,
        }
    }
}

/// transformers' `initializer_range` of Qwen3-VL: the std of fresh matrices.
const INIT_STD: f64 = 0.02;

/// The name of the FocusDrive config in a model directory.
pub const CONFIG_FILE: &str = "focusdrive.json";

/// Files of a checkpoint directory that describe (not weigh) the model; they are copied along
/// with every export.
pub const DESCRIPTION_FILES: [&str; 7] = [
    "config.json",
    "tokenizer.json",
    "tokenizer_config.json",
    "preprocessor_config.json",
    "processor_config.json",
    "generation_config.json",
    "chat_template.jinja",
];

/// The loss terms of one example (scalars; `total` carries gradients).
#[derive(Debug, Clone)]
pub struct LossTerms {
    /// `L_LM + λ_g·(bce + λ_KL·kl)`.
    pub total: Tensor,
    /// PaDT completion loss.
    pub lm: f64,
    /// Gaze BCE.
    pub bce: f64,
    /// Gaze KL.
    pub kl: f64,
}

/// The gaze model with its parameters.
pub struct GazeModel {
    /// Qwen3-VL + references.
    pub focus: FocusModel,
    /// The readout `f_φ`.
    pub adapter: GazeAdapter,
    /// The checkpoint's tokenizer.
    pub tokenizer: ChatTokenizer,
    /// The checkpoint's image processor.
    pub processor: ImageProcessor,
    /// FocusDrive settings.
    pub config: GazeModelConfig,
    varmap: VarMap,
}

/// Initialisation of the adapter's convolutions: PyTorch's default weight bound
/// (`kaiming_uniform_(a=√5)` = `U(±1/√fan_in)`), biases zero (ours; PyTorch draws them from
/// the same bound).
fn conv_init(name: &str, shape: &[usize]) -> Option<Init> {
    if !name.starts_with("gaze_adapter.") {
        return None;
    }
    if name.ends_with(".bias") {
        return Some(Init::Const(0.0));
    }
    let fan_in: usize = shape.iter().skip(1).product();
    let bound = 1.0 / (fan_in.max(1) as f64).sqrt();
    Some(Init::Uniform {
        lo: -bound,
        up: bound,
    })
}

impl GazeModel {
    /// Loads a model directory (see the module doc) onto `device` (f32); `config` overrides
    /// `focusdrive.json` (required when the directory has none, e.g. a base Qwen3-VL).
    /// Parameters the files do not hold are drawn from `seed`; a VLM tensor that is missing is
    /// an error.
    pub fn load(
        dir: &Path,
        config: Option<GazeModelConfig>,
        seed: u64,
        device: &Device,
    ) -> Result<Self, TrainError> {
        let stored = read_config(dir)?;
        let has_heads = stored.is_some();
        let config = match (config, stored) {
            (Some(c), _) | (None, Some(c)) => c,
            (None, None) => GazeModelConfig::default(),
        };
        let cfg = load_config(dir)?;
        let processor = ImageProcessor::new(load_preprocessor(dir)?);
        let tokenizer = ChatTokenizer::from_dir(dir, &cfg)?;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, device);
        let vlm = Qwen3Vl::new(&cfg, vb.clone())?;
        let focus = FocusModel::new(vlm, &config.padt, vb.clone())?;
        let adapter = GazeAdapter::new(&config.gaze_adapter, vb.pp("gaze_adapter"))?;
        let fresh = load_weights(dir, &varmap, has_heads)?;
        reinit_seeded(&varmap, seed, INIT_STD, |n| fresh.contains(n), conv_init)?;
        Ok(Self {
            focus,
            adapter,
            tokenizer,
            processor,
            config,
            varmap,
        })
    }

    /// Every parameter by its checkpoint name, sorted.
    pub fn params(&self) -> Vec<Param> {
        let data = self.varmap.data().lock().expect("varmap lock");
        let mut v: Vec<Param> = data
            .iter()
            .map(|(n, var)| Param::new(n.clone(), var.clone()))
            .collect();
        v.sort_by(|a, b| a.name.cmp(&b.name));
        v
    }

    /// Two groups: `vlm` (Qwen3-VL and the projector) at `lr_vlm`, `adapter` at `lr_adapter`.
    pub fn param_groups(&self, lr_vlm: f64, lr_adapter: f64, weight_decay: f64) -> Vec<ParamGroup> {
        let (adapter, vlm): (Vec<Param>, Vec<Param>) = self
            .params()
            .into_iter()
            .partition(|p| p.name.starts_with("gaze_adapter."));
        let mut groups = vec![
            ParamGroup::new("vlm", vlm, lr_vlm),
            ParamGroup::new("adapter", adapter, lr_adapter),
        ];
        for g in &mut groups {
            g.weight_decay = weight_decay;
        }
        groups
    }

    /// Turns an example into ids, pixels and targets; `rng` samples the reference cell;
    /// `robust_ce` masks the box's other cells at the reference target.
    pub fn encode(
        &self,
        ex: &GazeExample,
        rng: &mut ChaCha8Rng,
        robust_ce: bool,
    ) -> Result<EncodedExample, TrainError> {
        encode_example(self, ex, rng, robust_ce)
    }

    /// Prefill of one sequence with its image: hidden states and prototypes.
    fn forward_one(
        &self,
        ids: &[u32],
        pixel_values: &Tensor,
        grid: GridThw,
    ) -> Result<FocusOutput, TrainError> {
        let vlm = self.focus.vlm();
        let vision = vlm.encode_images(pixel_values, &[grid])?;
        let positions = [vlm.rope_index(ids, &[grid])?];
        let batch = [ids.to_vec()];
        let image = 0..vision.embeds.dim(0)?;
        Ok(self.focus.forward(
            &FocusInput {
                input_ids: &batch,
                vision: Some(&vision),
                images: std::slice::from_ref(&image),
                positions: Some(&positions),
                ..Default::default()
            },
            None,
        )?)
    }

    /// The loss of one encoded example.
    pub fn loss(&self, enc: &EncodedExample) -> Result<LossTerms, TrainError> {
        let out = self.forward_one(&enc.ids, &enc.pixel_values, enc.grid)?;
        let lm = lm_loss(&self.focus, &out, std::slice::from_ref(&enc.targets))?;
        let logits = self.gaze_logits(&out.hidden, &out.prototypes[0], enc.t_star, enc.cells)?;
        let g = gaze_loss(&logits, &enc.gaze)?;
        let gaze = g.total(self.config.kl_weight)?;
        let total = (&lm + (gaze * self.config.gaze_weight)?)?;
        Ok(LossTerms {
            lm: lm.to_scalar::<f32>()? as f64,
            bce: g.bce.to_scalar::<f32>()? as f64,
            kl: g.kl.to_scalar::<f32>()? as f64,
            total,
        })
    }

    /// Gaze logits `(1, H, W)` from the hidden state at `t_star` (paper eq. gaze-readout).
    fn gaze_logits(
        &self,
        hidden: &Tensor,
        protos: &Tensor,
        t_star: usize,
        cells: (usize, usize),
    ) -> Result<Tensor, TrainError> {
        let h = hidden.get(0)?.narrow(0, t_star, 1)?; // (1, D)
        let z = self.focus.reference_scores(&h, protos)?; // (1, N)
        Ok(self.adapter.forward(&z, cells)?)
    }

    /// One forward pass on a resized frame and its scene description → `Ĝ` `(H, W)` in (0, 1)
    /// (App. A.2.2: chat prompt + the fixed scaffold, read at its last token).
    pub fn predict(&self, frame: &image::RgbImage, scene: &str) -> Result<Vec<f32>, TrainError> {
        let PromptInputs {
            mut ids,
            pixel_values,
            grid,
            cells,
        } = prompt_inputs(self, frame, scene)?;
        ids.extend(scaffold_ids(self, cells.0 * cells.1)?);
        let out = self.forward_one(&ids, &pixel_values, grid)?;
        let logits = self.gaze_logits(&out.hidden, &out.prototypes[0], ids.len() - 1, cells)?;
        Ok(sigmoid(&logits.get(0)?)?.flatten_all()?.to_vec1::<f32>()?)
    }

    /// Greedy completion of the gaze prompt (focus span with its reference, then the
    /// explanation), as text with `<|VRT_k|>` printed; at most `max_new_tokens` tokens.
    pub fn explain(
        &self,
        frame: &image::RgbImage,
        scene: &str,
        max_new_tokens: usize,
    ) -> Result<String, TrainError> {
        let PromptInputs {
            ids,
            pixel_values,
            grid,
            cells,
        } = prompt_inputs(self, frame, scene)?;
        let params = SamplingParams::greedy(max_new_tokens, self.tokenizer.default_stop_ids());
        let out = generate_mixed(&self.focus, &ids, &pixel_values, grid, &params, |_| Ok(()))?;
        let tok =
            ReferenceTokenizer::new(&self.tokenizer, self.focus.vrt_base(), cells.0 * cells.1)?;
        let ids: Vec<u32> = out.tokens.iter().map(|t| t.id).collect();
        Ok(tok.decode(&ids)?)
    }

    /// Writes the files that describe the model into `dest`: the description files that exist
    /// in `source` (the directory the model was loaded from) and `focusdrive.json`.
    pub fn write_description(&self, source: &Path, dest: &Path) -> Result<(), TrainError> {
        for name in DESCRIPTION_FILES {
            let from = source.join(name);
            if from.is_file() {
                std::fs::copy(&from, dest.join(name)).map_err(|e| TrainError::io(&from, e))?;
            }
        }
        let text = serde_json::to_string_pretty(&self.config).expect("plain config");
        let path = dest.join(CONFIG_FILE);
        std::fs::write(&path, text).map_err(|e| TrainError::io(&path, e))
    }

    /// Writes a complete model directory to `dir`: the description files of `source` (the
    /// directory the model was loaded from), `focusdrive.json` and `model.safetensors`. The
    /// directory is written beside `dir` and renamed into place.
    pub fn export(&self, source: &Path, dir: &Path) -> Result<(), TrainError> {
        let tmp = dir.with_extension("partial");
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
        }
        std::fs::create_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
        self.write_description(source, &tmp)?;
        let weights = tmp.join("model.safetensors");
        self.varmap
            .save(&weights)
            .map_err(|source| TrainError::Tensors {
                path: weights,
                source,
            })?;
        if dir.exists() {
            std::fs::remove_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
        }
        std::fs::rename(&tmp, dir).map_err(|e| TrainError::io(dir, e))?;
        Ok(())
    }
}

/// `focusdrive.json` of `dir`, when present.
pub fn read_config(dir: &Path) -> Result<Option<GazeModelConfig>, TrainError> {
    let path = dir.join(CONFIG_FILE);
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| TrainError::io(&path, e))?;
    let mut de = serde_json::Deserializer::from_str(&text);
    serde_path_to_error::deserialize(&mut de)
        .map(Some)
        .map_err(|e| TrainError::StateJson {
            path: path.clone(),
            field: e.path().to_string(),
            message: e.inner().to_string(),
        })
}

/// Sets every variable the directory's safetensors hold (any float dtype → f32) and returns
/// the names of those it does not hold. With `complete`, every variable must be present;
/// otherwise only the VLM's.
fn load_weights(
    dir: &Path,
    varmap: &VarMap,
    complete: bool,
) -> Result<HashSet<String>, TrainError> {
    let files = safetensors_files(dir)?;
    // SAFETY: read-only mmap of checkpoint files that are not modified while loading.
    let st = unsafe { candle_core::safetensors::MmapedSafetensors::multi(&files) }.map_err(
        |source| TrainError::Tensors {
            path: dir.to_path_buf(),
            source,
        },
    )?;
    let data = varmap.data().lock().expect("varmap lock");
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    let mut fresh = HashSet::new();
    for name in names {
        let var = &data[name];
        let head = name.starts_with("gaze_adapter.")
            || name.starts_with("vis_norm.")
            || name.starts_with("vis_proj.")
            || name.starts_with("vrt_id_embed.");
        let t = match st.load(name, &Device::Cpu) {
            Ok(t) => t,
            Err(_) if head && !complete => {
                fresh.insert(name.clone());
                continue;
            }
            Err(_) => {
                return Err(TrainError::MissingTensor {
                    origin: dir.display().to_string(),
                    name: name.clone(),
                    available: st.tensors().len(),
                })
            }
        };
        if t.dims() != var.dims() {
            return Err(TrainError::ShapeMismatch {
                name: name.clone(),
                found: t.dims().to_vec(),
                expected: var.dims().to_vec(),
                context: dir.display().to_string(),
            });
        }
        var.set(&t.to_dtype(DType::F32)?.to_device(var.device())?)?;
    }
    Ok(fresh)
}
