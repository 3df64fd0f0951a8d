//! `focusdrive chat`: one user turn with one image against a Qwen3-VL checkpoint directory.
//!
//! Streams the reply to stdout as it is generated, or with `--json` prints one object
//! `{"text", "tokens": [{"id", "text", "logprob"}], "prompt_tokens", "image_grid": [t, h, w]}`.
//! Sampling defaults come from the checkpoint's `generation_config.json` (greedy when it has
//! none or says `do_sample: false`); `--temperature 0` forces greedy. `--top-k` takes a count
//! ≥ 1 or `all` (no top-k filter); 0 is refused, since it reads as "keep no token" — a
//! `top_k: 0` in `generation_config.json` means no filter, as in transformers. Every flag is
//! checked before the checkpoint is loaded; the image is read within `focusdrive-imageio`'s
//! limits.

use super::args::PrecisionArgs;
use crate::output::check_max_new_tokens;
use anyhow::{bail, Context, Result};
use clap::Args;
use focusdrive_imageio::{read_rgb, ReadLimits};
use focusdrive_model::qwen3vl::{generate, Checkpoint, CheckpointLoadOptions, SamplingOptions};
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `focusdrive chat`.
#[derive(Debug, Args)]
pub struct ChatArgs {
    /// Hugging Face Qwen3-VL checkpoint directory (config.json, safetensors, tokenizer.json, …).
    #[arg(long)]
    model: PathBuf,
    /// Image file (PNG or JPEG).
    #[arg(long)]
    image: PathBuf,
    /// The user prompt, placed after the image.
    #[arg(long)]
    prompt: String,
    /// Upper bound on generated tokens (1 to 32768, the model crate's `MAX_NEW_TOKENS`).
    #[arg(long, default_value_t = 256)]
    max_new_tokens: usize,
    /// Sampling temperature; 0 = greedy. Default: generation_config.json.
    #[arg(long)]
    temperature: Option<f64>,
    /// Nucleus mass in (0, 1]. Default: generation_config.json, else 1.
    #[arg(long)]
    top_p: Option<f64>,
    /// Keep only the k most likely tokens (k ≥ 1), or `all` for no top-k filter.
    /// Default: generation_config.json, else all.
    #[arg(long, value_name = "K|all", value_parser = parse_top_k)]
    top_k: Option<TopK>,
    /// Seed of the sampling stream.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    precision: PrecisionArgs,
    /// Print one JSON object instead of streaming text.
    #[arg(long)]
    json: bool,
}

/// `--top-k`: a count of tokens to keep, or all of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TopK {
    /// No top-k filter.
    All,
    /// Keep the k most likely tokens (k ≥ 1).
    Keep(usize),
}

fn parse_top_k(text: &str) -> Result<TopK, String> {
    if text == "all" {
        return Ok(TopK::All);
    }
    match text.parse::<usize>() {
        Ok(0) => {
            Err("0 would keep no token; give a count ≥ 1, or `all` for no top-k filter".into())
        }
        Ok(k) => Ok(TopK::Keep(k)),
        Err(_) => Err(format!("expected a count ≥ 1 or `all`, got `{text}`")),
    }
}

fn check_temperature(t: f64, source: &str) -> Result<()> {
    if !(t >= 0.0 && t.is_finite()) {
        bail!("{source} {t}: expected a finite number ≥ 0");
    }
    Ok(())
}

fn check_top_p(p: f64, source: &str) -> Result<()> {
    if !(p > 0.0 && p <= 1.0) {
        bail!("{source} {p}: expected a value in (0, 1]");
    }
    Ok(())
}

/// Checks the flags given on the command line, before anything is loaded.
fn check_flags(args: &ChatArgs) -> Result<()> {
    if let Some(t) = args.temperature {
        check_temperature(t, "--temperature")?;
    }
    if let Some(p) = args.top_p {
        check_top_p(p, "--top-p")?;
    }
    check_max_new_tokens(args.max_new_tokens, "--max-new-tokens")
}

#[derive(Serialize)]
struct TokenOut {
    id: u32,
    text: String,
    logprob: f32,
}

#[derive(Serialize)]
struct ChatOut {
    text: String,
    tokens: Vec<TokenOut>,
    prompt_tokens: usize,
    image_grid: [usize; 3],
}

/// Validated options of one chat run.
struct ChatOptions {
    args: ChatArgs,
    params: SamplingOptions,
}

impl ChatOptions {
    fn new(args: ChatArgs, ckpt: &Checkpoint) -> Result<Self> {
        let gen = &ckpt.generation;
        let sampled_default = gen.do_sample.unwrap_or(false);
        let temperature = match args.temperature {
            Some(t) => t,
            None if sampled_default => gen.temperature.unwrap_or(1.0),
            None => 0.0,
        };
        let top_p = args
            .top_p
            .or(if sampled_default { gen.top_p } else { None })
            .unwrap_or(1.0);
        let top_k = match args.top_k {
            Some(TopK::All) => None,
            Some(TopK::Keep(k)) => Some(k),
            // transformers: `top_k: 0` in the generation config disables the filter.
            None if sampled_default => gen.top_k.filter(|&k| k > 0),
            None => None,
        };
        // Flags were checked before loading; these checks cover generation_config.json's values.
        check_temperature(temperature, "generation_config.json: field `temperature`:")?;
        check_top_p(top_p, "generation_config.json: field `top_p`:")?;
        let mut stop = gen.eos_ids();
        stop.extend(ckpt.tokenizer.default_stop_ids());
        stop.sort_unstable();
        stop.dedup();
        let params = SamplingOptions {
            temperature,
            top_p,
            top_k,
            seed: args.seed,
            max_new_tokens: args.max_new_tokens,
            stop_tokens: stop,
        };
        Ok(Self { args, params })
    }
}

/// Runs `focusdrive chat`.
pub fn run(args: ChatArgs) -> Result<()> {
    check_flags(&args)?;
    let opts = CheckpointLoadOptions {
        dtype: args.precision.dtype(),
        ..CheckpointLoadOptions::default()
    };
    let ckpt = Checkpoint::load(&args.model, &opts)
        .with_context(|| format!("loading checkpoint {}", args.model.display()))?;
    let opts = ChatOptions::new(args, &ckpt)?;
    let args = &opts.args;
    let image = read_rgb(&args.image, &ReadLimits::default()).context("--image")?;
    let processed = ckpt
        .processor
        .process(&image)
        .with_context(|| format!("processing image {}", args.image.display()))?;
    let pixels = ckpt
        .processor
        .pixel_values(&processed.levels, ckpt.model.device())?;
    let merge = ckpt.model.config().vision_config.spatial_merge_size;
    let ids = ckpt
        .tokenizer
        .chat_ids(&args.prompt, processed.grid.merged_tokens(merge))?;
    tracing::info!(
        prompt_tokens = ids.len(),
        grid = ?processed.grid,
        "prefill"
    );
    let stop = opts.params.stop_tokens.clone();
    let mut generated: Vec<u32> = Vec::new();
    let mut printed = String::new();
    let stdout = std::io::stdout();
    let grid = processed.grid;
    let out = generate(
        &ckpt.model,
        &ids,
        Some((&pixels, &[grid])),
        &opts.params,
        false,
        |tok| {
            if args.json || stop.contains(&tok.id) {
                return Ok(());
            }
            generated.push(tok.id);
            let text = ckpt.tokenizer.decode(&generated)?;
            // Hold back an incomplete UTF-8 sequence until its last byte arrives.
            if !text.ends_with('\u{FFFD}')
                && text.len() > printed.len()
                && text.starts_with(printed.as_str())
            {
                let mut lock = stdout.lock();
                let _ = lock.write_all(&text.as_bytes()[printed.len()..]);
                let _ = lock.flush();
                printed = text;
            }
            Ok(())
        },
    )?;
    let reply_ids: Vec<u32> = out
        .tokens
        .iter()
        .map(|t| t.id)
        .filter(|id| !stop.contains(id))
        .collect();
    let text = ckpt.tokenizer.decode(&reply_ids)?;
    if args.json {
        let tokens = out
            .tokens
            .iter()
            .map(|t| {
                Ok(TokenOut {
                    id: t.id,
                    text: ckpt.tokenizer.decode(&[t.id])?,
                    logprob: t.logprob,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let obj = ChatOut {
            text,
            tokens,
            prompt_tokens: out.prompt_tokens,
            image_grid: [grid.t, grid.h, grid.w],
        };
        println!("{}", serde_json::to_string(&obj)?);
    } else {
        let mut lock = stdout.lock();
        if text.len() > printed.len() && text.starts_with(printed.as_str()) {
            lock.write_all(&text.as_bytes()[printed.len()..])?;
        }
        writeln!(lock)?;
    }
    Ok(())
}
