"""focusdrive.metrics against the reference's golden values (LLada ``utils/sal_metrics.py``), through Python
exactly as through Rust: the tolerances of ``crates/metrics/tests/metrics/golden.rs`` (KLdiv, CC, SIM 1e-5, NSS 1e-4,
AUC-J 1e-9, a seeded AUC-B run 1e-12).
"""

import json
import math
import shutil

import numpy as np
import pytest

from conftest import GAZE_FIXTURES, SHARED
from focusdrive import metrics

TOL = {"kld": 1e-5, "cc": 1e-5, "sim": 1e-5, "nss": 1e-4, "auc_j": 1e-9}


def golden_dir(which):
    if which == "subset":
        return GAZE_FIXTURES
    d = SHARED / "golden" / "gaze"
    if not (d / "cases.json").is_file():
        pytest.skip(f"skipping: {d} is absent (no ../shared in this checkout); the committed subset still runs")
    return d


def cases(d):
    return json.loads((d / "cases.json").read_text())["cases"]


def expected_for(case, suffix):
    exp = dict(case[f"expected{suffix}"])
    exp.update(case.get(f"port_expected{suffix}") or {})
    return exp


def close(what, got, want, tol):
    want = math.nan if want is None else want
    if math.isnan(want):
        assert math.isnan(got), f"{what}: expected NaN, got {got}"
    else:
        assert abs(got - want) <= tol, f"{what}: got {got}, expected {want}"


def variants(d):
    for case in cases(d):
        yield case, "pred", ""
        if case.get("pred_16bit"):
            yield case, "pred_16bit", "_16bit"


@pytest.mark.parametrize("which", ["subset", "golden"])
def test_every_metric_matches_the_reference(which):
    d = golden_dir(which)
    n = 0
    for case, field, suffix in variants(d):
        gt = metrics.read_map(d / case["gt"], size=None)
        pred = metrics.read_map(d / case[field], size=None)
        assert gt.dtype == np.float32 and gt.shape == (256, 256)
        exp = expected_for(case, suffix)
        seed = case[f"expected{suffix}"]["auc_b_seeds"][0]
        s = metrics.evaluate(pred, gt, seed=seed)
        what = f"case {case['id']}{suffix}"
        for m, tol in TOL.items():
            close(f"{what} {m}", s[m], exp[m], tol)
            close(f"{what} {m} alone", getattr(metrics, m)(pred, gt), exp[m], tol)
        first = exp["auc_b"] if case.get(f"port_expected{suffix}") else exp["auc_b_first_run"]
        close(f"{what} auc_b", s["auc_b"], first, 1e-12)
        close(f"{what} auc_b alone", metrics.auc_b(pred, gt, seed=seed), first, 1e-12)
        n += 1
    assert n == (19 if which == "subset" else 53)


@pytest.mark.parametrize("which", ["subset", "golden"])
def test_seeded_auc_borji_runs_are_the_reference_runs(which):
    d = golden_dir(which)
    for case in cases(d):
        if case["degenerate"]:
            continue
        gt = metrics.read_map(d / case["gt"], size=None)
        pred = metrics.read_map(d / case["pred"], size=None)
        exp = case["expected"]
        for seed, run in list(zip(exp["auc_b_seeds"], exp["auc_b_runs"]))[:5]:
            close(f"case {case['id']} seed {seed}", metrics.auc_b(pred, gt, seed=seed), run, 1e-12)


@pytest.mark.parametrize("which", ["subset", "golden"])
def test_mit_variant(which):
    d = golden_dir(which)
    n = 0
    for case in cases(d):
        mit = case["mit"]
        if mit is None:
            continue
        gt = metrics.read_map(d / case["gt"], size=None)
        pred = metrics.read_map(d / case["pred"], size=None)
        close(f"case {case['id']} mit sim", metrics.sim(pred, gt, variant="mit"), mit["sim"], 1e-5)
        # The MIT AUC-Borji draws its own random splits: within 6 sd of the MIT port's value.
        sd = mit["auc_borji_std100"]
        tol = 0.0 if sd is None else 6 * sd + (0.005 if case["nfix_auc"] < 20 else 1e-4)
        close(f"case {case['id']} mit auc_b", metrics.auc_b(pred, gt, seed=7, variant="mit"), mit["auc_borji"], tol)
        n += 1
    assert n > 0


def test_many_pairs_use_seed_plus_index():
    d = golden_dir("subset")
    pairs = [(metrics.read_map(d / c["gt"], size=None), metrics.read_map(d / c["pred"], size=None))
             for c in cases(d)[:6]]
    many = metrics.evaluate_many([p for _, p in pairs], [g for g, _ in pairs], seed=40)
    for i, (gt, pred) in enumerate(pairs):
        one = metrics.evaluate(pred, gt, seed=40 + i)
        for m, v in one.items():
            assert (math.isnan(v) and math.isnan(many[m][i])) or many[m][i] == v, (i, m)


def test_dataset_means_aggregate_as_the_reference():
    d = golden_dir("golden")
    scores = []
    for case in cases(d):
        gt = metrics.read_map(d / case["gt"], size=None)
        pred = metrics.read_map(d / case["pred"], size=None)
        s = metrics.evaluate(pred, gt, seed=1)
        exp = expected_for(case, "")
        # The golden means use the per-pair AUC-B expectation: swap it in to check the aggregation.
        s["auc_b"] = case["expected"]["auc_b_expected"] if exp["auc_b"] is not None else math.nan
        scores.append(s)
    got = metrics.dataset_means(scores)
    want = json.loads((d / "cases.json").read_text())["dataset_means"]["port_all_pairs"]["metrics"]
    for m in ["kld", "cc", "sim", "nss", "auc_j", "auc_b"]:
        assert 40 - got["skipped"][m] == want[m]["count"], m
        close(f"mean {m}", got[m], want[m]["mean"], 1e-4 if m == "nss" else 1e-5)
    assert got["count"] == 40


def test_folder_evaluation_with_groups(tmp_path):
    d = golden_dir("subset")
    chosen = cases(d)[:8]
    for i, c in enumerate(chosen):
        sub = "DADA/01" if i < 3 else "BDDA/07"
        (tmp_path / "gt" / sub).mkdir(parents=True, exist_ok=True)
        (tmp_path / "pred" / sub).mkdir(parents=True, exist_ok=True)
        shutil.copy(d / c["gt"], tmp_path / "gt" / sub / f"{c['id']}.png")
        shutil.copy(d / c["pred"], tmp_path / "pred" / sub / f"{c['id']}.png")
    report = metrics.evaluate_dirs(tmp_path / "pred", tmp_path / "gt",
                                   groups={"DADA/": "Accident", "*": "Normal"}, seed=7)
    assert list(report["groups"]) == ["Accident", "Normal", "All"]
    assert [report["groups"][g]["count"] for g in ("Accident", "Normal", "All")] == [3, 5, 8]
    keys = [p["key"] for p in report["pairs"]]
    assert keys == sorted(keys) and len(keys) == 8
    # Pair i (in key order) draws AUC-B from seed + i; the means are the reference's.
    per_pair = []
    for i, p in enumerate(report["pairs"]):
        pred = metrics.read_map(tmp_path / "pred" / f"{p['key']}.png")
        gt = metrics.read_map(tmp_path / "gt" / f"{p['key']}.png")
        one = metrics.evaluate(pred, gt, seed=7 + i)
        for m, v in one.items():
            assert (math.isnan(v) and math.isnan(p[m])) or p[m] == v, (p["key"], m)
        per_pair.append(one)
    assert metrics.dataset_means(per_pair) == report["groups"]["All"]
    (tmp_path / "pred" / "BDDA/07" / "extra.png").write_bytes((d / chosen[0]["pred"]).read_bytes())
    with pytest.raises(ValueError, match=r"maps without a counterpart \(pass --allow-missing to skip them\):\n1 prediction"):
        metrics.evaluate_dirs(tmp_path / "pred", tmp_path / "gt")
    skipped = metrics.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", allow_missing=True)
    assert skipped["missing"] == {"pred_only": 1, "gt_only": 0, "unreadable": 0}
    assert list(skipped["groups"]) == ["All"]
    with pytest.raises(ValueError, match="5 map\\(s\\) match no prefix of the groups file"):
        metrics.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", groups={"DADA/": "Accident"}, allow_missing=True)
    groups_file = tmp_path / "groups.txt"
    groups_file.write_text("DADA/ Accident\n* Normal\n")
    from_file = metrics.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", groups=groups_file, seed=7, allow_missing=True)
    assert list(from_file["groups"]) == ["Accident", "Normal", "All"]


@pytest.mark.parametrize(
    "pred, gt, error, message",
    [
        (np.zeros((4, 4)), np.zeros((4, 5)), ValueError, "prediction is 4×4 but ground truth is 5×4"),
        (np.zeros((2, 4, 4)), np.zeros((4, 4)), ValueError, "pred: expected a 2-D map of shape (H, W), got shape (2, 4, 4)"),
        (np.full((4, 4), np.nan), np.zeros((4, 4)), ValueError, "pred: value at (0, 0) is NaN; maps must be finite"),
        (np.zeros((4, 4)), np.full((4, 4), 1e40), ValueError, "gt: value at (0, 0) is inf"),
        (np.zeros((4, 4), dtype=complex), np.zeros((4, 4)), TypeError, "pred: expected an array of real numbers (float or int), got dtype complex128"),
        (np.zeros((4, 4)), [["x"]], TypeError, "gt: expected an array of real numbers (float or int), got dtype <U1"),
        (np.zeros((0, 4)), np.zeros((0, 4)), ValueError, "got shape (0, 4)"),
    ],
)
@pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")  # 1e40 → float32
def test_bad_maps_raise(pred, gt, error, message):
    with pytest.raises(error) as e:
        metrics.evaluate(pred, gt)
    assert message in str(e.value)


def test_bad_options_raise(tmp_path):
    m = np.eye(8)
    with pytest.raises(ValueError, match="variant: expected `benchmark`"):
        metrics.evaluate(m, m, variant="paper")
    with pytest.raises(ValueError, match=r"splits: int: expected an integer in \[1, 1000000\], got 0"):
        metrics.auc_b(m, m, splits=0)
    with pytest.raises(ValueError, match=r"seed: int: expected an integer in \[0, 4294967295\], got -1"):
        metrics.auc_b(m, m, seed=-1)
    with pytest.raises(OSError, match="cannot open"):
        metrics.read_map(tmp_path / "missing.png")
    (tmp_path / "bad.png").write_bytes(b"not a png")
    with pytest.raises(ValueError, match="cannot decode image"):
        metrics.read_map(tmp_path / "bad.png")
