"""Python overhead of the PDM scorer: a GRPO group of G = 16 proposals per golden scene scored from Python
(`focusdrive.pdm.Scorer.score_group`) against the same groups scored from Rust directly
(`cargo bench -p focusdrive-pdm --bench score -- group16`, `Scorer::score_many`).

Run (the package installed, e.g. crates/python/run-tests.sh's venv):
    target/py/venv/bin/python tools/bench/python_pdm.py [--rounds 20] [../shared/golden/pdm/public.jsonl]
Proposal k of 16 is the case's trajectory with x scaled by 1 + (k - 8)/40, as the Rust bench builds them.
Prints the time per scene (16 proposals) as the mean of the rounds' medians; measure interleaved with the
Rust bench (Rust, Python, Rust, Python).
"""

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from focusdrive import pdm


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("golden", nargs="?", default="../shared/golden/pdm/public.jsonl")
    ap.add_argument("--rounds", type=int, default=20)
    args = ap.parse_args()
    cases = [json.loads(line) for line in Path(args.golden).read_text().splitlines() if line.strip()]
    scorer = pdm.Scorer("v2")
    scenes = [pdm.Scene(c["scene"]) for c in cases]
    factors = 1.0 + (np.arange(16) - 8.0) / 40.0
    groups = []
    for c in cases:
        base = np.array(c["trajectory"]["poses"], dtype=np.float64)
        g = np.repeat(base[None], 16, axis=0)
        g[:, :, 0] *= factors[:, None]
        groups.append(g)
    for s, g in zip(scenes, groups):  # warm the per-scene baselines, as the Rust bench does
        scorer.score_group(s, g, horizon=None)
    per_round = []
    for _ in range(args.rounds):
        start = time.perf_counter()
        for s, g in zip(scenes, groups):
            scorer.score_group(s, g, horizon=None)
        per_round.append((time.perf_counter() - start) / len(scenes))
    med = statistics.median(per_round)
    print(f"python score_group, G=16: {med * 1e6:.1f} µs per scene (median of {args.rounds} rounds over "
          f"{len(scenes)} scenes; min {min(per_round) * 1e6:.1f} µs)")


if __name__ == "__main__":
    main()
