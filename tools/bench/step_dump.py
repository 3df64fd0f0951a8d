"""What the PyTorch twins of the Rust step examples (`gaze_step.py`, `plan_step.py`) share: their
command line (the Rust example's --out, --threads, --steps, --tol), the thread count and quiet
transformers logging they set, and the dump they read (`step.json`, `step.safetensors`)."""

import argparse
import json
import pathlib

import torch
from safetensors.torch import load_file
from transformers.utils import logging


def open_dump(description):
    """Parses the command line, sets torch's threads and returns (args, step.json, the dumped tensors)."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("dir", type=pathlib.Path, help="the Rust example's --out")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--tol", type=float, default=1e-4, help="max relative difference")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    logging.set_verbosity_error()  # the FocusDrive heads' tensors are `unexpected` to transformers
    step = json.loads((a.dir / "step.json").read_text())
    return a, step, load_file(a.dir / "step.safetensors")
