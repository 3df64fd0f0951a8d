//! Qwen3-VL configuration files: `config.json`, the image processor config and
//! `generation_config.json`.
//!
//! What it is: serde structs whose field names are the checkpoint's own JSON names
//! (`configuration_qwen3_vl.py`, spec §1), plus validation that turns the two rope
//! spellings (`rope_parameters` in transformers ≥ 5, `rope_scaling` + `rope_theta` in 4.57
//! checkpoints such as Qwen3-VL-2B-Instruct) into one resolved [`TextRope`].
//! What it is not: a general HF config reader — fields this port does not use are ignored,
//! and values it cannot honour (another rope type, an unknown activation) are errors.

use crate::error::{ModelError, Result};
use serde::Deserialize;
use std::path::Path;

fn default_image_token_id() -> u32 {
    151655
}
fn default_video_token_id() -> u32 {
    151656
}
fn default_vision_start_token_id() -> u32 {
    151652
}
fn default_vision_end_token_id() -> u32 {
    151653
}

/// Rope settings as written in `rope_parameters` or `rope_scaling`.
#[derive(Debug, Clone, Deserialize, Default)]
pub struct RopeParameters {
    /// `default` for the text decoder, `axial` for the vision tower.
    #[serde(default, alias = "type")]
    pub rope_type: Option<String>,
    /// Base θ of the inverse frequencies.
    #[serde(default)]
    pub rope_theta: Option<f64>,
    /// MRoPE frequency slots per axis (T, H, W); sums to head_dim / 2.
    #[serde(default)]
    pub mrope_section: Option<Vec<usize>>,
    /// Informational only: transformers always interleaves for Qwen3-VL (spec §1).
    #[serde(default)]
    pub mrope_interleaved: Option<bool>,
}

/// The resolved text rope: θ and the interleaved MRoPE sections.
#[derive(Debug, Clone, PartialEq)]
pub struct TextRope {
    /// Base θ (5,000,000 for Qwen3-VL-2B).
    pub theta: f64,
    /// Frequency slots of the T, H and W axes ([24, 20, 20] for head_dim 128).
    pub mrope_section: [usize; 3],
}

/// `text_config`: the Qwen3 decoder.
#[derive(Debug, Clone, Deserialize)]
pub struct TextConfig {
    /// Rows of the embedding table (151936); may exceed the tokenizer's size.
    pub vocab_size: usize,
    /// Model width D.
    pub hidden_size: usize,
    /// MLP width.
    pub intermediate_size: usize,
    /// Number of decoder layers.
    pub num_hidden_layers: usize,
    /// Query heads.
    pub num_attention_heads: usize,
    /// Key/value heads (GQA); defaults to the query heads.
    #[serde(default)]
    pub num_key_value_heads: Option<usize>,
    /// Per-head width; defaults to hidden_size / heads.
    #[serde(default)]
    pub head_dim: Option<usize>,
    /// Only `silu` is supported.
    #[serde(default = "default_silu")]
    pub hidden_act: String,
    /// RMSNorm epsilon.
    #[serde(default = "default_rms_eps")]
    pub rms_norm_eps: f64,
    /// Bias on q/k/v/o projections.
    #[serde(default)]
    pub attention_bias: bool,
    /// transformers ≥ 5 spelling of the rope settings.
    #[serde(default)]
    pub rope_parameters: Option<RopeParameters>,
    /// transformers 4.x spelling of the rope settings.
    #[serde(default)]
    pub rope_scaling: Option<RopeParameters>,
    /// transformers 4.x spelling of θ.
    #[serde(default)]
    pub rope_theta: Option<f64>,
    /// Older checkpoints put the tie flag here.
    #[serde(default)]
    pub tie_word_embeddings: Option<bool>,
    /// Resolved rope (filled by validation).
    #[serde(skip)]
    pub rope: Option<TextRope>,
}

fn default_silu() -> String {
    "silu".into()
}
fn default_rms_eps() -> f64 {
    1e-6
}
fn default_gelu_tanh() -> String {
    "gelu_pytorch_tanh".into()
}

/// `vision_config`: the ViT, its mergers and deepstack.
#[derive(Debug, Clone, Deserialize)]
pub struct VisionConfig {
    /// Number of vision blocks.
    pub depth: usize,
    /// ViT width.
    pub hidden_size: usize,
    /// `gelu_pytorch_tanh` (Qwen3-VL) or `gelu` (exact erf).
    #[serde(default = "default_gelu_tanh")]
    pub hidden_act: String,
    /// ViT MLP width.
    pub intermediate_size: usize,
    /// ViT heads.
    pub num_heads: usize,
    /// Image channels (3).
    #[serde(default = "default_in_channels")]
    pub in_channels: usize,
    /// Patch side in pixels (16).
    pub patch_size: usize,
    /// Merge block side (2).
    pub spatial_merge_size: usize,
    /// Frames per temporal patch (2).
    pub temporal_patch_size: usize,
    /// Width of the merger output, equal to the text hidden size.
    pub out_hidden_size: usize,
    /// Rows of the learned position table, a square (2304 = 48²).
    pub num_position_embeddings: usize,
    /// Vision blocks (0-based) whose output feeds a deepstack merger.
    #[serde(default)]
    pub deepstack_visual_indexes: Vec<usize>,
    /// Vision rope settings (`axial`, θ = 10000 when absent).
    #[serde(default)]
    pub rope_parameters: Option<RopeParameters>,
}

fn default_in_channels() -> usize {
    3
}

/// The top-level `config.json` of a `Qwen3VLForConditionalGeneration` checkpoint.
#[derive(Debug, Clone, Deserialize)]
pub struct Config {
    /// The decoder.
    pub text_config: TextConfig,
    /// The vision tower.
    pub vision_config: VisionConfig,
    /// `<|image_pad|>`.
    #[serde(default = "default_image_token_id")]
    pub image_token_id: u32,
    /// `<|video_pad|>`.
    #[serde(default = "default_video_token_id")]
    pub video_token_id: u32,
    /// `<|vision_start|>`.
    #[serde(default = "default_vision_start_token_id")]
    pub vision_start_token_id: u32,
    /// `<|vision_end|>`.
    #[serde(default = "default_vision_end_token_id")]
    pub vision_end_token_id: u32,
    /// Whether `lm_head` is `embed_tokens` (true for Qwen3-VL-2B).
    #[serde(default)]
    pub tie_word_embeddings: Option<bool>,
    /// Storage dtype (`float32`, `bfloat16`), transformers ≥ 5 spelling.
    #[serde(default)]
    pub dtype: Option<String>,
    /// Storage dtype, transformers 4.x spelling.
    #[serde(default)]
    pub torch_dtype: Option<String>,
}

impl Config {
    /// Reads and validates `config.json`.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| ModelError::io(path, e))?;
        Self::from_json(&text, path)
    }

    /// Parses and validates config JSON; `path` is only used in messages.
    pub(crate) fn from_json(text: &str, path: &Path) -> Result<Self> {
        let mut cfg: Config = serde_json::from_str(text).map_err(|e| ModelError::json(path, e))?;
        cfg.validate(path)?;
        Ok(cfg)
    }

    /// Whether the output head is tied to the input embedding table.
    pub fn tied(&self) -> bool {
        self.tie_word_embeddings
            .or(self.text_config.tie_word_embeddings)
            .unwrap_or(false)
    }

    /// The resolved text rope (always present after validation).
    pub(crate) fn text_rope(&self) -> &TextRope {
        self.text_config
            .rope
            .as_ref()
            .expect("Config is only constructed through validate()")
    }

    /// Vision rope θ (10000 unless `vision_config.rope_parameters.rope_theta` says otherwise).
    pub(crate) fn vision_rope_theta(&self) -> f64 {
        self.vision_config
            .rope_parameters
            .as_ref()
            .and_then(|r| r.rope_theta)
            .unwrap_or(10000.0)
    }

    fn validate(&mut self, path: &Path) -> Result<()> {
        let bad = |field: &str, message: String| ModelError::Unsupported {
            path: path.to_path_buf(),
            field: field.to_string(),
            message,
        };
        // Sizes first: a zero would surface later as a shape error naming no file or field.
        let t = &self.text_config;
        let v = &self.vision_config;
        for (field, value) in [
            ("text_config.vocab_size", t.vocab_size),
            ("text_config.hidden_size", t.hidden_size),
            ("text_config.intermediate_size", t.intermediate_size),
            ("text_config.num_hidden_layers", t.num_hidden_layers),
            ("vision_config.depth", v.depth),
            ("vision_config.hidden_size", v.hidden_size),
            ("vision_config.intermediate_size", v.intermediate_size),
            ("vision_config.in_channels", v.in_channels),
            ("vision_config.patch_size", v.patch_size),
            ("vision_config.spatial_merge_size", v.spatial_merge_size),
            ("vision_config.temporal_patch_size", v.temporal_patch_size),
        ] {
            if value == 0 {
                return Err(bad(field, "must be > 0, got 0".into()));
            }
        }
        if !(t.rms_norm_eps > 0.0 && t.rms_norm_eps.is_finite()) {
            return Err(bad(
                "text_config.rms_norm_eps",
                format!("{} must be a finite number > 0", t.rms_norm_eps),
            ));
        }
        // Deepstack merger k feeds decoder layer k, so there must be a layer per merger.
        if v.deepstack_visual_indexes.len() > t.num_hidden_layers {
            return Err(bad(
                "vision_config.deepstack_visual_indexes",
                format!(
                    "{} deepstack mergers feed the first {} decoder layers, but text_config.num_hidden_layers is {}",
                    v.deepstack_visual_indexes.len(),
                    v.deepstack_visual_indexes.len(),
                    t.num_hidden_layers
                ),
            ));
        }
        let t = &mut self.text_config;
        if t.hidden_act != "silu" {
            return Err(bad(
                "text_config.hidden_act",
                format!("`{}` is not supported; expected `silu`", t.hidden_act),
            ));
        }
        if t.num_attention_heads == 0 {
            return Err(bad("text_config.num_attention_heads", "must be > 0".into()));
        }
        let kv = t.num_key_value_heads.unwrap_or(t.num_attention_heads);
        if kv == 0 || t.num_attention_heads % kv != 0 {
            return Err(bad(
                "text_config.num_key_value_heads",
                format!(
                    "{kv} does not divide num_attention_heads {}",
                    t.num_attention_heads
                ),
            ));
        }
        let head_dim = t.head_dim.unwrap_or(t.hidden_size / t.num_attention_heads);
        if head_dim == 0 || head_dim % 2 != 0 {
            return Err(bad(
                "text_config.head_dim",
                format!("{head_dim} must be even and > 0"),
            ));
        }
        // Two spellings: `rope_parameters` (transformers ≥ 5) or `rope_scaling` + `rope_theta` (4.x).
        let (params, field) = match (&t.rope_parameters, &t.rope_scaling) {
            (Some(p), _) => (p.clone(), "text_config.rope_parameters"),
            (None, Some(p)) => (p.clone(), "text_config.rope_scaling"),
            (None, None) => (RopeParameters::default(), "text_config.rope_parameters"),
        };
        let rope_type = params.rope_type.as_deref().unwrap_or("default");
        if rope_type != "default" {
            return Err(bad(
                &format!("{field}.rope_type"),
                format!("`{rope_type}` is not supported; expected `default`"),
            ));
        }
        let theta = params.rope_theta.or(t.rope_theta).unwrap_or(5_000_000.0);
        if !(theta > 0.0 && theta.is_finite()) {
            return Err(bad(
                &format!("{field}.rope_theta"),
                format!("{theta} must be a finite number > 0"),
            ));
        }
        // transformers falls back to [24, 20, 20] when the section is absent.
        let section = params.mrope_section.unwrap_or_else(|| vec![24, 20, 20]);
        if section.len() != 3 || section.iter().sum::<usize>() != head_dim / 2 {
            return Err(bad(
                &format!("{field}.mrope_section"),
                format!(
                    "{section:?} must have 3 entries summing to head_dim / 2 = {}",
                    head_dim / 2
                ),
            ));
        }
        t.rope = Some(TextRope {
            theta,
            mrope_section: [section[0], section[1], section[2]],
        });
        t.num_key_value_heads = Some(kv);
        t.head_dim = Some(head_dim);

        let v = &self.vision_config;
        if !matches!(v.hidden_act.as_str(), "gelu_pytorch_tanh" | "gelu") {
            return Err(bad(
                "vision_config.hidden_act",
                format!(
                    "`{}` is not supported; expected `gelu_pytorch_tanh` or `gelu`",
                    v.hidden_act
                ),
            ));
        }
        if v.num_heads == 0
            || v.hidden_size % v.num_heads != 0
            || (v.hidden_size / v.num_heads) % 4 != 0
        {
            return Err(bad(
                "vision_config.num_heads",
                format!(
                    "hidden_size {} / num_heads {} must be a multiple of 4",
                    v.hidden_size, v.num_heads
                ),
            ));
        }
        let side = (v.num_position_embeddings as f64).sqrt() as usize;
        if side * side != v.num_position_embeddings || side < 2 {
            return Err(bad(
                "vision_config.num_position_embeddings",
                format!("{} is not a square ≥ 4", v.num_position_embeddings),
            ));
        }
        if let Some(&i) = v.deepstack_visual_indexes.iter().find(|&&i| i >= v.depth) {
            return Err(bad(
                "vision_config.deepstack_visual_indexes",
                format!("index {i} is not below depth {}", v.depth),
            ));
        }
        if v.out_hidden_size != self.text_config.hidden_size {
            return Err(bad(
                "vision_config.out_hidden_size",
                format!(
                    "{} differs from text_config.hidden_size {}",
                    v.out_hidden_size, self.text_config.hidden_size
                ),
            ));
        }
        if let Some(r) = v
            .rope_parameters
            .as_ref()
            .and_then(|r| r.rope_type.as_deref())
        {
            if r != "axial" && r != "default" {
                return Err(bad(
                    "vision_config.rope_parameters.rope_type",
                    format!("`{r}` is not supported; expected `axial`"),
                ));
            }
        }
        Ok(())
    }
}

impl TextConfig {
    /// Key/value heads (resolved).
    pub(crate) fn kv_heads(&self) -> usize {
        self.num_key_value_heads.unwrap_or(self.num_attention_heads)
    }
    /// Per-head width (resolved).
    pub(crate) fn head_dim(&self) -> usize {
        self.head_dim
            .unwrap_or(self.hidden_size / self.num_attention_heads)
    }
}

/// `size` of the image processor: pixel-count bounds (not edge lengths, spec §2.1).
#[derive(Debug, Clone, Deserialize)]
pub struct SizeConfig {
    /// min_pixels.
    pub shortest_edge: u64,
    /// max_pixels.
    pub longest_edge: u64,
}

/// The image processor config (`preprocessor_config.json`, or the `image_processor` entry of
/// `processor_config.json` as transformers ≥ 5 writes it).
#[derive(Debug, Clone, Deserialize)]
pub struct PreprocessorConfig {
    /// Pixel-count bounds.
    pub size: SizeConfig,
    /// Patch side in pixels.
    #[serde(default = "default_patch")]
    pub patch_size: usize,
    /// Frames per temporal patch.
    #[serde(default = "default_two")]
    pub temporal_patch_size: usize,
    /// Merge block side.
    #[serde(default = "default_two")]
    pub merge_size: usize,
    /// Per-channel mean (in [0, 1] units).
    #[serde(default = "default_half3")]
    pub image_mean: Vec<f32>,
    /// Per-channel std (in [0, 1] units).
    #[serde(default = "default_half3")]
    pub image_std: Vec<f32>,
    /// 1/255.
    #[serde(default = "default_rescale")]
    pub rescale_factor: f64,
    /// PIL resample code; only 3 (bicubic) is supported.
    #[serde(default = "default_bicubic")]
    pub resample: u32,
    /// Whether images are resized at all.
    #[serde(default = "default_true")]
    pub do_resize: bool,
}

fn default_patch() -> usize {
    16
}
fn default_two() -> usize {
    2
}
fn default_half3() -> Vec<f32> {
    vec![0.5, 0.5, 0.5]
}
fn default_rescale() -> f64 {
    1.0 / 255.0
}
fn default_bicubic() -> u32 {
    3
}
fn default_true() -> bool {
    true
}

impl PreprocessorConfig {
    /// Parses and validates processor JSON (either layout); `path` is only used in messages.
    pub(crate) fn from_json(text: &str, path: &Path) -> Result<Self> {
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| ModelError::json(path, e))?;
        let inner = value.get("image_processor").cloned().unwrap_or(value);
        let cfg: PreprocessorConfig =
            serde_json::from_value(inner).map_err(|e| ModelError::json(path, e))?;
        let bad = |field: &str, message: String| ModelError::Unsupported {
            path: path.to_path_buf(),
            field: field.to_string(),
            message,
        };
        if cfg.resample != 3 {
            return Err(bad(
                "resample",
                format!("{} is not supported; expected 3 (bicubic)", cfg.resample),
            ));
        }
        if cfg.image_mean.len() != 3 || cfg.image_std.len() != 3 {
            return Err(bad(
                "image_mean",
                "image_mean and image_std need 3 values".into(),
            ));
        }
        if cfg.image_std.iter().any(|&s| s <= 0.0) {
            return Err(bad("image_std", format!("{:?} must be > 0", cfg.image_std)));
        }
        if cfg.patch_size == 0 || cfg.merge_size == 0 || cfg.temporal_patch_size == 0 {
            return Err(bad(
                "patch_size",
                "patch, merge and temporal sizes must be > 0".into(),
            ));
        }
        if cfg.size.shortest_edge > cfg.size.longest_edge {
            return Err(bad(
                "size",
                format!(
                    "shortest_edge (min_pixels) {} exceeds longest_edge (max_pixels) {}",
                    cfg.size.shortest_edge, cfg.size.longest_edge
                ),
            ));
        }
        Ok(cfg)
    }
}

/// `generation_config.json`: stop tokens and sampling defaults.
#[derive(Debug, Clone, Deserialize, Default)]
pub struct GenerationConfig {
    /// One id or a list of ids that end generation.
    #[serde(default)]
    pub eos_token_id: Option<serde_json::Value>,
    /// Whether the checkpoint recommends sampling.
    #[serde(default)]
    pub do_sample: Option<bool>,
    /// Sampling temperature.
    #[serde(default)]
    pub temperature: Option<f64>,
    /// Nucleus mass.
    #[serde(default)]
    pub top_p: Option<f64>,
    /// Top-k cut.
    #[serde(default)]
    pub top_k: Option<usize>,
}

impl GenerationConfig {
    /// Parses generation JSON; `path` is only used in messages.
    pub(crate) fn from_json(text: &str, path: &Path) -> Result<Self> {
        serde_json::from_str(text).map_err(|e| ModelError::json(path, e))
    }

    /// The stop ids it names (empty when absent).
    pub fn eos_ids(&self) -> Vec<u32> {
        match &self.eos_token_id {
            Some(serde_json::Value::Number(n)) => {
                n.as_u64().map(|v| vec![v as u32]).unwrap_or_default()
            }
            Some(serde_json::Value::Array(a)) => a
                .iter()
                .filter_map(|v| v.as_u64().map(|v| v as u32))
                .collect(),
            _ => Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Qwen3-VL-2B-Instruct config in the transformers 4.57 spelling (spec §1).
    const QWEN3VL_2B: &str = r#"{
      "architectures": ["Qwen3VLForConditionalGeneration"],
      "image_token_id": 151655, "video_token_id": 151656,
      "vision_start_token_id": 151652, "vision_end_token_id": 151653,
      "model_type": "qwen3_vl", "tie_word_embeddings": true,
      "text_config": {
        "hidden_size": 2048, "intermediate_size": 6144, "num_hidden_layers": 28,
        "num_attention_heads": 16, "num_key_value_heads": 8, "head_dim": 128,
        "hidden_act": "silu", "rms_norm_eps": 1e-6, "vocab_size": 151936,
        "max_position_embeddings": 262144, "attention_bias": false,
        "rope_scaling": {"mrope_interleaved": true, "mrope_section": [24, 20, 20], "rope_type": "default"},
        "rope_theta": 5000000, "tie_word_embeddings": true, "dtype": "bfloat16"
      },
      "vision_config": {
        "depth": 24, "hidden_size": 1024, "hidden_act": "gelu_pytorch_tanh",
        "intermediate_size": 4096, "num_heads": 16, "in_channels": 3, "patch_size": 16,
        "spatial_merge_size": 2, "temporal_patch_size": 2, "out_hidden_size": 2048,
        "num_position_embeddings": 2304, "deepstack_visual_indexes": [5, 11, 17]
      },
      "torch_dtype": "bfloat16"
    }"#;

    #[test]
    fn rope_scaling_spelling_resolves() {
        let cfg = Config::from_json(QWEN3VL_2B, Path::new("config.json")).unwrap();
        assert_eq!(
            cfg.text_rope(),
            &TextRope {
                theta: 5e6,
                mrope_section: [24, 20, 20]
            }
        );
        assert!(cfg.tied());
        assert_eq!(
            cfg.dtype.as_deref().or(cfg.torch_dtype.as_deref()),
            Some("bfloat16")
        );
        assert_eq!(cfg.text_config.kv_heads(), 8);
        assert_eq!(cfg.vision_rope_theta(), 10000.0);
    }

    #[test]
    fn rope_parameters_spelling_resolves() {
        let json = QWEN3VL_2B.replace(
            r#""rope_scaling": {"mrope_interleaved": true, "mrope_section": [24, 20, 20], "rope_type": "default"},
        "rope_theta": 5000000,"#,
            r#""rope_parameters": {"mrope_section": [24, 20, 20], "rope_type": "default", "rope_theta": 1000000.0},"#,
        );
        let cfg = Config::from_json(&json, Path::new("config.json")).unwrap();
        assert_eq!(cfg.text_rope().theta, 1e6);
    }

    #[test]
    fn unsupported_values_name_the_field() {
        let json = QWEN3VL_2B.replace("[24, 20, 20]", "[24, 20, 19]");
        let err = Config::from_json(&json, Path::new("c.json"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("text_config.rope_scaling.mrope_section"),
            "{err}"
        );
        let json = QWEN3VL_2B.replace(r#""rope_type": "default""#, r#""rope_type": "yarn""#);
        let err = Config::from_json(&json, Path::new("c.json"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("rope_type") && err.contains("yarn"), "{err}");
        let json = QWEN3VL_2B.replace("[5, 11, 17]", "[5, 11, 24]");
        let err = Config::from_json(&json, Path::new("c.json"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("deepstack_visual_indexes"), "{err}");
    }

    /// Regression (issue #12): `num_hidden_layers: 0` failed at the first forward with
    /// "3 deepstack features for 0 decoder layers", naming neither file nor field.
    #[test]
    fn zero_sizes_name_the_file_and_field() {
        // (text replaced, field the error must name)
        let cases = [
            (
                r#""num_hidden_layers": 28"#,
                r#""num_hidden_layers": 0"#,
                "text_config.num_hidden_layers",
            ),
            (
                r#""num_hidden_layers": 28"#,
                r#""num_hidden_layers": 2"#,
                "vision_config.deepstack_visual_indexes",
            ),
            (
                r#""vocab_size": 151936"#,
                r#""vocab_size": 0"#,
                "text_config.vocab_size",
            ),
            (r#""depth": 24"#, r#""depth": 0"#, "vision_config.depth"),
            (
                r#""patch_size": 16"#,
                r#""patch_size": 0"#,
                "vision_config.patch_size",
            ),
            (
                r#""rms_norm_eps": 1e-6"#,
                r#""rms_norm_eps": 0"#,
                "text_config.rms_norm_eps",
            ),
            (
                r#""rope_theta": 5000000"#,
                r#""rope_theta": -1"#,
                "text_config.rope_scaling.rope_theta",
            ),
        ];
        for (from, to, field) in cases {
            assert!(QWEN3VL_2B.contains(from), "{from}");
            let err = Config::from_json(&QWEN3VL_2B.replace(from, to), Path::new("m/config.json"))
                .unwrap_err()
                .to_string();
            assert!(
                err.starts_with("m/config.json: field `") && err.contains(&format!("`{field}`")),
                "{to}: {err}"
            );
        }
    }

    #[test]
    fn preprocessor_both_layouts() {
        let flat = r#"{"size": {"shortest_edge": 65536, "longest_edge": 16777216}, "patch_size": 16,
            "temporal_patch_size": 2, "merge_size": 2, "image_mean": [0.5,0.5,0.5],
            "image_std": [0.5,0.5,0.5], "rescale_factor": 0.00392156862745098, "resample": 3}"#;
        let a = PreprocessorConfig::from_json(flat, Path::new("p.json")).unwrap();
        assert_eq!(a.size.longest_edge, 16_777_216);
        let nested =
            format!("{{\"image_processor\": {flat}, \"processor_class\": \"Qwen3VLProcessor\"}}");
        let b = PreprocessorConfig::from_json(&nested, Path::new("p.json")).unwrap();
        assert_eq!(b.size.shortest_edge, 65536);
        let err = PreprocessorConfig::from_json(
            &flat.replace("\"resample\": 3", "\"resample\": 2"),
            Path::new("p.json"),
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("resample"), "{err}");
    }

    #[test]
    fn generation_eos_forms() {
        let g = GenerationConfig::from_json(
            r#"{"eos_token_id": [151645, 151643], "top_k": 20}"#,
            Path::new("g"),
        )
        .unwrap();
        assert_eq!(g.eos_ids(), vec![151645, 151643]);
        let g = GenerationConfig::from_json(r#"{"eos_token_id": 7}"#, Path::new("g")).unwrap();
        assert_eq!(g.eos_ids(), vec![7]);
    }
}
