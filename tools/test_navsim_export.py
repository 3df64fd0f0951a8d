#!/usr/bin/env python3
"""Tests of tools/navsim_export.py without a NAVSIM installation.

Fake stand-ins replace navsim's SceneLoader, nuPlan's TimePoint and a metric cache (an
lzma-compressed pickle, as MetricCache.dump writes it) with the attributes the exporter
reads. The test runs the exporter's main() and checks the written layout; with
FOCUSDRIVE_BIN set to a built `focusdrive` binary it also has the Rust reader load the
export (`focusdrive world show`), which validates every field.

    python3 tools/test_navsim_export.py
    FOCUSDRIVE_BIN=target/debug/focusdrive python3 tools/test_navsim_export.py
"""

import json
import lzma
import math
import os
import pickle
import subprocess
import sys
import tempfile
import types
import unittest
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import navsim_export  # noqa: E402


class TimePoint:
    def __init__(self, time_us):
        self.time_us = time_us


# The exporter imports TimePoint from nuPlan; provide the module path it uses.
for name in ["nuplan", "nuplan.common", "nuplan.common.actor_state", "nuplan.common.actor_state.state_representation"]:
    sys.modules.setdefault(name, types.ModuleType(name))
sys.modules["nuplan.common.actor_state.state_representation"].TimePoint = TimePoint


class NS:
    def __init__(self, **kw):
        self.__dict__.update(kw)


class Layer:
    def __init__(self, name):
        self.name = name


class Traj:
    """A constant-speed trajectory along x at `v` m/s from t0 (µs), one state per 0.1 s."""

    def __init__(self, t0, v, n, back=0):
        self.states = [ego_state(t0 + k * 100_000, v * k * 0.1, v) for k in range(-back, n)]
        self.start_time, self.end_time = self.states[0].time_point, self.states[-1].time_point

    def get_state_at_time(self, tp):
        return min(self.states, key=lambda s: abs(s.time_point.time_us - tp.time_us))

    def get_sampled_trajectory(self):
        return self.states


def ego_state(t_us, x, v):
    return NS(
        rear_axle=NS(x=x, y=0.0, heading=0.0),
        dynamic_car_state=NS(
            rear_axle_velocity_2d=NS(x=v, y=0.0), rear_axle_acceleration_2d=NS(x=0.0, y=0.0),
            tire_steering_rate=0.0, angular_velocity=0.0, angular_acceleration=0.0,
        ),
        tire_steering_angle=0.0,
        time_point=TimePoint(t_us),
    )


def ring(x0, y0, x1, y1):
    return NS(exterior=NS(coords=[(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)]))


def metric_cache(t0):
    car = ring(30.0, -0.95, 34.6, 0.95)
    # nuPlan box corner order FL, RL, RR, FR.
    car.exterior.coords = [(34.6, 0.95), (30.0, 0.95), (30.0, -0.95), (34.6, -0.95), (34.6, 0.95)]
    occ = NS(tokens=["veh_a"], geometries=[car])
    return NS(
        ego_state=ego_state(t0, 0.0, 10.0),
        trajectory=Traj(t0, 10.0, 51),
        human_trajectory=NS(poses=np.array([[5.0 * (k + 1), 0.0, 0.0] for k in range(8)])),
        past_human_trajectory=Traj(t0, 10.0, 1, back=15),
        centerline=NS(linestring=NS(coords=[(-100.0, 0.0), (300.0, 0.0)])),
        route_lane_ids=["lane_0"],
        drivable_area_map=NS(
            tokens=["lane_0", "rb_0"], map_types=[Layer("LANE"), Layer("ROADBLOCK")],
            polygons=[ring(-100, -1.75, 300, 1.75), ring(-100, -1.75, 300, 1.75)],
        ),
        observation=NS(
            frames=[occ] * 41,
            unique_objects={"veh_a": NS(tracked_object_type=Layer("VEHICLE"), velocity=NS(x=0.0, y=0.0))},
        ),
        log_name="2021.05.12.22.00.38_veh-35_01008_01518",
    )


class Obs(list):
    """PDMObservation stand-in: indexable frames plus unique_objects."""


class FakeLoader:
    def __init__(self, tokens, t0):
        self.tokens = tokens
        self.t0 = t0

    def get_scene_from_token(self, token):
        poses = np.array([[5.0 * (k + 1), 0.0, 0.0] for k in range(8)])
        return NS(
            get_future_trajectory=lambda num_trajectory_frames: NS(poses=poses[:num_trajectory_frames]),
            scene_metadata=NS(log_name="2021.05.12.22.00.38_veh-35_01008_01518", num_history_frames=4),
            frames=[NS(timestamp=self.t0 - 500_000 * (3 - i)) for i in range(4)],
        )

    def get_agent_input_from_token(self, token):
        statuses = [
            NS(ego_pose=np.array([-5.0 * (3 - i), 0.0, 0.0]), ego_velocity=np.array([10.0, 0.0]),
               ego_acceleration=np.array([0.0, 0.0]), driving_command=np.array([0, 1, 0, 0]))
            for i in range(4)
        ]
        image = np.full((1080, 1920, 3), 90, dtype=np.uint8)
        k = np.array([[1545.0, 0.0, 960.0], [0.0, 1545.0, 560.0], [0.0, 0.0, 1.0]])
        return NS(ego_statuses=statuses, cameras=[NS(cam_f0=NS(image=image, intrinsics=k, camera_path=None))])


class ExportTest(unittest.TestCase):
    def test_export_layout(self):
        t0 = 1_620_857_889_651_124
        token = "0a1b2c3d4e5f6a7b"
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            cache_file = tmp / "cache" / "log" / "unknown" / token / "metric_cache.pkl"
            cache_file.parent.mkdir(parents=True)
            mc = metric_cache(t0)
            obs = Obs(mc.observation.frames)
            obs.unique_objects = mc.observation.unique_objects
            mc.observation = obs
            cache_file.write_bytes(lzma.compress(pickle.dumps(mc), preset=0))
            (tmp / "cache" / "metadata").mkdir()
            (tmp / "cache" / "metadata" / "m.csv").write_text(f"file_name\n{cache_file}\n")
            navsim_export.make_scene_loader = lambda logs, blobs: FakeLoader([token], t0)
            rc = navsim_export.main([
                "--navsim-logs", str(tmp), "--sensor-blobs", str(tmp), "--metric-cache", str(tmp / "cache"),
                "--split", "navtest", "--out", str(tmp / "out"),
            ])
            self.assertEqual(rc, 0)
            split = tmp / "out" / "navtest"
            sample = json.loads((split / "samples.jsonl").read_text().splitlines()[0])
            scene = json.loads((split / "pdm_scenes.jsonl").read_text().splitlines()[0])
            self.assertEqual(sample["driving_command"], [0, 1, 0, 0])
            self.assertEqual([h["t"] for h in sample["history"]], [-1.5, -1.0, -0.5, 0.0])
            self.assertEqual(len(sample["future"]), 8)
            self.assertTrue((split / sample["image"]).is_file())
            self.assertEqual(len(scene["pdm_closed"]), 41)
            self.assertEqual([round(h["t"], 6) for h in scene["history"]][0], -1.5)
            obj = scene["frames"][0]["objects"][0]
            self.assertAlmostEqual(obj["x"], 32.3)
            self.assertAlmostEqual(obj["length"], 4.6)
            self.assertAlmostEqual(obj["width"], 1.9)
            self.assertAlmostEqual(obj["heading"], 0.0)
            self.assertEqual(obj["type"], "vehicle")
            self.assertEqual(scene["map"][1]["layer"], "roadblock")
            binary = os.environ.get("FOCUSDRIVE_BIN")
            if binary:
                out = subprocess.run([binary, "world", "show", "--data", str(split), "--token", token, "--out", str(tmp / "s.png")],
                                     capture_output=True, text=True)
                self.assertEqual(out.returncode, 0, out.stderr)
            else:
                print("FOCUSDRIVE_BIN not set: skipping the Rust reader check", file=sys.stderr)

    def test_box_from_corners(self):
        c, s = math.cos(0.3), math.sin(0.3)
        corners = [(2 * c - 1 * s, 2 * s + 1 * c), (-2 * c - 1 * s, -2 * s + 1 * c), (-2 * c + 1 * s, -2 * s - 1 * c), (2 * c + 1 * s, 2 * s - 1 * c)]
        cx, cy, h, length, width = navsim_export.box_from_corners(corners)
        self.assertAlmostEqual(cx, 0.0)
        self.assertAlmostEqual(cy, 0.0)
        self.assertAlmostEqual(h, 0.3)
        self.assertAlmostEqual(length, 4.0)
        self.assertAlmostEqual(width, 2.0)


if __name__ == "__main__":
    unittest.main()
