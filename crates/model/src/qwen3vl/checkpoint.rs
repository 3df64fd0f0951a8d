//! Loading a Hugging Face Qwen3-VL checkpoint directory as it is.
//!
//! What it is: `config.json`, single or sharded safetensors (`model.safetensors` or
//! `model.safetensors.index.json` + shards), bf16 or f32 storage converted to the requested
//! dtype, the tied head, `tokenizer.json`, the image processor config
//! (`preprocessor_config.json`, or `processor_config.json` as transformers ≥ 5 writes it) and
//! `generation_config.json` when present. Each missing or unsupported piece is a clear error,
//! and so is a weight holding a NaN or an infinity ([`check_finite`], at load).
//! What it is not: a downloader — nothing is fetched.

use super::chat::ChatTokenizer;
use super::config::{Config, GenerationConfig, PreprocessorConfig};
use super::model::Qwen3Vl;
use super::processor::ImageProcessor;
use crate::error::{ModelError, Result};
use candle_core::{DType, Device};
use candle_nn::VarBuilder;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// How to load a checkpoint.
#[derive(Debug, Clone)]
pub struct CheckpointLoadOptions {
    /// Activation and weight dtype (f32 by default; bf16 where candle supports it).
    pub dtype: DType,
    /// Where the weights live.
    pub device: Device,
}

impl Default for CheckpointLoadOptions {
    fn default() -> Self {
        Self {
            dtype: DType::F32,
            device: Device::Cpu,
        }
    }
}

/// A loaded checkpoint: model, tokenizer, processor and generation defaults.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    /// The checkpoint directory.
    pub dir: PathBuf,
    /// The model.
    pub model: Qwen3Vl,
    /// Tokenizer and chat template.
    pub tokenizer: ChatTokenizer,
    /// Image processor.
    pub processor: ImageProcessor,
    /// Generation defaults (empty when the file is absent).
    pub generation: GenerationConfig,
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| ModelError::io(path, e))
}

/// Gives `path` the permissions of a file freshly created in its folder (what the umask allows,
/// e.g. 0644), as every other file we write has: the safetensors crate writes through a private
/// (0600) temporary file and renames it into place.
pub fn set_created_file_mode(path: &Path) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        let probe = path.with_extension(format!("mode-probe-{}", std::process::id()));
        let created = std::fs::File::create(&probe).and_then(|f| f.metadata());
        let _ = std::fs::remove_file(&probe);
        std::fs::set_permissions(path, created?.permissions())?;
    }
    #[cfg(not(unix))]
    let _ = path;
    Ok(())
}

/// The safetensors files of a checkpoint directory, from the index when there is one.
pub fn safetensors_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let index = dir.join("model.safetensors.index.json");
    if index.exists() {
        let text = read(&index)?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| ModelError::json(&index, e))?;
        let map = v
            .get("weight_map")
            .and_then(|m| m.as_object())
            .ok_or_else(|| ModelError::Unsupported {
                path: index.clone(),
                field: "weight_map".into(),
                message: "expected an object mapping tensor names to shard files".into(),
            })?;
        let mut files = BTreeSet::new();
        for (name, file) in map {
            let file = file.as_str().ok_or_else(|| ModelError::Unsupported {
                path: index.clone(),
                field: format!("weight_map.{name}"),
                message: format!("expected a file name, got {file}"),
            })?;
            files.insert(file.to_string());
        }
        let files: Vec<PathBuf> = files.into_iter().map(|f| dir.join(f)).collect();
        if let Some(missing) = files.iter().find(|f| !f.exists()) {
            return Err(ModelError::Missing {
                dir: dir.to_path_buf(),
                what: format!(
                    "shard {} named by model.safetensors.index.json",
                    missing.display()
                ),
            });
        }
        return Ok(files);
    }
    let single = dir.join("model.safetensors");
    if single.exists() {
        return Ok(vec![single]);
    }
    Err(ModelError::Missing {
        dir: dir.to_path_buf(),
        what: "weights: expected model.safetensors or model.safetensors.index.json with its shards"
            .into(),
    })
}

/// [`safetensors_files`], every tensor checked finite ([`check_finite`]): what every loader
/// reads its weights from.
pub(crate) fn weight_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let files = safetensors_files(dir)?;
    check_finite(&files)?;
    Ok(files)
}

/// Refuses weights holding a NaN or an infinity, naming the first such tensor (in name
/// order, file by file) and element. The check reads each float tensor's stored bits in
/// place (exponent all ones), without converting anything, the tensors in parallel.
pub(crate) fn check_finite(files: &[PathBuf]) -> Result<()> {
    use rayon::prelude::*;
    for file in files {
        // SAFETY: read-only mmap of a checkpoint file that is not modified while loaded.
        let st =
            unsafe { candle_core::safetensors::MmapedSafetensors::new(file) }.map_err(|e| {
                ModelError::Weights {
                    path: file.clone(),
                    message: e.to_string(),
                }
            })?;
        let mut tensors = st.tensors();
        tensors.sort_by(|a, b| a.0.cmp(&b.0));
        let bad = tensors.par_iter().find_map_first(|(name, view)| {
            first_non_finite(view.dtype(), view.data()).map(|(index, value)| (name, index, value))
        });
        if let Some((name, index, value)) = bad {
            return Err(ModelError::NonFinite {
                path: file.clone(),
                name: name.clone(),
                index,
                value,
            });
        }
    }
    Ok(())
}

/// The first element of raw little-endian `data` of `dtype` that is not finite: its index
/// and `NaN`, `+inf` or `-inf`. Integer and boolean tensors have none.
fn first_non_finite(dtype: safetensors::Dtype, data: &[u8]) -> Option<(usize, &'static str)> {
    use safetensors::Dtype;
    // (bytes per element, exponent mask, mantissa mask, sign mask), for the element read as
    // an unsigned little-endian integer.
    let (size, exp, man, sign): (usize, u64, u64, u64) = match dtype {
        Dtype::F64 => (8, 0x7ff0_0000_0000_0000, 0x000f_ffff_ffff_ffff, 1 << 63),
        Dtype::F32 => (4, 0x7f80_0000, 0x007f_ffff, 1 << 31),
        Dtype::F16 => (2, 0x7c00, 0x03ff, 1 << 15),
        Dtype::BF16 => (2, 0x7f80, 0x007f, 1 << 15),
        Dtype::F8_E5M2 => (1, 0x7c, 0x03, 1 << 7),
        // E4M3 (FN) has no infinities; its NaN is S.1111.111.
        Dtype::F8_E4M3 => (1, 0x7f, 0x7f, 1 << 7),
        _ => return None,
    };
    data.chunks_exact(size).enumerate().find_map(|(i, b)| {
        let mut bits = 0u64;
        for (k, byte) in b.iter().enumerate() {
            bits |= u64::from(*byte) << (8 * k);
        }
        (bits & exp == exp).then(|| {
            let value = if bits & man != 0 && (dtype != Dtype::F8_E4M3 || bits & man == man) {
                "NaN"
            } else if bits & sign != 0 {
                "-inf"
            } else {
                "+inf"
            };
            (i, value)
        })
    })
}

/// Reads `config.json` of a checkpoint directory.
pub fn load_config(dir: &Path) -> Result<Config> {
    let path = dir.join("config.json");
    if !path.exists() {
        return Err(ModelError::Missing {
            dir: dir.to_path_buf(),
            what: "config.json".into(),
        });
    }
    Config::from_file(&path)
}

/// Reads the image processor config (`preprocessor_config.json` or `processor_config.json`).
pub(crate) fn load_preprocessor(dir: &Path) -> Result<PreprocessorConfig> {
    for name in ["preprocessor_config.json", "processor_config.json"] {
        let path = dir.join(name);
        if path.exists() {
            return PreprocessorConfig::from_json(&read(&path)?, &path);
        }
    }
    Err(ModelError::Missing {
        dir: dir.to_path_buf(),
        what: "preprocessor_config.json (or processor_config.json with an `image_processor` entry)"
            .into(),
    })
}

/// Builds the model from the directory's safetensors.
pub fn load_model(dir: &Path, cfg: &Config, opts: &CheckpointLoadOptions) -> Result<Qwen3Vl> {
    let files = weight_files(dir)?;
    // SAFETY: the files are memory-mapped read-only; they must not be modified while loaded,
    // which is the contract of every safetensors mmap loader.
    let vb = unsafe { VarBuilder::from_mmaped_safetensors(&files, opts.dtype, &opts.device)? };
    for name in [
        "model.language_model.embed_tokens.weight",
        "model.visual.patch_embed.proj.weight",
    ] {
        if !vb.contains_tensor(name) {
            return Err(ModelError::Missing {
                dir: dir.to_path_buf(),
                what: format!(
                    "tensor `{name}` (expected the transformers ≥ 4.57 Qwen3-VL layout `model.visual.*`, `model.language_model.*`)"
                ),
            });
        }
    }
    if !cfg.tied() && !vb.contains_tensor("lm_head.weight") {
        return Err(ModelError::Missing {
            dir: dir.to_path_buf(),
            what: "tensor `lm_head.weight` (tie_word_embeddings is false)".into(),
        });
    }
    Qwen3Vl::new(cfg, vb)
}

impl Checkpoint {
    /// Loads everything a checkpoint directory holds.
    pub fn load(dir: &Path, opts: &CheckpointLoadOptions) -> Result<Self> {
        let cfg = load_config(dir)?;
        let processor = ImageProcessor::new(load_preprocessor(dir)?);
        let tokenizer = ChatTokenizer::from_dir(dir, &cfg)?;
        let gen_path = dir.join("generation_config.json");
        let generation = if gen_path.exists() {
            GenerationConfig::from_json(&read(&gen_path)?, &gen_path)?
        } else {
            GenerationConfig::default()
        };
        let model = load_model(dir, &cfg, opts)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            model,
            tokenizer,
            processor,
            generation,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use safetensors::Dtype;

    #[test]
    fn non_finite_elements_are_found_in_every_float_dtype() {
        // Values written by hand in each format's bits (IEEE 754 and bfloat16 tables).
        let f32s: Vec<u8> = [1.0f32, -2.5, f32::NEG_INFINITY, f32::NAN]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        assert_eq!(first_non_finite(Dtype::F32, &f32s), Some((2, "-inf")));
        assert_eq!(first_non_finite(Dtype::F32, &f32s[..8]), None);
        // bf16: 1.0 = 0x3f80, +inf = 0x7f80, NaN = 0x7fc0.
        let bf16: Vec<u8> = [0x3f80u16, 0x7fc0, 0x7f80]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        assert_eq!(first_non_finite(Dtype::BF16, &bf16), Some((1, "NaN")));
        // f16: 65504 (largest finite) = 0x7bff, +inf = 0x7c00.
        let f16: Vec<u8> = [0x7bffu16, 0x7c00]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        assert_eq!(first_non_finite(Dtype::F16, &f16), Some((1, "+inf")));
        let f64s: Vec<u8> = [0.0f64, f64::INFINITY]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        assert_eq!(first_non_finite(Dtype::F64, &f64s), Some((1, "+inf")));
        // E4M3: 448 (largest finite) = 0x7e, NaN = 0x7f; E5M2: +inf = 0x7c.
        assert_eq!(
            first_non_finite(Dtype::F8_E4M3, &[0x7e, 0x7f]),
            Some((1, "NaN"))
        );
        assert_eq!(
            first_non_finite(Dtype::F8_E5M2, &[0x7b, 0xfc]),
            Some((1, "-inf"))
        );
        // Integers have no non-finite values, whatever their bits.
        assert_eq!(first_non_finite(Dtype::I32, &[0xff; 8]), None);
    }
}
