"""The NAVSIM converter and exporter on the real upstream NAVSIM v2 (main) objects.

Golden scenes -> the harness's upstream ``MetricCache`` -> ``MetricCache.dump`` (the lzma pickle a metric-cache
run writes) -> `focusdrive.navsim` -> our scene JSON, equal to the original after the inherent normalisation
(``navsim_upstream.normalised``), velocities included; upstream ``pdm_score`` and ours on the exported scenes
giving upstream's scores of the originals; and ``main()`` end to end with NAVSIM's real ``SceneLoader`` over OpenScene-format log
pickles and CAM_F0 JPEGs written here. Runs in the harness environment (its own pytest process).
"""

import lzma
import math
import pickle
from pathlib import Path

import numpy as np
import pytest

import navsim_upstream as nu
from conftest import PDM_FIXTURES, jsonl, shared_file
from focusdrive import _focusdrive, navsim, pdm

VERSION = "v2"
V2 = ["nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "ec", "epdms"]


@pytest.fixture(scope="module")
def up():
    return nu.upstream(VERSION)


def golden_units():
    """(id, [(token, scene, poses)], {token: expected v2 values}): every single-frame case and every EC pair;
    the expected values are upstream's scores of the original scenes, as recorded in the golden files."""
    out = [(c["id"], [(c["scene"]["token"], c["scene"], c["trajectory"]["poses"])],
            {c["scene"]["token"]: c["expected"]["v2"]})
           for c in jsonl(shared_file("pdm", "public.jsonl"))]
    for c in jsonl(shared_file("pdm", "ec_public.jsonl")):
        units = [(c[k]["scene"]["token"], c[k]["scene"], c[k]["trajectory"]["poses"]) for k in ("prev", "cur")]
        out.append((c["id"], units, {units[0][0]: c["expected"]["v2_prev"], units[1][0]: c["expected"]["v2_cur"]}))
    return out


def deviation(what, got, want):
    """|got − want| of one score (missing — None in the golden, NaN from the package — on both
    sides or neither); discrete scores must be equal."""
    def missing(v):
        return v is None or (isinstance(v, float) and math.isnan(v))

    if missing(want) or missing(got):
        assert missing(want) and missing(got), f"{what}: {got} vs {want}"
        return 0.0
    d = abs(got - want)
    assert d == 0.0 or what.split()[-1] in ("ep", "epdms"), f"{what}: {got} vs {want}"
    return d


def dump(up, scene, root: Path) -> Path:
    mc = up.metric_cache(scene)
    mc.file_path = root / scene["log_name"] / "unknown" / scene["token"] / "metric_cache.pkl"
    mc.dump()
    return mc.file_path


def first_difference(a, b, path=""):
    if type(a) != type(b) and not (isinstance(a, (int, float)) and isinstance(b, (int, float))):
        return f"{path}: {a!r} vs {b!r}"
    if isinstance(a, dict):
        if sorted(a) != sorted(b):
            return f"{path}: keys {sorted(a)} vs {sorted(b)}"
        return next((d for k in a if (d := first_difference(a[k], b[k], f"{path}.{k}"))), None)
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{path}: {len(a)} items vs {len(b)}"
        return next((d for i, (x, y) in enumerate(zip(a, b)) if (d := first_difference(x, y, f"{path}[{i}]"))), None)
    return None if a == b else f"{path}: {a!r} vs {b!r}"


def test_golden_scenes_round_trip_through_real_metric_caches(up, tmp_path):
    """Every golden scene through a real cache and back; then upstream ``pdm_score`` (one-stage, EC pairs
    aggregated as NAVSIM does) and our scorer on the exported scenes give upstream's scores of the originals."""
    scorer = pdm.Scorer(VERSION)
    worst_upstream = worst_ours = 0.0
    n_scenes = n_units = 0
    for case_id, units, expected in golden_units():
        exported_units = []
        for token, scene, poses in units:
            path = dump(up, scene, tmp_path)
            exported = navsim.scene_from_metric_cache(navsim.read_metric_cache(path), token)
            diff = first_difference(exported, nu.normalised(up, scene, VERSION))
            assert diff is None, f"{case_id} {token}: {diff}"
            exported_units.append((token, exported, poses))
            n_scenes += 1
        upstream_values, _ = up.score_units(exported_units)
        ours = scorer.score_batch([pdm.Scene(e) for _, e, _ in exported_units],
                                  {t: np.array(p) for t, _, p in exported_units}, horizon=None).rows()
        for row in ours:
            for m in V2:
                want = expected[row["token"]][m]
                worst_upstream = max(worst_upstream, deviation(
                    f"{case_id} {row['token']} upstream {m}", upstream_values[row["token"]][m], want))
                worst_ours = max(worst_ours, deviation(f"{case_id} {row['token']} ours {m}", row[m], want))
        n_units += 1
    print(f"max |Δ| of EP/EPDMS on exported scenes: upstream {worst_upstream:.1e}, ours {worst_ours:.1e}")
    assert worst_upstream <= 1e-9 and worst_ours <= 1e-9
    assert (n_units, n_scenes) == (150, 180)


# ------------------------------------------------------------------ OpenScene logs for the real SceneLoader
CAMERAS = ["CAM_F0", "CAM_L0", "CAM_L1", "CAM_L2", "CAM_R0", "CAM_R1", "CAM_R2", "CAM_B0"]
MAP = "us-nv-las-vegas-strip"


def quaternion(heading):
    return [math.cos(heading / 2), 0.0, 0.0, math.sin(heading / 2)]  # (w, x, y, z), yaw about z


def global_pose(ego, p):
    c, s = math.cos(ego["heading"]), math.sin(ego["heading"])
    return [ego["x"] + c * p[0] - s * p[1], ego["y"] + s * p[0] + c * p[1], ego["heading"] + p[2]]


def log_frames(scene, blobs: Path):
    """14 OpenScene frames (4 history, 10 future, 0.5 s apart) whose frame 3 is the scene's t0: poses from
    the scene's history, ego and logged human (held after 4 s); a CAM_F0 JPEG for frame 3."""
    from PIL import Image

    ego, t0, token, log = scene["ego"], scene["timestamp_us"], scene["token"], scene["log_name"]
    past = [[h["x"], h["y"], h["heading"]] for h in scene["history"][-3:]]
    future = [global_pose(ego, p) for p in scene["human"]]
    poses = past + [[ego["x"], ego["y"], ego["heading"]]] + future + [future[-1]] * 2
    frames = []
    for i, (x, y, h) in enumerate(poses):
        ftoken = token if i == 3 else f"{token}-{i:02d}"
        cam_path = f"{log}/CAM_F0/{ftoken}.jpg"
        if i == 3:
            (blobs / cam_path).parent.mkdir(parents=True, exist_ok=True)
            rgb = np.zeros((36, 64, 3), dtype=np.uint8)
            rgb[..., 0] = len(frames) * 10 + hash(token) % 100
            Image.fromarray(rgb).save(blobs / cam_path, quality=90)
        cams = {name: {"data_path": f"{log}/{name}/{ftoken}.jpg", "sensor2lidar_rotation": np.eye(3),
                       "sensor2lidar_translation": np.zeros(3), "distortion": np.zeros(5),
                       "cam_intrinsic": np.array([[40.0, 0, 32.0], [0, 40.0, 18.0], [0, 0, 1]])} for name in CAMERAS}
        frames.append({
            "token": ftoken, "timestamp": t0 + (i - 3) * 500_000, "log_name": log, "scene_token": f"{log}-scene",
            "map_location": MAP, "roadblock_ids": ["rb_0"], "traffic_lights": [],
            "ego2global_translation": [x, y, 0.0], "ego2global_rotation": quaternion(h),
            "ego_dynamic_state": [ego["vx"], ego["vy"], ego["ax"], ego["ay"]],
            "driving_command": np.array([0, 1, 0, 0]), "cams": cams, "lidar_path": f"{log}/lidar/{ftoken}.pcd",
            "anns": {"gt_boxes": np.zeros((0, 7)), "gt_names": [], "gt_velocity_3d": np.zeros((0, 3)),
                     "instance_tokens": [], "track_tokens": []},
        })
    return frames


@pytest.fixture
def openscene(up, tmp_path, monkeypatch):
    """Logs, sensor blobs and a metric cache for the subset's scenes that carry a human (original scenes),
    plus one token in the logs without a cache entry and one whose cache file is corrupt."""
    nu.no_map_api(monkeypatch)
    cases = [c for c in jsonl(PDM_FIXTURES / "public_subset.jsonl")
             if c["scene"]["human"] is not None and len(c["scene"]["history"]) >= 3]
    assert len(cases) >= 4, "the subset must hold 4 scenes with a human and 1.5 s of history"
    logs, blobs, cache = tmp_path / "logs", tmp_path / "blobs", tmp_path / "cache"
    logs.mkdir()
    scenes, cache_paths = [], []
    for i, c in enumerate(cases):
        s = dict(c["scene"], scene_type="original")
        with open(logs / f"log{i}.pkl", "wb") as f:
            pickle.dump(log_frames(s, blobs), f)
        scenes.append(s)
        if i == 0:
            continue  # in the logs, no metric cache entry
        cache_paths.append(dump(up, s, cache))
    cache_paths[0].write_bytes(lzma.compress(b"not a pickle"))  # scenes[1]: a corrupt cache file
    (cache / "metadata").mkdir()
    (cache / "metadata" / "cache_metadata.csv").write_text("file_name\n" + "".join(f"{p}\n" for p in cache_paths))
    return {"logs": logs, "blobs": blobs, "cache": cache, "scenes": scenes, "out": tmp_path / "out"}


def run_main(o, *extra):
    return navsim.main(["--navsim-logs", str(o["logs"]), "--sensor-blobs", str(o["blobs"]),
                        "--metric-cache", str(o["cache"]), "--split", "navtest", "--out", str(o["out"]), *extra])


def test_main_end_to_end_with_the_real_scene_loader(up, openscene, capsys):
    o = openscene
    assert run_main(o) == 0
    out, err = capsys.readouterr()
    good = o["scenes"][2:]
    assert out.strip() == f"{len(good)} tokens written to {o['out'] / 'navtest'}; 2 failed"
    assert f"skip {o['scenes'][0]['token']}: no metric cache entry" in err or "1 x no metric cache entry" in err
    assert "1 x LZMAError" in err or "1 x UnpicklingError" in err
    split = o["out"] / "navtest"
    # The Rust reader accepts the split; tokens come in the loader's order (its logs folder's listing).
    assert sorted(_focusdrive.read_split_tokens(split)) == sorted(s["token"] for s in good)
    assert sorted(p.name for p in split.iterdir()) == ["images", "pdm_scenes.jsonl", "samples.jsonl"]
    lines = {d["token"]: d for d in jsonl(split / "pdm_scenes.jsonl")}
    samples = {d["token"]: d for d in jsonl(split / "samples.jsonl")}
    for s in good:
        line, sample = lines[s["token"]], samples[s["token"]]
        assert first_difference(line, nu.normalised(up, s, VERSION)) is None, s["token"]
        src = o["blobs"] / s["log_name"] / "CAM_F0" / f"{s['token']}.jpg"
        assert (split / sample["image"]).read_bytes() == src.read_bytes(), "the JPEG is copied, not re-encoded"
        assert (sample["image_width"], sample["image_height"]) == (64, 36)
        assert sample["intrinsics"] == {"focal": 40.0, "cx": 32.0, "cy": 18.0}
        assert sample["log_name"] == s["log_name"] and sample["timestamp_us"] == s["timestamp_us"]
        assert sample["driving_command"] == [0, 1, 0, 0]
        future = np.array([[p["x"], p["y"], p["heading"]] for p in sample["future"]])
        np.testing.assert_allclose(future, np.array(s["human"]), rtol=0, atol=1e-9)
        assert [h["t"] for h in sample["history"]] == [-1.5, -1.0, -0.5, 0.0]
        assert sample["history"][-1] == {"t": 0.0, "x": 0.0, "y": 0.0, "heading": 0.0}
        assert sample["ego"]["vx"] == float(np.float32(s["ego"]["vx"]))  # OpenScene's float32 ego status


def test_failures_are_counted_and_strict_exits_nonzero(up, openscene, capsys):
    o = openscene
    tokens = o["out"].parent / "tokens.txt"
    synthetic = "0123456789abcdef0"  # 17 characters: NAVSIM's synthetic-scene tokens
    tokens.write_text("\n".join([o["scenes"][2]["token"], synthetic, o["scenes"][0]["token"]]) + "\n")
    assert run_main(o, "--tokens", str(tokens), "--strict") == 1
    out, err = capsys.readouterr()
    assert out.strip().endswith("1 token written to " + str(o["out"] / "navtest") + "; 2 failed")
    assert "no metric cache entry" in err
    assert _focusdrive.read_split_tokens(o["out"] / "navtest") == [o["scenes"][2]["token"]]
    tokens.write_text(o["scenes"][0]["token"] + "\n")
    (o["out"] / "navtest" / "samples.jsonl").unlink()
    assert run_main(o, "--tokens", str(tokens)) == 1  # nothing exported
    assert not (o["out"] / "navtest" / "samples.jsonl").exists()
    assert not list((o["out"] / "navtest").glob(".*.tmp"))


def test_synthetic_tokens_without_their_folder_are_skipped_with_a_reason(up, openscene, capsys):
    o = openscene
    synthetic = "0123456789abcdef0"
    s = dict(o["scenes"][2], token=synthetic, scene_type="synthetic", human=None)
    path = dump(up, s, o["cache"])
    with open(o["cache"] / "metadata" / "cache_metadata.csv", "a") as f:
        f.write(f"{path}\n")
    tokens = o["out"].parent / "tokens.txt"
    tokens.write_text(synthetic + "\n" + o["scenes"][3]["token"] + "\n")
    assert run_main(o, "--tokens", str(tokens)) == 0
    _, err = capsys.readouterr()
    assert f"skip {synthetic}: not in the navsim logs (a synthetic scene? pass the synthetic scenes folder)" in err


def test_synthetic_scenes_are_exported_from_their_folder(up, openscene, capsys):
    from navsim.common.dataclasses import Scene, SensorConfig

    o = openscene
    base = o["scenes"][2]
    frames = pickle.loads((o["logs"] / "log2.pkl").read_bytes())
    config = SensorConfig.build_no_sensors()
    config.cam_f0 = [3]
    original = Scene.from_scene_dict_list(frames, o["blobs"], num_history_frames=4, num_future_frames=10,
                                          sensor_config=config)
    synthetic = "fedcba98765432100"
    meta = original.scene_metadata
    meta.scene_token = meta.initial_token = synthetic
    meta.corresponding_original_scene = frames[-1]["token"]
    original.frames[3].token = synthetic
    folder = o["out"].parent / "synthetic_scenes"
    folder.mkdir()
    original.save_to_disk(folder)
    s = dict(base, token=synthetic, scene_type="synthetic", human=None)
    path = dump(up, s, o["cache"])
    with open(o["cache"] / "metadata" / "cache_metadata.csv", "a") as f:
        f.write(f"{path}\n")
    assert run_main(o, "--synthetic-scenes", str(folder), "--synthetic-sensor-blobs", str(o["blobs"])) == 0
    split = o["out"] / "navtest"
    tokens = _focusdrive.read_split_tokens(split)
    assert synthetic in tokens
    scenes = {d["token"]: d for d in jsonl(split / "pdm_scenes.jsonl")}
    assert first_difference(scenes[synthetic], nu.normalised(up, s, VERSION)) is None
    assert scenes[synthetic]["scene_type"] == "synthetic"
    sample = {d["token"]: d for d in jsonl(split / "samples.jsonl")}[synthetic]
    assert sample["timestamp_us"] == base["timestamp_us"]
