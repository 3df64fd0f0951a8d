#!/usr/bin/env python3
"""PyTorch transformers side of the Qwen3-VL CPU benchmark (Rust side: crates/model/benches/qwen3vl.rs).

Same configs, prompts, image sizes and measurement as the Rust bench: random weights (f32, or
drawn in bf16 with `--dtype bf16`, as the Rust side's `--bf16` holds them), prefill =
`generate(max_new_tokens=1)` (vision + decoder prefill + last logits), decode rate from
`generate(max_new_tokens=N+1) − prefill`, best of `--repeats` (3) after one warm-up (none with
`--repeats 1`), greedy, no stop; the peak resident memory of the runs, the random draw excluded.

    python tools/bench/qwen3vl_bench.py --threads 2 [--dtype bf16] [--image WxH] [--repeats N] [--decode N] [tiny|mid|2b]
"""

import argparse
import json
import os
import resource
import time

import torch
from transformers import Qwen3VLConfig, Qwen3VLForConditionalGeneration

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def prompt(cfg, n_image, n_text):
    v = cfg.text_config.vocab_size
    ids = [151644 % v, 872 % v, 198 % v, cfg.vision_start_token_id]
    ids += [cfg.image_token_id] * n_image + [cfg.vision_end_token_id]
    ids += [100 + i for i in range(n_text)]
    ids += [151645 % v, 198 % v, 151644 % v, 77091 % v, 198 % v]
    return ids


def build(config_path, w, h, n_text, dtype):
    """The random model (seed 0) of a config in `dtype` and the generate() inputs of one w×h image."""
    with open(config_path) as f:
        raw = json.load(f)
    cfg = Qwen3VLConfig(**{k: v for k, v in raw.items() if k not in ("architectures", "transformers_version")})
    torch.manual_seed(0)
    # Drawn directly in the dtype (no f32 copy of a 2B model on the way).
    default = torch.get_default_dtype()
    torch.set_default_dtype(dtype)
    try:
        model = Qwen3VLForConditionalGeneration(cfg).eval()
    finally:
        torch.set_default_dtype(default)
    v = cfg.vision_config
    gh, gw = h // v.patch_size, w // v.patch_size
    n_image = gh * gw // (v.spatial_merge_size**2)
    ids = prompt(cfg, n_image, n_text)
    row = v.in_channels * v.temporal_patch_size * v.patch_size * v.patch_size
    inputs = dict(
        input_ids=torch.tensor([ids]),
        attention_mask=torch.ones(1, len(ids), dtype=torch.long),
        pixel_values=torch.randn(gh * gw, row).to(dtype),
        image_grid_thw=torch.tensor([[1, gh, gw]]),
        mm_token_type_ids=torch.tensor([[1 if t == cfg.image_token_id else 0 for t in ids]]),
    )
    return model, inputs, ids, n_image


def peak_mib():
    """VmHWM of this process in MiB (reset by `reset_peak`)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return 0.0


def reset_peak():
    """The peak resident memory reset to the current one (Linux `clear_refs` 5), as the Rust bench does."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


def run(name, config_path, w, h, n_text, args):
    dtype = {"f32": torch.float32, "bf16": torch.bfloat16}[args.dtype]
    if args.image:
        w, h = (int(v) for v in args.image.split("x"))
    model, inputs, ids, n_image = build(config_path, w, h, n_text, dtype)
    reset_peak()

    def timed(n):
        t0 = time.perf_counter()
        with torch.no_grad():
            out = model.generate(
                **inputs, max_new_tokens=n, min_new_tokens=n, do_sample=False, eos_token_id=None, pad_token_id=0
            )
        assert out.shape[1] == len(ids) + n
        return time.perf_counter() - t0

    if args.repeats > 1:
        timed(1)
    prefill = min(timed(1) for _ in range(args.repeats))
    full = min(timed(args.decode + 1) for _ in range(args.repeats))
    # The decode time is the difference of two runs: not measured when it is within their noise.
    if full > prefill:
        decode = f"{args.decode / (full - prefill):.1f} tok/s"
    else:
        decode = "not measured (within the prefill's noise)"
    print(
        f"{name} {args.dtype}: prompt {len(ids)} tokens ({n_image} image), prefill {len(ids) / prefill:.1f} tok/s "
        f"({prefill * 1e3:.1f} ms), decode {decode}, peak RSS {peak_mib():.0f} MiB"
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--dtype", choices=["f32", "bf16"], default="f32")
    ap.add_argument("--image", help="WxH, replacing each config's image size")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--decode", type=int, default=32)
    ap.add_argument("which", nargs="*", default=["tiny", "mid"])
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats must be at least 1")
    torch.set_num_threads(args.threads)
    print(f"threads: {torch.get_num_threads()}, torch {torch.__version__}")
    if "tiny" in args.which:
        run("tiny", os.path.join(ROOT, "crates/model/tests/fixtures/qwen3vl-tiny/model/config.json"), 96, 64, 24, args)
    if "mid" in args.which:
        run("mid", os.path.join(ROOT, "tools/bench/qwen3vl-mid.json"), 512, 288, 24, args)
    if "2b" in args.which:
        run("2b", os.path.join(ROOT, "tools/bench/qwen3vl-2b.json"), 1920, 1088, 64, args)


if __name__ == "__main__":
    main()
