#!/usr/bin/env python3
"""transformers side of the GRPO group-sampling benchmark (Rust side: crates/model/benches/group_sampling.rs).

The mid config with random f32 weights and one 512×288 image (built by qwen3vl_bench.build),
G = 16 sampled completions of 256 tokens in one call:
generate(num_return_sequences=16, do_sample=True, temperature=1.1, top_p=1.0, top_k=0,
min_new_tokens=256, max_new_tokens=256). top_k=0 turns off transformers' default top-k of 50,
so that both sides sample the paper's untruncated distribution. One timed run after a short
warm-up, as the Rust side.

    python tools/bench/qwen3vl_group_bench.py --threads 1 [--rows 16] [--tokens 256]
"""

import argparse
import os
import resource
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from qwen3vl_bench import ROOT, build  # noqa: E402


def sample(model, inputs, rows, tokens):
    with torch.no_grad():
        out = model.generate(
            **inputs,
            num_return_sequences=rows,
            do_sample=True,
            temperature=1.1,
            top_p=1.0,
            top_k=0,
            min_new_tokens=tokens,
            max_new_tokens=tokens,
            eos_token_id=None,
            pad_token_id=0,
        )
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--rows", type=int, default=16)
    ap.add_argument("--tokens", type=int, default=256)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"threads: {torch.get_num_threads()}, torch {torch.__version__}")
    config = os.path.join(ROOT, "tools/bench/qwen3vl-mid.json")
    model, inputs, ids, _ = build(config, 512, 288, 24, torch.float32)
    torch.manual_seed(0)
    sample(model, inputs, 2, 4)  # warm-up
    t0 = time.perf_counter()
    out = sample(model, inputs, args.rows, args.tokens)
    s = time.perf_counter() - t0
    assert out.shape == (args.rows, len(ids) + args.tokens), out.shape
    n = args.rows * args.tokens
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(
        f"mid transformers: {args.rows} × {args.tokens} tokens ({len(ids)} prompt tokens) in {s:.2f} s "
        f"({n / s:.1f} tok/s), peak RSS {peak:.0f} MiB"
    )


if __name__ == "__main__":
    main()
