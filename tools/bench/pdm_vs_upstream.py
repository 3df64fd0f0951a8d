"""Our PDM scorer against the upstream NAVSIM scorer on the same golden cases, interleaved in rounds.

Each round runs, one after the other, on one core each:
  ours:     RAYON_NUM_THREADS=1 cargo bench -p focusdrive-pdm --bench score -- pdm_v2/(cold_scene|proposal)_single_core
            (criterion; the bench's time per pass over the golden cases divided by their count)
  upstream: $PYTHON ../shared/navsim-upstream/harness.py ../shared/golden/pdm/public.jsonl --bench --rounds R --cpu -1
            (navsim.evaluate.pdm_score per case, its MetricCache and Trajectory built beforehand and not timed;
            the mean over cases of each case's median over R passes)
and prints the load average before each side, both sides' times per case and their ratio.

"One case from scratch" is, on our side, validating and preparing the scene, simulating and scoring PDM-Closed,
the logged human and the proposal (`cold_scene_single_core`); upstream's `pdm_score` does the same per call (it
simulates PDM-Closed and the proposal as a batch of two, the human alone) on prebuilt objects. "One more proposal"
is, on our side, a proposal on a scene whose PDM-Closed and human are cached (`proposal_single_core`); upstream has
no such cache, so its cost of one more proposal is one more `pdm_score` call, the same reference time.

Run from the repository root, with PYTHON naming a Python that has the upstream harness's packages
(../shared/navsim-upstream/README.md, setup.sh):
    PYTHON=... nice -n 0 python3 tools/bench/pdm_vs_upstream.py [--rounds 2] [--upstream-passes 3]
"""

import argparse
import json
import os
import re
import subprocess
import sys
from pathlib import Path

GOLDEN = Path("../shared/golden/pdm/public.jsonl")
HARNESS = Path("../shared/navsim-upstream/harness.py")
UNITS = {"ns": 1e-9, "µs": 1e-6, "us": 1e-6, "ms": 1e-3, "s": 1.0}


def load():
    return "load {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def ours(n_cases):
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    out = subprocess.run(
        ["cargo", "bench", "-q", "-p", "focusdrive-pdm", "--bench", "score", "--",
         "pdm_v2/(cold_scene|proposal)_single_core"],
        env=env, check=True, capture_output=True, text=True).stdout
    times = {}
    name = None
    for line in out.splitlines():
        m = re.match(r"^pdm_v2/(\S+)", line.strip())
        if m:
            name = m.group(1)
        t = re.search(r"time:\s+\[(\S+) (\S+) (\S+) (\S+) (\S+) (\S+)\]", line)
        if t and name:
            times[name] = float(t.group(3)) * UNITS[t.group(4)] / n_cases
            name = None
    missing = {"cold_scene_single_core", "proposal_single_core"} - times.keys()
    if missing:
        sys.exit(f"cargo bench printed no time for {sorted(missing)}:\n{out}")
    return times


def upstream(python, passes):
    out = subprocess.run(
        [python, str(HARNESS), str(GOLDEN), "--bench", "--rounds", str(passes), "--cpu", "-1"],
        check=True, capture_output=True, text=True).stdout
    line = next((l for l in out.splitlines() if l.startswith("BENCH ")), None)
    if line is None:
        sys.exit(f"the harness printed no BENCH line:\n{out}")
    res = json.loads(line[len("BENCH "):])
    return res["pdm_score_per_case_median_over_rounds"]["mean_ms"] * 1e-3


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--upstream-passes", type=int, default=3, help="harness --rounds: passes over the cases")
    args = ap.parse_args()
    python = os.environ.get("PYTHON")
    if not python:
        sys.exit("set PYTHON to a Python with the upstream harness's packages (../shared/navsim-upstream/README.md)")
    for p in (GOLDEN, HARNESS):
        if not p.exists():
            sys.exit(f"{p} not found (run from the repository root, with the shared folder beside it)")
    n_cases = sum(1 for l in GOLDEN.read_text().splitlines() if l.strip())
    subprocess.run(["cargo", "bench", "-q", "-p", "focusdrive-pdm", "--bench", "score", "--no-run"], check=True)
    for r in range(1, args.rounds + 1):
        l_ours = load()
        o = ours(n_cases)
        l_up = load()
        u = upstream(python, args.upstream_passes)
        cold, prop = o["cold_scene_single_core"], o["proposal_single_core"]
        print(f"round {r}: ours ({l_ours}) from scratch {cold * 1e6:.1f} µs, one more proposal {prop * 1e6:.1f} µs; "
              f"upstream ({l_up}) pdm_score {u * 1e3:.2f} ms; ratio from scratch {u / cold:.0f}x, "
              f"one more proposal {u / prop:.0f}x", flush=True)


if __name__ == "__main__":
    main()
