"""focusdrive.pdm against the upstream scorers' golden values, through Python exactly as through Rust.

The expected values were computed by the unmodified NAVSIM scorers (``../shared/golden/pdm/README.md``);
the tolerances are the Rust golden test's (``crates/pdm/tests/pdm/golden.rs``): discrete sub-scores exact,
EP and the aggregates within 1e-9, reference poses and simulated states within 1e-9.
"""

import json
import math

import numpy as np
import pytest

from conftest import PDM_FIXTURES, jsonl, shared_file
from focusdrive import pdm

V1 = ["nc", "dac", "ddc", "ttc", "comfort", "ep", "pdms"]
V2 = ["nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "ec", "epdms"]
CONTINUOUS = {"ep", "pdms", "epdms", "agent_raw_progress", "pdm_raw_progress"}


def single_cases(which):
    if which == "subset":
        return jsonl(PDM_FIXTURES / "public_subset.jsonl")
    return jsonl(shared_file("pdm", "public.jsonl"))


def pair_cases(which):
    if which == "subset":
        return jsonl(PDM_FIXTURES / "ec_subset.jsonl")
    return jsonl(shared_file("pdm", "ec_public.jsonl"))


def num(v):
    return math.nan if v is None else float(v)


def assert_value(what, got, want):
    want = num(want)  # the golden files hold JSON null where the package returns NaN
    tol = 1e-9 if what.split()[-1] in CONTINUOUS else 0.0
    if math.isnan(want):
        assert math.isnan(got), f"{what}: expected NaN, got {got}"
    else:
        assert abs(got - want) <= tol, f"{what}: got {got!r}, expected {want!r}"


SCORERS = {
    "v1": pdm.Scorer("v1"),
    "v2": pdm.Scorer("v2"),
    "v2_pre151": pdm.Scorer("v2", pre_151=True),
    "v2_unfiltered": pdm.Scorer("v2", human_filter=False),
}


# The golden cases hold 1–8 poses at 0.5 s, which upstream scores as
# `TrajectorySampling(num_poses=len(poses), interval_length=0.5)`: any length.
ANY = dict(horizon=None)


@pytest.mark.parametrize("which", ["subset", "golden"])
def test_single_frame_cases(which):
    cases = single_cases(which)
    for c in cases:
        scene = pdm.Scene(c["scene"])
        poses = np.array(c["trajectory"]["poses"], dtype=np.float64)
        exp = c["expected"]
        r1 = SCORERS["v1"].score(scene, poses, **ANY)
        for m in V1:
            assert_value(f"{c['id']} v1 {m}", r1[m], exp["v1"][m])
        r2 = SCORERS["v2"].score(scene, poses, details=True, **ANY)
        for m in V2:
            assert_value(f"{c['id']} v2 {m}", r2[m], exp["v2"][m])
        dbg = exp["debug"]["v2"]
        assert_value(f"{c['id']} agent_raw_progress", r2["agent_raw_progress"], dbg["agent_raw_progress"])
        assert_value(f"{c['id']} pdm_raw_progress", r2["pdm_raw_progress"], dbg["pdm_raw_progress"])
        assert sorted(r2["filter_changed"]) == sorted(dbg.get("filter_changed") or []), c["id"]
        if dbg.get("human") is not None:
            for m in ["nc", "dac", "ddc", "tlc", "ttc", "lk"]:
                assert r2["human"][m] == dbg["human"][m], f"{c['id']} human {m}"
        else:
            assert r2["human"] is None, c["id"]
        unfiltered = dbg["unfiltered"]
        pre = SCORERS["v2_pre151"].score(scene, poses, **ANY)
        assert_value(f"{c['id']} pre-151 epdms", pre["epdms"], unfiltered["epdms"])
        off = SCORERS["v2_unfiltered"].score(scene, poses, **ANY)
        for m in ["nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "epdms"]:
            assert_value(f"{c['id']} unfiltered {m}", off[m], unfiltered[m])
        if "states_v2" in c:
            np.testing.assert_allclose(r2["reference"], np.array(c["ref_v2"]), rtol=0, atol=1e-9)
            np.testing.assert_allclose(r2["states"], np.array(c["states_v2"]), rtol=0, atol=1e-9)
    assert len(cases) == (7 if which == "subset" else 120)


@pytest.mark.parametrize("which", ["subset", "golden"])
def test_groups_equal_single_scores_bit_for_bit(which):
    scorer = SCORERS["v2"]
    for c in single_cases(which)[:40]:
        scene = pdm.Scene(json.dumps(c["scene"]))
        base = np.array(c["trajectory"]["poses"], dtype=np.float64)
        group = np.stack([base * f for f in (1.0, 0.9, 1.1, 0.5)])
        scores = scorer.score_group(scene, group, **ANY)
        assert list(scores) == V2
        for g in range(len(group)):
            one = scorer.score(scene, group[g], **ANY)
            for m in V2:
                got, want = scores[m][g], one[m]
                assert (math.isnan(got) and math.isnan(want)) or got == want, f"{c['id']} proposal {g} {m}"
        for m in V2:  # proposal 0 is the golden trajectory
            assert_value(f"{c['id']} group {m}", scores[m][0], c["expected"]["v2"][m])


@pytest.mark.parametrize("which", ["subset", "golden"])
def test_extended_comfort_pairs_through_batches(which):
    scorer = SCORERS["v2"]
    for c in pair_cases(which):
        scenes = [pdm.Scene(c[k]["scene"]) for k in ("prev", "cur")]
        trajs = {c[k]["scene"]["token"]: np.array(c[k]["trajectory"]["poses"]) for k in ("prev", "cur")}
        batch = scorer.score_batch(scenes, trajs, **ANY)
        rows = batch.rows()
        for row, key in zip(rows, ["v2_prev", "v2_cur"]):
            assert row["valid"], (c["id"], row)
            for m in V2:
                assert_value(f"{c['id']} {key} {m}", row[m], c["expected"][key][m])
        assert_value(f"{c['id']} ec", rows[1]["ec"], c["expected"]["ec"])
        np.testing.assert_array_equal(batch.column("epdms"), [r["epdms"] for r in rows])


def test_batch_table_is_navsims_means():
    cases = single_cases("subset")
    scenes = [pdm.Scene(c["scene"]) for c in cases]
    trajs = [np.array(c["trajectory"]["poses"]) for c in cases]
    trajs[2] = None  # a missing trajectory is a failed row, left out of the means
    batch = pdm.Scorer("v1").score_batch(scenes, trajs, **ANY)
    s = batch.summary_dict()
    assert (s["rows"], s["failed"]) == (7, 1)
    assert list(batch.errors()) == [cases[2]["scene"]["token"]]
    kept = [c for i, c in enumerate(cases) if i != 2]
    for m in V1:
        want = sum(c["expected"]["v1"][m] for c in kept) / len(kept)
        assert abs(s["means"][m] - want) <= 1e-9, m
        assert s["counts"][m] == 6
    text = batch.table()
    assert text.splitlines()[0] == "PDMS (v1.1): 7 tokens, 6 scored, 1 failed"
    assert text.splitlines()[1].split() == ["metric", "mean", "n"]
    assert text.splitlines()[-1].split() == ["pdms", f"{s['means']['pdms']:.4f}", "6"]


def test_read_files_like_the_cli(tmp_path):
    cases = single_cases("subset")
    scenes_file = tmp_path / "s.jsonl"
    scenes_file.write_text("".join(json.dumps(c["scene"]) + "\n" for c in cases))
    traj_file = tmp_path / "t.jsonl"
    traj_file.write_text("".join(json.dumps(c["trajectory"]) + "\n" for c in cases))
    scenes = pdm.read_scenes(scenes_file)
    trajs = pdm.read_trajectories(traj_file)
    assert [s.token for s in scenes] == [c["scene"]["token"] for c in cases]
    rows = pdm.Scorer("v2").score_batch(scenes, trajs, **ANY).rows()
    for row, c in zip(rows, cases):
        assert_value(f"{c['id']} epdms", row["epdms"], c["expected"]["v2"]["epdms"])


# ------------------------------------------------------------------ bad input
@pytest.fixture(scope="module")
def scene_dict():
    return single_cases("subset")[0]["scene"]


@pytest.fixture(scope="module")
def scene(scene_dict):
    return pdm.Scene(scene_dict)


@pytest.mark.parametrize(
    "poses, error, message",
    [
        (np.zeros((8, 2)), ValueError, "poses: expected an array of shape (N, 3) of [x, y, heading] with N ≥ 1, got shape (8, 2)"),
        (np.zeros((0, 3)), ValueError, "got shape (0, 3)"),
        (np.zeros(3), ValueError, "got shape (3,)"),
        (np.array([[1.0, np.nan, 0.0]]), ValueError, "field `poses[0][1]`: expected a finite number, got NaN"),
        (np.array([[1.0, 0.0, np.inf]]), ValueError, "field `poses[0][2]`: expected a finite number, got inf"),
        (np.zeros((8, 3), dtype=np.complex128), TypeError, "got dtype complex128"),
        (np.array([["a", "b", "c"]]), TypeError, "got dtype <U1"),
        (np.zeros((8, 3), dtype=bool), TypeError, "got dtype bool"),
        ([[1, 0, 0], [2, 0]], TypeError, "poses: expected an array of real numbers"),
        ("abc", TypeError, "got dtype <U3"),
    ],
)
@pytest.mark.filterwarnings("ignore:Creating an ndarray from ragged")  # numpy 1.x, before it refuses them
def test_bad_poses_raise(scene, poses, error, message):
    with pytest.raises(error) as e:
        pdm.Scorer("v2").score(scene, poses)
    assert message in str(e.value)


def test_integer_and_float32_poses_are_converted(scene):
    scorer = pdm.Scorer("v2")
    def same(a, b):  # equal, NaN (ec: no previous frame) equal to NaN
        return a.keys() == b.keys() and all(
            a[k] == b[k] or (isinstance(a[k], float) and math.isnan(a[k]) and math.isnan(b[k])) for k in a)

    as_float = scorer.score(scene, np.array([[5.0 * k, 0.0, 0.0] for k in range(1, 9)]))
    assert same(scorer.score(scene, [[5 * k, 0, 0] for k in range(1, 9)]), as_float)
    assert same(scorer.score(scene, np.array([[5.0 * k, 0, 0] for k in range(1, 9)], dtype=np.float32)), as_float)


def test_bad_groups_raise(scene):
    scorer = pdm.Scorer("v2")
    with pytest.raises(ValueError, match=r"proposals: expected an array of shape \(G, N, 3\)"):
        scorer.score_group(scene, np.zeros((8, 3)))
    group = np.zeros((4, 8, 3))
    group[2, 5, 0] = np.nan
    with pytest.raises(ValueError, match=r"^proposal 2: field `poses\[5\]\[0\]`: expected a finite number, got NaN$"):
        scorer.score_group(scene, group)
    empty = scorer.score_group(scene, np.zeros((0, 8, 3)))
    assert all(v.shape == (0,) for v in empty.values())


def test_malformed_scenes_raise_with_the_field(scene_dict):
    bad = json.loads(json.dumps(scene_dict))
    bad["ego"]["vx"] = float("nan")
    with pytest.raises(ValueError, match=r'^scene\["ego"\]\["vx"\]: expected a finite number \(NaN and infinities are not allowed\)$'):
        pdm.Scene(bad)
    with pytest.raises(ValueError, match=r"^field `ego.vx`: expected value \(column \d+\).*NaN and Infinity are not allowed"):
        pdm.Scene(json.dumps(bad))  # a JSON line: the CLI's words, with the column of the user's own text
    bad = json.loads(json.dumps(scene_dict))
    bad["pdm_closed"] = bad["pdm_closed"][:40]
    with pytest.raises(ValueError, match=r'^scene\["pdm_closed"\]: expected 41 poses \(t0 \+ 0.0 … 4.0 s at 0.1 s\), got 40$'):
        pdm.Scene(bad)
    bad = json.loads(json.dumps(scene_dict))
    bad["frames"][3]["objects"] = [{"token": "a", "type": "truck", "x": 0, "y": 0, "heading": 0, "length": 1,
                                    "width": 1, "vx": 0, "vy": 0}]
    with pytest.raises(ValueError, match=r'^scene\["frames"\]\[3\]\["objects"\]\[0\]\["type"\]: unknown variant `truck`'):
        pdm.Scene(bad)
    bad = {k: v for k, v in scene_dict.items() if k != "centerline"}
    with pytest.raises(ValueError, match='^scene: missing key "centerline"$'):
        pdm.Scene(bad)
    bad = json.loads(json.dumps(scene_dict))
    bad["frames"][2]["objects"] = [{"token": "a", "type": "vehicle", "x": 0, "y": 0, "heading": 0, "length": 1,
                                    "vx": 0, "vy": 0}]
    with pytest.raises(ValueError, match=r'^scene\["frames"\]\[2\]\["objects"\]\[0\]: missing key "width"$'):
        pdm.Scene(bad)
    with pytest.raises(ValueError, match='^scene: missing key "token"$'):
        pdm.Scene({})
    with pytest.raises(ValueError, match=r"^field ``: trailing characters"):
        pdm.Scene(json.dumps(scene_dict) + " {}")
    with pytest.raises(TypeError, match=r"^Scene\(scene: dict\): not JSON-serialisable"):
        pdm.Scene({"token": object()})
    with pytest.raises(TypeError, match=r"^Scene\(scene: dict \| str\): expected a scene dict or one JSON line, got int$"):
        pdm.Scene(3)


def test_bad_options_and_versions_raise(scene_dict):
    with pytest.raises(ValueError, match=r"^Scorer\(version: str\): expected `v1` .* got `v3`"):
        pdm.Scorer("v3")
    with pytest.raises(ValueError, match="pre_151 applies to EPDMS"):
        pdm.Scorer("v1", pre_151=True)
    short = dict(scene_dict, frames=scene_dict["frames"][:41])
    with pytest.raises(ValueError, match=r"PDMS \(v1\) needs 51 observation frames, the scene has 41"):
        pdm.Scorer("v1").score(pdm.Scene(short), np.ones((8, 3)))
    with pytest.raises(ValueError, match="trajectories: 1 given for 2 scenes"):
        pdm.Scorer().score_batch([pdm.Scene(scene_dict)] * 2, [np.ones((8, 3))])
    with pytest.raises(ValueError, match="column: `pdms` is not a v2 column"):
        pdm.Scorer().score_batch([pdm.Scene(scene_dict)], [None]).column("pdms")


def test_file_errors_name_file_and_line(tmp_path, scene_dict):
    bad = tmp_path / "s.jsonl"
    ok = json.dumps(scene_dict)
    bad.write_text(ok + "\n" + ok.replace('"vx": ', '"vx": NaN, "_": ', 1) + "\n")
    with pytest.raises(ValueError, match=rf"^{bad} line 2: field `ego"):
        pdm.read_scenes(bad)
    bad.write_text(ok + "\n\n" + ok + "\n")
    with pytest.raises(ValueError, match=rf"^{bad} line 3: duplicate token `{scene_dict['token']}` \(first seen on line 1\)$"):
        pdm.read_scenes(bad)
    with pytest.raises(OSError, match="reading .*missing.jsonl"):
        pdm.read_scenes(tmp_path / "missing.jsonl")
