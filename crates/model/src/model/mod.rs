//! The FocusDrive model: one type for every task — Qwen3-VL + PaDT visual references
//! (+ the optional gaze adapter) — with its codec, loading, export and description.
//!
//! Reference: paper Sec. 3.3–3.4 and App. A.1–A.3; `../shared/spec/qwen3vl-padt.md` §6–8.
//!
//! What it is: [`FocusDriveModel`] loads a plain Hugging Face Qwen3-VL directory (the heads then
//! start from their initialisation, drawn from a seed: PaDT's zero LayerNorm, normal(0, 0.02)
//! linears and learned-id table, PyTorch's `U(±1/√fan_in)` adapter convolutions with zero biases)
//! or one of ours (`focusdrive.json` + every head in the safetensors), either **trainable** (every
//! parameter a named candle `Var`) or **frozen** (memory-mapped tensors, no gradients — the KL
//! reference policy of GRPO). It exports a directory that transformers loads as Qwen3-VL
//! (unknown head tensors aside) and we load as FocusDrive, and describes itself
//! ([`ModelSummary`]). Its [`Codec`] turns images and texts into ids, targets and cells.
//! It computes in f32, or in bf16 over its f32 parameters
//! ([`FocusDriveModel::with_compute_dtype`], mixed precision with f32 master weights).
//! What it is not: a task — losses, data and evaluation live in `focusdrive-train`.
//!
//! A model directory:
//! ```text
//! config.json tokenizer.json [tokenizer_config.json] preprocessor_config.json|processor_config.json
//! [generation_config.json] chat_template.jinja|.json  the Qwen3-VL part, as transformers writes it
//!                                                    (an export without a source template writes
//!                                                    the Qwen3-VL Instruct one, `qwen3vl::chat`)
//! model.safetensors                                  VLM (transformers' names), vis_norm.*, vis_proj.*,
//!                                                    [vrt_id_embed.weight], [gaze_adapter.*]
//! focusdrive.json                                    ModelDescription
//! ```

mod codec;
mod description;

use crate::error::{ModelError, Result};
pub use codec::{user_text, Codec, Encoded, ImageInput};
pub use description::{ModelDescription, DESCRIPTION_FILE, DESCRIPTION_VERSION};

use crate::gaze::{GazeAdapter, GazeAdapterConfig};
use crate::padt::{
    encode_images, lm_losses, FocusInput, FocusModel, FocusOutput, FocusPrompt, LmTargets, Variant,
};
use crate::qwen3vl::checkpoint::{
    load_config, load_preprocessor, set_created_file_mode, weight_files,
};
use crate::qwen3vl::{reinit_seeded, ChatTokenizer, ImageProcessor, Qwen3Vl};
use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{Init, VarBuilder, VarMap};
use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

/// Files of a model directory that describe (not weigh) its Qwen3-VL part; copied along with
/// every export and checkpoint.
pub(crate) const CONFIG_FILES: [&str; 8] = [
    "config.json",
    "tokenizer.json",
    "tokenizer_config.json",
    "preprocessor_config.json",
    "processor_config.json",
    "generation_config.json",
    "chat_template.jinja",
    "chat_template.json",
];

/// The weights file an export writes.
pub const WEIGHTS_FILE: &str = "model.safetensors";

/// transformers' `initializer_range` of Qwen3-VL: the std of fresh matrices.
const INIT_STD: f64 = 0.02;

/// How to load a model directory for training.
#[derive(Debug, Clone)]
pub struct ModelLoadOptions {
    /// The heads to build; `None` uses the directory's `focusdrive.json` (a plain Qwen3-VL
    /// directory then gets the default FocusDrive planner heads). With an explicit description
    /// a head the files lack starts fresh and tensors of heads it does not have are ignored
    /// (e.g. text-CoT SFT from a reference warm-up drops the projector).
    pub description: Option<ModelDescription>,
    /// Seed of the fresh heads' draws.
    pub seed: u64,
    /// Where the parameters live (f32; [`FocusDriveModel::with_compute_dtype`] may make the
    /// forward compute in bf16 over them).
    pub device: Device,
}

impl Default for ModelLoadOptions {
    fn default() -> Self {
        Self {
            description: None,
            seed: 0,
            device: Device::Cpu,
        }
    }
}

/// Whether a checkpoint name belongs to a FocusDrive head (not to Qwen3-VL).
pub(crate) fn is_head_tensor(name: &str) -> bool {
    ["vis_norm.", "vis_proj.", "vrt_id_embed.", "gaze_adapter."]
        .iter()
        .any(|p| name.starts_with(p))
}

/// Initialisation of the adapter's convolutions: PyTorch's default weight bound
/// (`kaiming_uniform_(a=√5)` = `U(±1/√fan_in)`), biases zero (ours; PyTorch draws them from
/// the same bound). Other parameters keep [`reinit_seeded`]'s rule.
fn head_init(name: &str, shape: &[usize]) -> Option<Init> {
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

/// A FocusDrive model with its codec (module doc).
pub struct FocusDriveModel {
    /// Qwen3-VL + references.
    pub network: FocusModel,
    /// The gaze readout `f_φ`, when the description has one.
    pub gaze: Option<GazeAdapter>,
    /// Tokenizer, processor and reference ids.
    pub codec: Codec,
    /// The heads' description (`focusdrive.json`).
    pub description: ModelDescription,
    dir: PathBuf,
    varmap: Option<VarMap>,
}

impl std::fmt::Debug for FocusDriveModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FocusDriveModel")
            .field("dir", &self.dir)
            .field("description", &self.description)
            .field("frozen", &self.is_frozen())
            .finish()
    }
}

fn tensors_error(path: &Path) -> impl FnOnce(candle_core::Error) -> ModelError + '_ {
    move |source| ModelError::Tensors {
        path: path.to_path_buf(),
        source,
    }
}

impl FocusDriveModel {
    /// Loads `dir` trainable (module doc; [`ModelLoadOptions`] says which heads).
    pub fn load(dir: &Path, opts: &ModelLoadOptions) -> Result<Self> {
        let stored = ModelDescription::read(dir)?;
        let own = opts.description.is_none() && stored.is_some();
        let description = match (&opts.description, stored) {
            (Some(d), _) => {
                d.validate(&dir.join(DESCRIPTION_FILE))?;
                d.clone()
            }
            (None, Some(d)) => d,
            (None, None) => ModelDescription::default(),
        };
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &opts.device);
        let (network, gaze, codec) = build(dir, &description, vb.clone(), vb)?;
        // The directory's own heads must all be there; heads of another description may start fresh.
        let fresh = load_weights(dir, &varmap, |name| !own && is_head_tensor(name))?;
        if !fresh.is_empty() {
            let mut names: Vec<&String> = fresh.iter().collect();
            names.sort();
            tracing::info!(dir = %dir.display(), fresh = ?names, "heads drawn fresh from the seed");
        }
        reinit_seeded(
            &varmap,
            opts.seed,
            INIT_STD,
            |n| fresh.contains(n),
            head_init,
        )?;
        Ok(Self {
            network,
            gaze,
            codec,
            description,
            dir: dir.to_path_buf(),
            varmap: Some(varmap),
        })
    }

    /// Loads one of our model directories frozen: memory-mapped tensors without gradients (the
    /// GRPO reference policy). Every head of its `focusdrive.json` must be in the files.
    pub fn load_frozen(dir: &Path, device: &Device) -> Result<Self> {
        Self::load_frozen_as(dir, device, DType::F32)
    }

    /// [`FocusDriveModel::load_frozen`] with Qwen3-VL's weights held in `dtype` and the forward
    /// computing in it: [`DType::F32`], or [`DType::BF16`], which halves the memory the weights
    /// take (a bf16 checkpoint, as Qwen3-VL-2B's, is then read as it is stored), as a bf16
    /// transformers model holds them. Not quite the bits of f32 weights under
    /// [`FocusDriveModel::with_compute_dtype`] bf16: that mixed precision keeps the f32
    /// islands' weights (LayerNorm's affine part) f32. The FocusDrive heads stay f32 (the
    /// projector is cast at its use, the gaze adapter runs in f32).
    pub fn load_frozen_as(dir: &Path, device: &Device, dtype: DType) -> Result<Self> {
        if !matches!(dtype, DType::F32 | DType::BF16) {
            return Err(ModelError::ComputeDtype { dtype });
        }
        let path = dir.join(DESCRIPTION_FILE);
        let description = ModelDescription::read(dir)?.ok_or_else(|| ModelError::Description {
            path: path.clone(),
            field: ".".into(),
            message: "missing: a frozen model must be a FocusDrive model directory (an SFT run's `model/`)"
                .into(),
        })?;
        let files = weight_files(dir)?;
        // SAFETY: read-only mmap of checkpoint files that are not modified while loaded.
        let st = unsafe { candle_core::safetensors::MmapedSafetensors::multi(&files) }
            .map_err(tensors_error(dir))?;
        // The heads' names and shapes, from a throwaway build (heads are small).
        let probe = VarMap::new();
        let cfg = load_config(dir)?;
        let d = cfg.text_config.hidden_size;
        build_heads(
            &description,
            d,
            VarBuilder::from_varmap(&probe, DType::F32, &Device::Cpu),
        )?;
        let available = st.tensors().len();
        for (name, var) in probe.data().lock().expect("varmap lock").iter() {
            let found = st.get(name).map_err(|_| ModelError::MissingTensor {
                dir: dir.to_path_buf(),
                name: name.clone(),
                why: "its focusdrive.json has this head",
                available,
            })?;
            if found.shape() != var.dims() {
                return Err(ModelError::ShapeMismatch {
                    dir: dir.to_path_buf(),
                    name: name.clone(),
                    expected: var.dims().to_vec(),
                    found: found.shape().to_vec(),
                });
            }
        }
        // SAFETY: as above.
        let mmapped = |dtype| {
            unsafe { VarBuilder::from_mmaped_safetensors(&files, dtype, device) }
                .map_err(tensors_error(dir))
        };
        let (network, gaze, codec) =
            build(dir, &description, mmapped(dtype)?, mmapped(DType::F32)?)?;
        let model = Self {
            network,
            gaze,
            codec,
            description,
            dir: dir.to_path_buf(),
            varmap: None,
        };
        model.with_compute_dtype(dtype)
    }

    /// The directory the model was loaded from.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Whether the model was loaded without gradients.
    pub fn is_frozen(&self) -> bool {
        self.varmap.is_none()
    }

    /// The format variant.
    pub fn variant(&self) -> Variant {
        self.description.padt.variant
    }

    /// Where the model runs.
    pub fn device(&self) -> &Device {
        self.network.vlm().device()
    }

    /// The dtype the forward computes in (f32 unless [`FocusDriveModel::with_compute_dtype`]
    /// set bf16); the parameters are f32 either way.
    pub fn compute_dtype(&self) -> DType {
        self.network.vlm().dtype()
    }

    /// The model computing in `dtype`: [`DType::F32`] (the default) or [`DType::BF16`]
    /// (mixed precision as DeepSpeed's bf16 mode, the setting of PaDT's and the paper's runs:
    /// `../shared/spec/qwen3vl-padt.md` §6.5).
    ///
    /// With bf16 the parameters stay the f32 [`Var`]s of [`FocusDriveModel::params`] — the
    /// master weights, which the optimiser updates and [`FocusDriveModel::export`] writes as
    /// today — and the forward casts each one to bf16 where it meets an activation, so
    /// activations flow in bf16 and every gradient arrives back on its variable in f32. The f32
    /// islands of a bf16 forward are transformers': the RMSNorm / LayerNorm statistics, the
    /// attention softmax, the vision rope, the loss's logits and log-softmax; the gaze adapter
    /// runs in f32 on its f32 weights (its input scores are cast up).
    ///
    /// No loss scaling is needed (nor done): bf16 has f32's 8-bit exponent, so a gradient f32
    /// can hold (down to ~1e-38) does not underflow in bf16; only the mantissa is shorter
    /// (8 bits, ~0.4 % relative rounding). f16's 5-bit exponent flushes gradients below
    /// ~6e-8 to zero, which is why f16 training scales the loss — and why f16 is refused
    /// here ([`ModelError::ComputeDtype`]).
    ///
    /// A run setting, not part of the model: it is not written to `focusdrive.json`. CPU
    /// training stays f32 (candle's bf16 element-wise CPU kernels are slower than its f32
    /// ones); bf16 training is meant for GPUs. A frozen model (the GRPO reference, `plan
    /// predict --bf16`) may compute in bf16 too, and may hold its weights in bf16
    /// ([`FocusDriveModel::load_frozen_as`]).
    pub fn with_compute_dtype(mut self, dtype: DType) -> Result<Self> {
        if !matches!(dtype, DType::F32 | DType::BF16) {
            return Err(ModelError::ComputeDtype { dtype });
        }
        self.network = self.network.with_compute_dtype(dtype)?;
        Ok(self)
    }

    /// Every trainable parameter by its checkpoint name, sorted (empty when frozen).
    pub fn params(&self) -> Vec<(String, Var)> {
        let Some(varmap) = &self.varmap else {
            return Vec::new();
        };
        let data = varmap.data().lock().expect("varmap lock");
        let mut v: Vec<(String, Var)> = data
            .iter()
            .map(|(n, var)| (n.clone(), var.clone()))
            .collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }

    /// Prefill of one sequence with its image: final hidden states and the prototypes.
    pub fn forward_one(&self, ids: &[u32], image: &ImageInput) -> Result<FocusOutput> {
        self.forward_batch(&[(ids, image)])
    }

    /// Prefill of a batch of sequences, each with its own image, as one right-padded forward
    /// (the images in one vision call): hidden states `(B, L, D)` with L the longest sequence
    /// (rows past a sample's length are padding) and each sample's prototypes. Equal to
    /// [`FocusDriveModel::forward_one`] per sample within float rounding.
    pub(crate) fn forward_batch(&self, samples: &[(&[u32], &ImageInput)]) -> Result<FocusOutput> {
        let vlm = self.network.vlm();
        let prompts: Vec<FocusPrompt<'_>> = samples
            .iter()
            .map(|&(ids, image)| FocusPrompt {
                ids,
                pixel_values: &image.pixel_values,
                grid: image.grid,
            })
            .collect();
        let (vision, images) = encode_images(&self.network, &prompts)?;
        let positions = samples
            .iter()
            .map(|(ids, image)| vlm.rope_index(ids, &[image.grid]))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        let batch: Vec<Vec<u32>> = samples.iter().map(|(ids, _)| ids.to_vec()).collect();
        self.network.forward(
            &FocusInput {
                input_ids: &batch,
                vision: Some(&vision),
                images: &images,
                positions: Some(&positions),
                ..Default::default()
            },
            None,
        )
    }

    /// Teacher-forced forward of encoded examples as one right-padded batch
    /// ([`FocusDriveModel::forward_batch`]): the output and each example's PaDT completion loss
    /// ([`lm_losses`]), in order.
    pub fn completion_losses(&self, encs: &[&Encoded]) -> Result<(FocusOutput, Vec<Tensor>)> {
        let samples: Vec<(&[u32], &ImageInput)> =
            encs.iter().map(|e| (e.ids.as_slice(), &e.image)).collect();
        let out = self.forward_batch(&samples)?;
        let targets: Vec<LmTargets> = encs.iter().map(|e| e.targets.clone()).collect();
        let losses = lm_losses(&self.network, &out, &targets)?;
        Ok((out, losses))
    }

    /// Gaze logits `(1, H_g, W_g)` of sample `sample` of a forward output, from its hidden state
    /// at `position` (paper eq. gaze-readout: `f_φ(P(I)·h_{t*})`).
    pub fn gaze_logits(
        &self,
        out: &FocusOutput,
        sample: usize,
        position: usize,
        image: &ImageInput,
    ) -> Result<Tensor> {
        let adapter = self.gaze.as_ref().ok_or(ModelError::NoGazeAdapter)?;
        let protos = out
            .prototypes
            .get(sample)
            .ok_or(ModelError::NoGazeAdapter)?;
        let h = out.hidden.get(sample)?.narrow(0, position, 1)?; // (1, D)
        let z = self.network.reference_scores(&h, protos)?; // (1, N)
        adapter.forward(&z, image.shape())
    }

    /// Writes the files that describe the model into `dest`: the Qwen3-VL config files of the
    /// directory it was loaded from (the Qwen3-VL Instruct chat template as
    /// `chat_template.jinja` where it has none, so that transformers' `apply_chat_template`
    /// works on every export) and `focusdrive.json`.
    pub fn write_description(&self, dest: &Path) -> Result<()> {
        for name in CONFIG_FILES {
            let from = self.dir.join(name);
            if from.is_file() {
                std::fs::copy(&from, dest.join(name)).map_err(|e| ModelError::io(&from, e))?;
            }
        }
        if !has_chat_template(&self.dir) {
            let path = dest.join("chat_template.jinja");
            std::fs::write(&path, crate::qwen3vl::chat::CHAT_TEMPLATE)
                .map_err(|e| ModelError::io(&path, e))?;
        }
        let path = dest.join(DESCRIPTION_FILE);
        std::fs::write(&path, self.description.to_json()).map_err(|e| ModelError::io(&path, e))
    }

    /// Writes a complete model directory to `dest` (config files, `focusdrive.json`,
    /// `model.safetensors`), built beside it and renamed into place.
    pub fn export(&self, dest: &Path) -> Result<()> {
        let varmap = self
            .varmap
            .as_ref()
            .ok_or(ModelError::Frozen { what: "export" })?;
        let tmp = dest.with_extension("partial");
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| ModelError::io(&tmp, e))?;
        }
        std::fs::create_dir_all(&tmp).map_err(|e| ModelError::io(&tmp, e))?;
        let written = self.write_description(&tmp).and_then(|()| {
            let weights = tmp.join(WEIGHTS_FILE);
            varmap.save(&weights).map_err(tensors_error(&weights))?;
            set_created_file_mode(&weights).map_err(|e| ModelError::io(&weights, e))
        });
        if let Err(e) = written {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
        if dest.exists() {
            std::fs::remove_dir_all(dest).map_err(|e| ModelError::io(dest, e))?;
        }
        std::fs::rename(&tmp, dest).map_err(|e| ModelError::io(dest, e))
    }

    /// What the model is, for people and logs.
    pub fn describe(&self) -> ModelSummary {
        let cfg = self.network.vlm().config();
        let mut counts: BTreeMap<&'static str, usize> = BTreeMap::new();
        for (name, var) in self.params() {
            let part = match name.split('.').next().unwrap_or("") {
                "gaze_adapter" => "gaze adapter",
                "vis_norm" | "vis_proj" | "vrt_id_embed" => "references",
                _ if name.starts_with("model.visual.") => "vision tower",
                _ => "language model",
            };
            *counts.entry(part).or_default() += var.elem_count();
        }
        ModelSummary {
            dir: self.dir.clone(),
            variant: self.variant(),
            frozen: self.is_frozen(),
            text_layers: cfg.text_config.num_hidden_layers,
            hidden: cfg.text_config.hidden_size,
            vision_layers: cfg.vision_config.depth,
            vocab: cfg.text_config.vocab_size,
            rank: self.description.padt.rank,
            gaze_adapter: self.description.gaze_adapter.clone(),
            frame: self.description.frame,
            parameters: counts.into_iter().collect(),
        }
    }
}

/// Whether a checkpoint directory carries a chat template where transformers looks for one
/// (`chat_template.jinja`, `chat_template.json`, or `chat_template` in `tokenizer_config.json`).
fn has_chat_template(dir: &Path) -> bool {
    if dir.join("chat_template.jinja").is_file() || dir.join("chat_template.json").is_file() {
        return true;
    }
    std::fs::read_to_string(dir.join("tokenizer_config.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|v| v.get("chat_template").is_some())
}

/// What [`FocusDriveModel::describe`] reports.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ModelSummary {
    /// The directory it was loaded from.
    pub dir: PathBuf,
    /// Format variant.
    pub variant: Variant,
    /// Loaded without gradients.
    pub frozen: bool,
    /// Decoder layers.
    pub text_layers: usize,
    /// Decoder width D.
    pub hidden: usize,
    /// Vision-tower blocks.
    pub vision_layers: usize,
    /// Embedding rows V (the first reference id).
    pub vocab: usize,
    /// Projector rank r.
    pub rank: usize,
    /// The gaze adapter, if any.
    pub gaze_adapter: Option<GazeAdapterConfig>,
    /// Frame size, if images are resized first.
    pub frame: Option<[u32; 2]>,
    /// Trainable parameters per part (empty when frozen).
    pub parameters: Vec<(&'static str, usize)>,
}

impl std::fmt::Display for ModelSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "FocusDrive model {}", self.dir.display())?;
        writeln!(
            f,
            "  variant {}{}; Qwen3-VL {} text layers × {}, {} vision blocks, vocabulary {}",
            self.variant,
            if self.frozen { " (frozen)" } else { "" },
            self.text_layers,
            self.hidden,
            self.vision_layers,
            self.vocab
        )?;
        if self.variant.has_references() {
            writeln!(
                f,
                "  references: projector rank {}, <|VRT_k|> = id {} + k",
                self.rank, self.vocab
            )?;
        }
        match &self.gaze_adapter {
            Some(g) => writeln!(
                f,
                "  gaze adapter: {} channels, {}×{} output",
                g.channels, g.out_size[0], g.out_size[1]
            )?,
            None => writeln!(f, "  no gaze adapter")?,
        }
        if let Some([w, h]) = self.frame {
            writeln!(f, "  images resized to {w}×{h} first")?;
        }
        if !self.parameters.is_empty() {
            let total: usize = self.parameters.iter().map(|p| p.1).sum();
            let parts: Vec<String> = self
                .parameters
                .iter()
                .map(|(part, n)| format!("{part} {n}"))
                .collect();
            writeln!(f, "  {total} trainable parameters ({})", parts.join(", "))?;
        }
        Ok(())
    }
}

/// The heads of `description` on width `d` (projector and learned table through
/// [`FocusModel::new`], the adapter here).
fn build_heads(description: &ModelDescription, d: usize, vb: VarBuilder) -> Result<()> {
    if description.padt.has_references() {
        crate::padt::VisualProjector::new(d, &description.padt, vb.clone())?;
        if description.padt.variant.learned_ids() {
            vb.pp("vrt_id_embed").get_with_hints(
                (description.padt.learned_id_rows, d),
                "weight",
                Init::Randn {
                    mean: 0.0,
                    stdev: INIT_STD,
                },
            )?;
        }
    }
    if let Some(g) = &description.gaze_adapter {
        GazeAdapter::new(g, vb.pp("gaze_adapter"))?;
    }
    Ok(())
}

/// Qwen3-VL (from `vlm_vb`), references and adapter (from `heads_vb`) and the codec of `dir`.
fn build(
    dir: &Path,
    description: &ModelDescription,
    vlm_vb: VarBuilder,
    heads_vb: VarBuilder,
) -> Result<(FocusModel, Option<GazeAdapter>, Codec)> {
    let cfg = load_config(dir)?;
    let processor = ImageProcessor::new(load_preprocessor(dir)?);
    let tokenizer = ChatTokenizer::from_dir(dir, &cfg)?;
    let vlm = Qwen3Vl::new(&cfg, vlm_vb)?;
    let network = FocusModel::new(vlm, &description.padt, heads_vb.clone())?;
    let gaze = description
        .gaze_adapter
        .as_ref()
        .map(|g| GazeAdapter::new(g, heads_vb.pp("gaze_adapter")))
        .transpose()?;
    let codec = Codec::new(
        tokenizer,
        processor,
        network.vrt_base(),
        cfg.vision_config.spatial_merge_size,
        dir.to_path_buf(),
    )?;
    Ok((network, gaze, codec))
}

/// Sets every variable of `varmap` the directory's safetensors hold (any float dtype → f32)
/// and returns the names of those it does not hold; a missing tensor is an error unless
/// `may_be_fresh(name)`. Tensors no variable asks for are ignored (logged).
fn load_weights(
    dir: &Path,
    varmap: &VarMap,
    may_be_fresh: impl Fn(&str) -> bool,
) -> Result<HashSet<String>> {
    let files = weight_files(dir)?;
    // SAFETY: read-only mmap of checkpoint files that are not modified while loading.
    let st = unsafe { candle_core::safetensors::MmapedSafetensors::multi(&files) }
        .map_err(tensors_error(dir))?;
    let data = varmap.data().lock().expect("varmap lock");
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    let mut fresh = HashSet::new();
    for name in names {
        let var = &data[name];
        let t = match st.load(name, &Device::Cpu) {
            Ok(t) => t,
            Err(_) if may_be_fresh(name) => {
                fresh.insert(name.clone());
                continue;
            }
            Err(_) => {
                return Err(ModelError::MissingTensor {
                    dir: dir.to_path_buf(),
                    name: name.clone(),
                    why: if is_head_tensor(name) {
                        "its focusdrive.json has this head"
                    } else {
                        "every Qwen3-VL weight must be present"
                    },
                    available: st.tensors().len(),
                })
            }
        };
        if t.dims() != var.dims() {
            return Err(ModelError::ShapeMismatch {
                dir: dir.to_path_buf(),
                name: name.clone(),
                expected: var.dims().to_vec(),
                found: t.dims().to_vec(),
            });
        }
        var.set(&t.to_dtype(DType::F32)?.to_device(var.device())?)?;
    }
    let unused = st
        .tensors()
        .iter()
        .filter(|(n, _)| !data.contains_key(n))
        .count();
    if unused > 0 {
        tracing::info!(dir = %dir.display(), unused, "checkpoint tensors not used by this model's heads");
    }
    Ok(fresh)
}
