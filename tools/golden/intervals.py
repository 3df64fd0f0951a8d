"""Golden fixtures for focusdrive-experiment's intervals: SciPy's Student-t interval and
NumPy's percentile bootstrap with the legacy MT19937 stream.

Run: python3 -m venv .venv && .venv/bin/pip install numpy scipy
     .venv/bin/python tools/golden/intervals.py
Writes crates/experiment/tests/fixtures/intervals.json:
- `t_quantiles`: scipy.stats.t.ppf(0.975, df) for df = 1 … 40, cross-checked against
  scipy.stats.t.interval (a second path);
- `mean_intervals`: value lists with scipy.stats.t.interval(0.95, n − 1, mean, sem);
- `bootstraps`: per-seed lists of (a, b) score pairs with the stratified paired bootstrap of
  `a − b` (np.random.seed(seed); per replicate, per seed in order, np.random.randint(0, n_s,
  size=n_s); np.percentile(means, [2.5, 97.5])), cross-checked against the same draws taken
  one integer at a time (a second path through NumPy's stream).
"""
import json
import pathlib

import numpy as np
import scipy
from scipy import stats

OUT = pathlib.Path(__file__).resolve().parents[2] / "crates/experiment/tests/fixtures"


def t_quantiles():
    rows = []
    for df in range(1, 41):
        q = float(stats.t.ppf(0.975, df))
        lo, hi = stats.t.interval(0.95, df, loc=0.0, scale=1.0)
        assert abs(hi - q) < 1e-12 and abs(lo + q) < 1e-12
        rows.append({"df": df, "q": q})
    return rows


def mean_interval(values):
    v = np.asarray(values, dtype=np.float64)
    n = len(v)
    mean = float(v.mean())
    sem = float(v.std(ddof=1) / np.sqrt(n))
    lo, hi = stats.t.interval(0.95, n - 1, loc=mean, scale=sem)
    return {"values": values, "mean": mean, "lo": float(lo), "hi": float(hi)}


def bootstrap(pairs, replicates, seed):
    diffs = [np.array([a - b for a, b in p], dtype=np.float64) for p in pairs]
    n = sum(len(d) for d in diffs)
    np.random.seed(seed)
    means = []
    for _ in range(replicates):
        s = 0.0
        for d in diffs:
            idx = np.random.randint(0, len(d), size=len(d))
            for i in idx:
                s += d[i]
        means.append(s / n)
    # The second path: the same stream drawn one integer at a time.
    np.random.seed(seed)
    again = []
    for _ in range(replicates):
        s = 0.0
        for d in diffs:
            for _ in range(len(d)):
                s += d[np.random.randint(0, len(d))]
        again.append(s / n)
    assert means == again
    lo, hi = np.percentile(np.array(means), [2.5, 97.5])
    mean = float(sum(float(x) for d in diffs for x in d) / n)
    return {"pairs": pairs, "replicates": replicates, "seed": seed, "mean": mean,
            "lo": float(lo), "hi": float(hi)}


def main():
    rng = np.random.default_rng(7)
    cases = []
    for sizes in ([40], [40, 40, 40], [5, 17], [200, 200, 200]):
        pairs = []
        for n in sizes:
            a = np.round(rng.uniform(0, 1, n), 6)
            b = np.round(np.clip(a - rng.normal(0.02, 0.1, n), 0, 1), 6)
            pairs.append([[float(x), float(y)] for x, y in zip(a, b)])
        cases.append(bootstrap(pairs, 1000, int(rng.integers(0, 2**31))))
    doc = {
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "t_quantiles": t_quantiles(),
        "mean_intervals": [mean_interval(v) for v in (
            [0.72, 0.68],
            [0.723, 0.661, 0.702],
            [0.1, 0.2, 0.4, 0.8, 1.6],
            [0.5] * 3 + [0.51],
        )],
        "bootstraps": cases,
    }
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "intervals.json").write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
