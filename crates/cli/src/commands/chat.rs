//! `focusdrive chat`: one user turn with one image against a Qwen3-VL checkpoint directory.
//!
//! Streams the reply to stdout as it is generated, or with `--json` prints one object
//! `{"text", "tokens": [{"id", "text", "logprob"}], "prompt_tokens", "image_grid": [t, h, w]}`.
//! Sampling defaults come from the checkpoint's `generation_config.json` (greedy when it has
//! none or says `do_sample: false`); `--temperature 0` forces greedy.

use anyhow::{bail, Context, Result};
use clap::Args;
use focusdrive_model::qwen3vl::{generate, Checkpoint, DType, LoadOptions, SamplingParams};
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
    /// Upper bound on generated tokens.
    #[arg(long, default_value_t = 256)]
    max_new_tokens: usize,
    /// Sampling temperature; 0 = greedy. Default: generation_config.json.
    #[arg(long)]
    temperature: Option<f64>,
    /// Nucleus mass in (0, 1]. Default: generation_config.json, else 1.
    #[arg(long)]
    top_p: Option<f64>,
    /// Keep only the k most likely tokens. Default: generation_config.json, else all.
    #[arg(long)]
    top_k: Option<usize>,
    /// Seed of the sampling stream.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Load and run in bf16 instead of f32.
    #[arg(long)]
    bf16: bool,
    /// Print one JSON object instead of streaming text.
    #[arg(long)]
    json: bool,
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
    params: SamplingParams,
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
        let top_k = args
            .top_k
            .or(if sampled_default { gen.top_k } else { None });
        if !(temperature >= 0.0 && temperature.is_finite()) {
            bail!("--temperature {temperature}: expected a finite number ≥ 0");
        }
        if !(top_p > 0.0 && top_p <= 1.0) {
            bail!("--top-p {top_p}: expected a value in (0, 1]");
        }
        if args.max_new_tokens == 0 {
            bail!("--max-new-tokens must be at least 1");
        }
        let mut stop = gen.eos_ids();
        stop.extend(ckpt.tokenizer.default_stop_ids());
        stop.sort_unstable();
        stop.dedup();
        let params = SamplingParams {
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
    let opts = LoadOptions {
        dtype: if args.bf16 { DType::BF16 } else { DType::F32 },
        ..LoadOptions::default()
    };
    let ckpt = Checkpoint::load(&args.model, &opts)
        .with_context(|| format!("loading checkpoint {}", args.model.display()))?;
    let opts = ChatOptions::new(args, &ckpt)?;
    let args = &opts.args;
    let image = image::open(&args.image)
        .with_context(|| format!("reading image {}", args.image.display()))?
        .to_rgb8();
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
