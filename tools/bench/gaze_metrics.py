"""NumPy port of the W3DA benchmark metric logic (LLada utils/sal_metrics.py), timed.

Run: pip install numpy pillow && python tools/bench/gaze_metrics.py [GOLDEN_DIR]
(GOLDEN_DIR defaults to ../shared/golden/gaze.) It scores the golden pairs with the
same logic as the reference — min-max in float32, thresholds looped in Python as the
reference loops them, AUC-B with np.random.randint — checks the values against
cases.json, and prints the mean time of one pair through all six metrics on one core
(run with OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1). Compare with
`cargo bench -p focusdrive-metrics`.
"""
import json
import os
import pathlib
import sys
import time

import numpy as np
from PIL import Image

T = np.float32(0.7 - 1e-6)


def mm(x):
    return (x - x.min()) / (x.max() - x.min())


def kld(p, g):
    p = p / (1e-7 + p.sum())
    q = g / (1e-7 + g.sum())
    return float((q * np.log(1e-7 + q / (1e-7 + p))).sum())


def cc(p, g):
    a, b = p.ravel().astype(np.float64), g.ravel().astype(np.float64)
    a, b = a - a.mean(), b - b.mean()
    r = (a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum())
    return 0.0 if np.isnan(r) else float(r)


def sim(p, g):
    p = mm(p)
    p = p / p.sum()
    g = g / g.sum()
    return float(np.minimum(p, g).sum())


def nss(p, g):
    z = (p - p.mean()) / p.std()
    f = g >= T
    return float(z[f].mean()) if f.any() else float("nan")


def auc_j(p, g):
    s = mm(p)
    f = mm(g) >= T
    sth = s[f]
    nfix, n = sth.size, s.size
    tp, fp = [0.0], [0.0]
    for t in np.unique(sth):
        above_fix = (sth >= t).sum()
        tp.append(round(above_fix / nfix, 4))
        fp.append(round(((s >= t).sum() - above_fix) / (n - nfix), 4))
    tp.append(1.0)
    fp.append(1.0)
    tp, fp = np.round(np.array(tp), 4), np.round(np.array(fp), 4)
    order = np.argsort(tp, kind="stable")
    return float(np.trapz(tp[order], fp[order]))


def auc_b(p, g, splits=100):
    s = mm(p)
    f = mm(g) >= T
    sth = s[f]
    nfix = sth.size
    h = s.shape[0]
    aucs = np.zeros(splits)
    for i in range(splits):
        k = np.random.randint(0, s.size, nfix)
        randfix = s[k % h - 1, k // h]
        tp, fp = [0.0], [0.0]
        for t in np.arange(0.1, 1.0, 0.1).astype(np.float32):
            tp.append((sth >= t).sum() / nfix)
            fp.append((randfix > t).sum() / nfix)
        tp.append(1.0)
        fp.append(1.0)
        tp, fp = np.round(np.array(tp), 4), np.round(np.array(fp), 4)
        order = np.argsort(tp, kind="stable")
        aucs[i] = np.trapz(tp[order], fp[order])
    return float(np.mean(aucs))


def load(path):
    a = np.asarray(Image.open(path))
    return (a.astype(np.float32) / np.float32(65535 if a.dtype == np.uint16 else 255))


def main():
    golden = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "../shared/golden/gaze")
    cases = json.loads((golden / "cases.json").read_text())["cases"]
    cases = [c for c in cases if c["degenerate"] is None]
    pairs = [(c, load(golden / c["pred"]), load(golden / c["gt"])) for c in cases]
    trapz = getattr(np, "trapz", None) or np.trapezoid
    np.trapz = trapz
    for c, p, g in pairs:  # correctness first
        e = c["expected"]
        np.random.seed(e["auc_b_seeds"][0])
        got = dict(kld=kld(p, g), cc=cc(p, g), sim=sim(p, g), auc_j=auc_j(p, g), auc_b=auc_b(p, g))
        for m, tol in (("kld", 1e-5), ("cc", 1e-5), ("sim", 1e-5), ("auc_j", 1e-9), ("auc_b", 1e-12)):
            want = e["auc_b_first_run"] if m == "auc_b" else e[m]
            assert abs(got[m] - want) <= tol, (c["id"], m, got[m], want)
    reps = 3
    start = time.perf_counter()
    for _ in range(reps):
        for _, p, g in pairs:
            kld(p, g), cc(p, g), sim(p, g), nss(p, g), auc_j(p, g), auc_b(p, g)
    per_pair = (time.perf_counter() - start) / (reps * len(pairs))
    print(f"numpy {np.__version__}, threads={os.environ.get('OMP_NUM_THREADS', 'default')}: "
          f"{len(pairs)} golden pairs, {per_pair * 1e3:.2f} ms per pair (all six metrics)")


if __name__ == "__main__":
    main()
