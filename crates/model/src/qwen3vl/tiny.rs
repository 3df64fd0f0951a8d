//! A fresh tiny Qwen3-VL checkpoint directory, for CPU runs without downloaded weights
//! (`--model tiny`).
//!
//! What it is: the same files a Hugging Face Qwen3-VL directory holds — `config.json`,
//! `tokenizer.json` (+ `tokenizer_config.json`), `preprocessor_config.json`,
//! `generation_config.json`, `model.safetensors` — for a model a few hundred kilobytes in size,
//! so that every command that takes a real checkpoint runs on it unchanged. The tokenizer is a
//! byte-level BPE trained on a corpus the caller gives (the training texts), with Qwen's
//! pre-tokenizer split and special tokens in Qwen's order, as `tools/golden/qwen3vl.py` builds
//! its fixture tokenizer; the embedding table has unused rows past the tokenizer, as the real
//! one does (151 936 rows for 151 669 tokens), so PaDT's filler tokens exist here too.
//! Weights follow transformers' `_init_weights` for Qwen3-VL with a seeded stream
//! ([`reinit_seeded`]): matrices normal(0, `initializer_range`), biases zero, norms one.
//! What it is not: a distilled or pretrained model — it starts from noise.

use super::checkpoint::load_config;
use super::model::Qwen3Vl;
use crate::error::{ModelError, Result};
use candle_core::{DType, Device, Tensor};
use candle_nn::{Init, VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use std::path::Path;
use tokenizers::decoders::DecoderWrapper;
use tokenizers::models::bpe::{BpeTrainerBuilder, BPE};
use tokenizers::normalizers::unicode::NFC;
use tokenizers::normalizers::NormalizerWrapper;
use tokenizers::pre_tokenizers::byte_level::ByteLevel;
use tokenizers::pre_tokenizers::sequence::Sequence;
use tokenizers::pre_tokenizers::split::{Split, SplitPattern};
use tokenizers::pre_tokenizers::PreTokenizerWrapper;
use tokenizers::processors::PostProcessorWrapper;
use tokenizers::{AddedToken, SplitDelimiterBehavior, TokenizerImpl};

/// Qwen2/Qwen3's pre-tokenizer split pattern.
const QWEN_SPLIT: &str = r"(?i:'s|'t|'re|'ve|'m|'ll|'d)|[^\r\n\p{L}\p{N}]?\p{L}+|\p{N}| ?[^\s\p{L}\p{N}]+[\r\n]*|\s*[\r\n]+|\s+(?!\S)|\s+";

/// Special tokens in Qwen's order (ids follow the BPE vocabulary).
const SPECIALS: [&str; 14] = [
    "<|endoftext|>",
    "<|im_start|>",
    "<|im_end|>",
    "<|object_ref_start|>",
    "<|object_ref_end|>",
    "<|box_start|>",
    "<|box_end|>",
    "<|quad_start|>",
    "<|quad_end|>",
    "<|vision_start|>",
    "<|vision_end|>",
    "<|vision_pad|>",
    "<|image_pad|>",
    "<|video_pad|>",
];

/// Non-special added tokens of the Qwen3 tokenizer that FocusDrive's completions use.
const ADDED: [&str; 2] = ["<think>", "</think>"];

/// Sizes of the tiny model. The defaults train at a few steps per second on one CPU core
/// with a 512×288 frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TinySpec {
    /// BPE vocabulary size before the special tokens.
    pub bpe_vocab: usize,
    /// Text width D.
    pub hidden: usize,
    /// Text decoder layers.
    pub layers: usize,
    /// Vision width.
    pub vision_hidden: usize,
    /// Vision blocks.
    pub vision_depth: usize,
    /// Pixel budget of the processor, `[shortest_edge, longest_edge]` (pixel counts; the
    /// default is Qwen3-VL's own).
    pub pixel_budget: [usize; 2],
}

impl Default for TinySpec {
    fn default() -> Self {
        Self {
            bpe_vocab: 768,
            hidden: 64,
            layers: 2,
            vision_hidden: 32,
            vision_depth: 2,
            pixel_budget: [65_536, 16_777_216],
        }
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ModelError + '_ {
    move |source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn tok_err(
    context: &str,
) -> impl FnOnce(Box<dyn std::error::Error + Send + Sync>) -> ModelError + '_ {
    move |e| ModelError::Tokenizer {
        context: context.to_string(),
        message: e.to_string(),
    }
}

/// Trains the byte-level BPE on `corpus` and adds Qwen's special tokens.
fn train_tokenizer(corpus: &[String], bpe_vocab: usize) -> Result<tokenizers::Tokenizer> {
    let split = Split::new(
        SplitPattern::Regex(QWEN_SPLIT.into()),
        SplitDelimiterBehavior::Isolated,
        false,
    )
    .map_err(tok_err("split pattern"))?;
    let byte_level = ByteLevel::new(false, false, false);
    let mut tok: TokenizerImpl<
        BPE,
        NormalizerWrapper,
        PreTokenizerWrapper,
        PostProcessorWrapper,
        DecoderWrapper,
    > = TokenizerImpl::new(BPE::default());
    tok.with_normalizer(Some(NormalizerWrapper::NFC(NFC)))
        .map_err(tok_err("normalizer"))?;
    tok.with_pre_tokenizer(Some(PreTokenizerWrapper::Sequence(Sequence::new(vec![
        PreTokenizerWrapper::Split(split),
        PreTokenizerWrapper::ByteLevel(byte_level),
    ]))));
    tok.with_decoder(Some(DecoderWrapper::ByteLevel(byte_level)));
    let mut trainer = BpeTrainerBuilder::new()
        .vocab_size(bpe_vocab)
        .min_frequency(1)
        .show_progress(false)
        .initial_alphabet(ByteLevel::alphabet().into_iter().collect())
        .build();
    tok.train(&mut trainer, corpus.iter())
        .map_err(tok_err("training"))?;
    let specials: Vec<AddedToken> = SPECIALS
        .iter()
        .map(|s| AddedToken::from(*s, true).normalized(false))
        .collect();
    tok.add_special_tokens(specials)
        .map_err(tok_err("special tokens"))?;
    let added: Vec<AddedToken> = ADDED
        .iter()
        .map(|s| AddedToken::from(*s, false).normalized(false))
        .collect();
    tok.add_tokens(added).map_err(tok_err("added tokens"))?;
    Ok(tok.into())
}

/// Re-draws the variables of `varmap` that `select` names from a seeded stream, in name
/// order, as transformers' `_init_weights` does for Qwen3-VL: constant variables (norm
/// weights, the zero-initialised PaDT norm) are kept, `*.bias` becomes zero and every other
/// variable normal(0, `std`) — unless `rule` returns an [`Init`] for its name and shape, which
/// then wins (e.g. PyTorch's Kaiming-uniform default for convolutions). candle's CPU generator
/// cannot be seeded, hence this pass; variables about to be loaded from a checkpoint are left
/// out with `select`, so they are not drawn for nothing.
pub fn reinit_seeded(
    varmap: &VarMap,
    seed: u64,
    std: f64,
    select: impl Fn(&str) -> bool,
    rule: impl Fn(&str, &[usize]) -> Option<Init>,
) -> Result<()> {
    let data = varmap.data().lock().map_err(|_| ModelError::Poisoned {
        what: "variable map",
    })?;
    let mut names: Vec<&String> = data.keys().filter(|n| select(n)).collect();
    names.sort();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for name in names {
        let var = &data[name];
        let shape = var.dims().to_vec();
        let n: usize = shape.iter().product();
        let init = match rule(name, &shape) {
            Some(init) => init,
            None => {
                let flat = var.as_tensor().flatten_all()?.to_dtype(DType::F32)?;
                let (lo, hi) = (
                    flat.min(0)?.to_scalar::<f32>()?,
                    flat.max(0)?.to_scalar::<f32>()?,
                );
                if lo == hi {
                    continue;
                }
                if name.ends_with(".bias") {
                    Init::Const(0.0)
                } else {
                    Init::Randn {
                        mean: 0.0,
                        stdev: std,
                    }
                }
            }
        };
        let values: Vec<f32> = match init {
            Init::Const(c) => vec![c as f32; n],
            Init::Randn { mean, stdev } => (0..n)
                .map(|_| (mean + stdev * standard_normal(&mut rng)) as f32)
                .collect(),
            Init::Uniform { lo, up } => (0..n)
                .map(|_| (lo + (up - lo) * rng.gen::<f64>()) as f32)
                .collect(),
            Init::Kaiming { .. } => return Err(ModelError::KaimingInit { name: name.clone() }),
        };
        let t = Tensor::from_vec(values, shape.as_slice(), var.device())?.to_dtype(var.dtype())?;
        var.set(&t)?;
    }
    Ok(())
}

/// One standard-normal draw (Box–Muller; the second value is discarded for simplicity).
fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.gen::<f64>();
    let u2: f64 = rng.gen::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Writes a fresh tiny checkpoint directory to `dir` (created; must not exist), with a
/// tokenizer trained on `corpus` and weights drawn from `seed`. The directory appears whole
/// or not at all (written beside it, then renamed).
pub fn write_tiny_checkpoint(
    dir: &Path,
    corpus: &[String],
    spec: &TinySpec,
    seed: u64,
) -> Result<()> {
    if dir.exists() {
        return Err(ModelError::AlreadyExists {
            path: dir.to_path_buf(),
        });
    }
    let tmp = dir.with_extension("partial");
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;

    // 1. Tokenizer; the embedding table has unused rows past it, like the real one.
    let tok = train_tokenizer(corpus, spec.bpe_vocab)?;
    let id = |s: &str| {
        tok.token_to_id(s).ok_or_else(|| ModelError::Tokenizer {
            context: "tiny tokenizer".into(),
            message: format!("`{s}` was not added"),
        })
    };
    let n_tok = tok.get_vocab_size(true);
    let vocab_size = (n_tok + 10).div_ceil(64) * 64;
    let tok_path = tmp.join("tokenizer.json");
    tok.save(&tok_path, false)
        .map_err(tok_err("saving tokenizer.json"))?;

    // 2. Configs, in the spellings transformers 5.x writes.
    let (endoftext, im_end) = (id("<|endoftext|>")?, id("<|im_end|>")?);
    let head_dim = 32;
    let config = json!({
        "architectures": ["Qwen3VLForConditionalGeneration"],
        "model_type": "qwen3_vl",
        "dtype": "float32",
        "image_token_id": id("<|image_pad|>")?,
        "video_token_id": id("<|video_pad|>")?,
        "vision_start_token_id": id("<|vision_start|>")?,
        "vision_end_token_id": id("<|vision_end|>")?,
        "tie_word_embeddings": true,
        "text_config": {
            "model_type": "qwen3_vl_text",
            "attention_bias": false,
            "bos_token_id": endoftext,
            "eos_token_id": im_end,
            "pad_token_id": endoftext,
            "head_dim": head_dim,
            "hidden_act": "silu",
            "hidden_size": spec.hidden,
            "initializer_range": 0.02,
            "intermediate_size": 2 * spec.hidden,
            "max_position_embeddings": 8192,
            "num_attention_heads": 4,
            "num_hidden_layers": spec.layers,
            "num_key_value_heads": 2,
            "rms_norm_eps": 1e-6,
            "rope_parameters": {
                "mrope_interleaved": true,
                "mrope_section": [6, 5, 5],
                "rope_theta": 5_000_000.0,
                "rope_type": "default"
            },
            "tie_word_embeddings": true,
            "vocab_size": vocab_size
        },
        "vision_config": {
            "model_type": "qwen3_vl_vision",
            "deepstack_visual_indexes": [0],
            "depth": spec.vision_depth,
            "hidden_act": "gelu_pytorch_tanh",
            "hidden_size": spec.vision_hidden,
            "in_channels": 3,
            "initializer_range": 0.02,
            "intermediate_size": 2 * spec.vision_hidden,
            "num_heads": 2,
            "num_position_embeddings": 256,
            "out_hidden_size": spec.hidden,
            "patch_size": 16,
            "spatial_merge_size": 2,
            "temporal_patch_size": 2
        }
    });
    let preprocessor = json!({
        "image_processor_type": "Qwen2VLImageProcessor",
        "do_convert_rgb": true, "do_normalize": true, "do_rescale": true, "do_resize": true,
        "image_mean": [0.5, 0.5, 0.5], "image_std": [0.5, 0.5, 0.5],
        "merge_size": 2, "patch_size": 16, "temporal_patch_size": 2, "resample": 3,
        "rescale_factor": 1.0 / 255.0,
        "size": {"shortest_edge": spec.pixel_budget[0], "longest_edge": spec.pixel_budget[1]}
    });
    let tokenizer_config = json!({
        "eos_token": "<|im_end|>", "pad_token": "<|endoftext|>",
        "clean_up_tokenization_spaces": false, "model_max_length": 8192,
        "processor_class": "Qwen3VLProcessor", "tokenizer_class": "Qwen2TokenizerFast"
    });
    let generation = json!({
        "bos_token_id": endoftext, "pad_token_id": endoftext,
        "eos_token_id": [im_end, endoftext], "do_sample": false
    });
    for (name, value) in [
        ("config.json", &config),
        ("preprocessor_config.json", &preprocessor),
        ("tokenizer_config.json", &tokenizer_config),
        ("generation_config.json", &generation),
    ] {
        let path = tmp.join(name);
        let text = serde_json::to_string_pretty(value)
            .map_err(|source| ModelError::Serialize { name, source })?;
        std::fs::write(&path, text).map_err(io(&path))?;
    }

    // 3. Weights: build the model on a VarMap, re-draw from the seed, save.
    let cfg = load_config(&tmp)?;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    Qwen3Vl::new(&cfg, vb)?;
    reinit_seeded(&varmap, seed, 0.02, |_| true, |_, _| None)?;
    let weights = tmp.join("model.safetensors");
    varmap.save(&weights)?;
    super::checkpoint::set_created_file_mode(&weights).map_err(io(&weights))?;
    // 4. What the directory was made from, so that a caller reusing it can check.
    let origin = TinyOrigin::new(corpus, spec, seed);
    let origin_path = tmp.join(TINY_ORIGIN_FILE);
    std::fs::write(&origin_path, origin.to_json()).map_err(io(&origin_path))?;
    std::fs::rename(&tmp, dir).map_err(io(dir))?;
    Ok(())
}

/// The file of a tiny checkpoint that records what it was made from ([`TinyOrigin`]).
pub const TINY_ORIGIN_FILE: &str = "tiny.json";

/// What a tiny checkpoint was made from: the spec, the seed and the tokenizer corpus (its size
/// and a 64-bit FNV-1a hash of its texts).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct TinyOrigin {
    /// Weight seed.
    pub seed: u64,
    /// `[bpe_vocab, hidden, layers, vision_hidden, vision_depth, min_pixels, max_pixels]`.
    pub spec: [usize; 7],
    /// Texts in the corpus.
    pub corpus_texts: usize,
    /// FNV-1a (64-bit) of the texts, each followed by a 0 byte, as 16 hex digits.
    pub corpus_fnv1a: String,
}

impl TinyOrigin {
    /// The origin of a tiny checkpoint written from `corpus`, `spec` and `seed`.
    pub fn new(corpus: &[String], spec: &TinySpec, seed: u64) -> Self {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for t in corpus {
            for b in t.bytes().chain(std::iter::once(0)) {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
        Self {
            seed,
            spec: [
                spec.bpe_vocab,
                spec.hidden,
                spec.layers,
                spec.vision_hidden,
                spec.vision_depth,
                spec.pixel_budget[0],
                spec.pixel_budget[1],
            ],
            corpus_texts: corpus.len(),
            corpus_fnv1a: format!("{h:016x}"),
        }
    }

    /// The recorded origin of the tiny checkpoint in `dir` (`None` without `tiny.json`).
    pub fn read(dir: &Path) -> Result<Option<Self>> {
        let path = dir.join(TINY_ORIGIN_FILE);
        if !path.is_file() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| ModelError::json(&path, e))
    }

    fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default() + "\n"
    }
}
