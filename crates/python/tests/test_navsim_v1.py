"""The NAVSIM converter on the real upstream NAVSIM v1.1 objects (PDMS).

A v1.1 ``MetricCache`` has no log name, no human, no history and no per-frame tracks: the scene comes back
with the log name of the cache path, 51 frames of occupancy-map boxes (centre, heading and size from the
polygon corners; the first sighting's exact box where the polygon is it) and first-sighting velocities —
which is all the v1.1 scorer reads. Upstream ``pdm_score`` (v1.1) on the exported scene must give upstream's
scores of the original (as the golden file records them), and so must ours. Runs in the harness environment
(its own pytest process: NAVSIM v1.1 and main cannot share one).
"""

import copy

import numpy as np
import pytest

import navsim_upstream as nu
from conftest import jsonl, shared_file
from focusdrive import navsim, pdm

VERSION = "v1"
BOX = ("x", "y", "heading", "length", "width")
V1 = ["nc", "dac", "ddc", "ttc", "comfort", "ep", "pdms"]


@pytest.fixture(scope="module")
def up():
    return nu.upstream(VERSION)


def split_boxes(scene):
    """The scene without the box fields (compared exactly) and the box values (compared to 1e-9)."""
    boxes = []
    for f in scene["frames"]:
        for o in f["objects"]:
            boxes.append([o.pop(k) for k in BOX])
    return scene, np.array(boxes).reshape(-1, 5)


def test_golden_scenes_round_trip_through_real_v11_metric_caches(up, tmp_path):
    scorer = pdm.Scorer(VERSION)
    worst = 0.0
    cases = jsonl(shared_file("pdm", "public.jsonl"))
    for c in cases:
        scene, token = c["scene"], c["scene"]["token"]
        mc = up.metric_cache(scene)
        mc.file_path = tmp_path / "a_log" / "unknown" / token / "metric_cache.pkl"
        mc.dump()
        loaded = navsim.read_metric_cache(mc.file_path)
        with pytest.raises(navsim.ConversionError, match="no log_name"):
            navsim.scene_from_metric_cache(loaded, token)
        exported = navsim.scene_from_metric_cache(loaded, token, log_name=navsim.log_name_of_cache_path(mc.file_path))
        assert exported["log_name"] == "a_log"
        pdm.Scene(exported)  # the Rust reader accepts it
        got, got_boxes = split_boxes(copy.deepcopy(exported))
        want, want_boxes = split_boxes(nu.normalised(up, scene, VERSION, log_name="a_log"))
        assert got == want, c["id"]
        if len(want_boxes):
            worst = max(worst, float(np.max(np.abs(got_boxes - want_boxes))))
        # Upstream's v1.1 pdm_score and ours on the exported scene give upstream's scores of the original
        # (recorded in the golden file): discrete scores equal, EP and PDMS within 1e-9.
        poses = c["trajectory"]["poses"]
        upstream_values = up.v1_values(up.pdm_score(up.metric_cache(exported), up.trajectory(poses)))
        ours = scorer.score(pdm.Scene(exported), np.array(poses), horizon=None)  # 1–8 poses at 0.5 s, as the harness
        for m in V1:
            want_m = c["expected"]["v1"][m]
            for who, got_m in (("upstream", upstream_values[m]), ("ours", ours[m])):
                tol = 1e-9 if m in ("ep", "pdms") else 0.0
                assert abs(got_m - want_m) <= tol, (c["id"], who, m, got_m, want_m)
    assert worst <= 1e-9, worst
    assert len(cases) == 120
