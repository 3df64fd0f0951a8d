//! GRPO's generation cost on CPU: G = 16 sampled completions of 256 tokens for one scene on
//! the mid config (random weights held as constants, a 512×288 image → 144 image tokens,
//! 178 prompt tokens), sampled as the paper does (temperature 1.1, top-p 1, no top-k).
//!
//! `grouped`: one `generate_batch` with `Prompts::Shared` (one prefill, the cache copied to
//! the 16 rows, lockstep decoding). `sequential`: 16 `generate` calls, one per row seed. The
//! transformers side is `tools/bench/qwen3vl_group_bench.py` (`generate(num_return_sequences
//! = 16, do_sample = True, …)`), and `tools/bench/group_sampling.sh` runs the three
//! interleaved. No stop tokens, so every row decodes all its tokens (transformers'
//! `min_new_tokens`).
//!
//! Run: `RAYON_NUM_THREADS=1 cargo bench -p focusdrive-model --bench group_sampling --
//! [grouped] [sequential] [--rows 16] [--tokens 256]`. Prints the wall time of each mode
//! (one run after a short warm-up) and the process's peak resident memory.

mod common;

use common::{config, peak_rss_mib, print_threads, prompt, random_image, random_model};
use focusdrive_model::qwen3vl::GridThw;
use focusdrive_model::qwen3vl::{
    generate, generate_batch, row_seed, Prompt, Prompts, Qwen3Vl, SamplingOptions, Tensor,
};
use std::time::Instant;

fn params(tokens: usize) -> SamplingOptions {
    SamplingOptions {
        temperature: 1.1,
        top_p: 1.0,
        top_k: None,
        seed: 0,
        max_new_tokens: tokens,
        stop_tokens: Vec::new(),
    }
}

/// The benchmark's scene: the model, the prompt and its image.
struct Scene {
    model: Qwen3Vl,
    ids: Vec<u32>,
    pixels: Tensor,
    grid: GridThw,
}

impl Scene {
    fn seeds(rows: usize) -> impl Iterator<Item = u64> {
        (0..rows as u64).map(|r| row_seed(0, 0, 0, r))
    }

    /// One `generate_batch` of `rows` rows; tokens generated.
    fn grouped(&self, rows: usize, tokens: usize) -> usize {
        let seeds: Vec<u64> = Self::seeds(rows).collect();
        let prompt = Prompt {
            ids: &self.ids,
            image: Some((&self.pixels, std::slice::from_ref(&self.grid))),
        };
        let shared = Prompts::Shared { prompt, rows };
        generate_batch(&self.model, &shared, &params(tokens), &seeds)
            .expect("generate_batch")
            .iter()
            .map(|g| g.tokens.len())
            .sum()
    }

    /// `rows` `generate` calls, one per row seed; tokens generated.
    fn sequential(&self, rows: usize, tokens: usize) -> usize {
        let image = Some((&self.pixels, std::slice::from_ref(&self.grid)));
        Self::seeds(rows)
            .map(|seed| {
                let p = SamplingOptions {
                    seed,
                    ..params(tokens)
                };
                generate(&self.model, &self.ids, image, &p, false, |_| Ok(()))
                    .expect("generate")
                    .tokens
                    .len()
            })
            .sum()
    }
}

fn main() {
    focusdrive_model::allocator::keep_freed_memory();
    // As the CLI: the work on a thread of rayon's pool (`focusdrive_model::threads`).
    focusdrive_model::threads::on_pool(run);
}

fn run() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |flag: &str, default: usize| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .map(|v| v.parse().expect("a whole number"))
            .unwrap_or(default)
    };
    let (rows, tokens) = (value("--rows", 16), value("--tokens", 256));
    let modes: Vec<&str> = ["grouped", "sequential"]
        .into_iter()
        .filter(|m| args.iter().any(|a| a == m))
        .collect();
    let modes = if modes.is_empty() {
        vec!["grouped", "sequential"]
    } else {
        modes
    };
    print_threads();
    let cfg = config("mid");
    let (pixels, grid) = random_image(&cfg, (512, 288));
    let merge = cfg.vision_config.spatial_merge_size;
    let scene = Scene {
        model: random_model(&cfg),
        ids: prompt(&cfg, grid.merged_tokens(merge), 24),
        pixels,
        grid,
    };
    scene.grouped(2, 4); // warm-up
    for mode in modes {
        let t0 = Instant::now();
        let n = match mode {
            "grouped" => scene.grouped(rows, tokens),
            _ => scene.sequential(rows, tokens),
        };
        assert_eq!(n, rows * tokens, "{mode}: every row decodes all its tokens");
        let s = t0.elapsed().as_secs_f64();
        println!(
            "mid {mode}: {rows} × {tokens} tokens ({} prompt tokens) in {s:.2} s ({:.1} tok/s), peak RSS {:.0} MiB",
            scene.ids.len(),
            n as f64 / s,
            peak_rss_mib()
        );
    }
}
