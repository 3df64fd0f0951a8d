#!/usr/bin/env python3
"""Export NAVSIM tokens to FocusDrive's planning layout.

Runs in a user's NAVSIM environment (navsim + nuplan-devkit installed from GitHub, the
OpenScene logs and sensor blobs, and a metric cache built with NAVSIM's
``run_metric_caching.py``). For each token it writes what `focusdrive-data` reads:

    <out>/<split>/samples.jsonl       one planning sample per line
    <out>/<split>/pdm_scenes.jsonl    one PDM scene per line (../shared/spec/pdm-scene-format.md)
    <out>/<split>/images/<token>.jpg  the CAM_F0 image

Sample fields (see crates/data/src/sample.rs): token, log_name, timestamp_us, image,
image_width, image_height, intrinsics {focal, cx, cy}, driving_command (NAVSIM's one-hot
[left, straight, right, unknown]), ego {vx, vy, ax, ay} (body frame), history (the 4
history frames of AgentInput, ego frame at t0, t = -1.5 ... 0), future (8 poses of
Scene.get_future_trajectory), meta_action / focus null and objects [] (labels come later).

The PDM scene is read from the metric cache (``metric_cache.pkl``: an lzma-compressed
pickle of navsim's MetricCache, ../shared/spec/navsim-pdm.md section 4):
  * ego: MetricCache.ego_state (rear axle, body-frame velocity / acceleration);
  * pdm_closed: MetricCache.trajectory sampled at t0 + 0.1 k s, k = 0..40 (times clipped to
    the trajectory's span, as get_trajectory_as_array does);
  * human: MetricCache.human_trajectory.poses (None in v1 caches / synthetic scenes);
  * history: the states of MetricCache.past_human_trajectory strictly before t0;
  * centerline, route_lane_ids, map (drivable_area_map: token, layer, exterior ring);
  * frames: per observation frame, every track polygon (centre, heading, length and width
    recovered from the FL, RL, RR, FR corners; velocity of the first sighting, which is all
    the scorer uses) and every red-light lane connector.

Usage:
    python tools/navsim_export.py --navsim-logs $OPENSCENE/navsim_logs/test \\
        --sensor-blobs $OPENSCENE/sensor_blobs/test --metric-cache $NAVSIM_EXP/metric_cache \\
        --split navtest --out data/navsim [--tokens tokens.txt] [--limit 100]
"""

import argparse
import json
import lzma
import math
import os
import pickle
import shutil
import sys
from pathlib import Path


def atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name("." + path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def load_metric_cache(cache_root: Path):
    """token -> metric_cache.pkl path, from the metadata CSVs (header line, then one path per line)."""
    index = {}
    meta = cache_root / "metadata"
    for csv in sorted(meta.glob("*.csv")):
        lines = csv.read_text().splitlines()[1:]
        for line in lines:
            p = Path(line.strip())
            if p.name == "metric_cache.pkl":
                index[p.parent.name] = p
    return index


def read_cache(path: Path):
    with lzma.open(path, "rb") as f:
        return pickle.load(f)


def attr(obj, *names):
    for n in names:
        if hasattr(obj, n):
            return getattr(obj, n)
    raise AttributeError(f"{type(obj).__name__} has none of {names}")


def pose_of(state):
    ra = state.rear_axle
    return [float(ra.x), float(ra.y), float(ra.heading)]


def ego_json(ego):
    d = ego.dynamic_car_state
    ra = ego.rear_axle
    return {
        "x": float(ra.x), "y": float(ra.y), "heading": float(ra.heading),
        "vx": float(d.rear_axle_velocity_2d.x), "vy": float(d.rear_axle_velocity_2d.y),
        "ax": float(d.rear_axle_acceleration_2d.x), "ay": float(d.rear_axle_acceleration_2d.y),
        "steering_angle": float(ego.tire_steering_angle), "steering_rate": float(d.tire_steering_rate),
        "yaw_rate": float(d.angular_velocity), "yaw_accel": float(d.angular_acceleration),
    }


def box_from_corners(coords):
    """Centre, heading, length, width of an nuPlan box polygon (FL, RL, RR, FR[, FL])."""
    fl, rl, rr, fr = coords[0], coords[1], coords[2], coords[3]
    cx = (fl[0] + rl[0] + rr[0] + fr[0]) / 4.0
    cy = (fl[1] + rl[1] + rr[1] + fr[1]) / 4.0
    heading = math.atan2(fl[1] - rl[1], fl[0] - rl[0])
    length = math.hypot(fl[0] - rl[0], fl[1] - rl[1])
    width = math.hypot(fl[0] - fr[0], fl[1] - fr[1])
    return cx, cy, heading, length, width


def pdm_scene(token: str, mc) -> dict:
    from nuplan.common.actor_state.state_representation import TimePoint

    t0 = mc.ego_state.time_point.time_us
    traj = mc.trajectory
    start, end = traj.start_time.time_us, traj.end_time.time_us
    pdm_closed = []
    for k in range(41):
        t = min(max(t0 + k * 100_000, start), end)
        pdm_closed.append(pose_of(traj.get_state_at_time(TimePoint(t))))
    human = None
    ht = getattr(mc, "human_trajectory", None)
    if ht is not None:
        human = [[float(v) for v in row] for row in ht.poses]
    history = []
    past = getattr(mc, "past_human_trajectory", None)
    if past is not None:
        for s in past.get_sampled_trajectory():
            dt = s.time_point.time_us - t0
            if dt >= 0:
                continue
            d = s.dynamic_car_state
            history.append({
                "t": dt / 1e6, "x": float(s.rear_axle.x), "y": float(s.rear_axle.y), "heading": float(s.rear_axle.heading),
                "vx": float(d.rear_axle_velocity_2d.x), "vy": float(d.rear_axle_velocity_2d.y),
                "ax": float(d.rear_axle_acceleration_2d.x), "ay": float(d.rear_axle_acceleration_2d.y),
            })
    centerline = [[float(x), float(y)] for x, y in mc.centerline.linestring.coords]
    dmap = mc.drivable_area_map
    tokens = attr(dmap, "tokens", "_tokens")
    layers = attr(dmap, "map_types", "_map_types")
    polygons = attr(dmap, "polygons", "_polygons")
    map_json = [
        {"token": str(t), "layer": layer.name.lower(), "polygon": [[float(x), float(y)] for x, y in poly.exterior.coords]}
        for t, layer, poly in zip(tokens, layers, polygons)
    ]
    obs = mc.observation
    unique = attr(obs, "unique_objects", "_unique_objects")
    frames = []
    for k in range(len(obs)):
        occ = obs[k]
        objects, red = [], []
        for tok, geom in zip(attr(occ, "tokens", "_tokens"), attr(occ, "geometries", "_geometries")):
            coords = list(geom.exterior.coords)
            if str(tok).startswith("red_light"):
                red.append({"id": str(tok)[len("red_light_"):], "polygon": [[float(x), float(y)] for x, y in coords]})
                continue
            first = unique[tok]
            cx, cy, heading, length, width = box_from_corners(coords)
            vel = getattr(first, "velocity", None)
            vx, vy = (float(vel.x), float(vel.y)) if vel is not None else (0.0, 0.0)
            objects.append({
                "token": str(tok), "type": first.tracked_object_type.name.lower(),
                "x": cx, "y": cy, "heading": heading, "length": length, "width": width, "vx": vx, "vy": vy,
            })
        frames.append({"objects": objects, "red_lights": red})
    return {
        "token": token,
        "log_name": str(mc.log_name),
        "timestamp_us": int(t0),
        "scene_type": "synthetic" if len(token) == 17 else "original",
        "ego": ego_json(mc.ego_state),
        "pdm_closed": pdm_closed,
        "human": human,
        "history": history,
        "centerline": centerline,
        "route_lane_ids": [str(i) for i in mc.route_lane_ids],
        "map": map_json,
        "frames": frames,
    }


def make_scene_loader(logs: Path, blobs: Path):
    from navsim.common.dataclasses import SceneFilter, SensorConfig
    from navsim.common.dataloader import SceneLoader

    sensor_config = SensorConfig.build_no_sensors()
    sensor_config.cam_f0 = True
    scene_filter = SceneFilter(num_history_frames=4, num_future_frames=10, has_route=True)
    try:  # navsim v2
        return SceneLoader(data_path=logs, original_sensor_path=blobs, scene_filter=scene_filter, sensor_config=sensor_config)
    except TypeError:  # navsim v1
        return SceneLoader(data_path=logs, sensor_blobs_path=blobs, scene_filter=scene_filter, sensor_config=sensor_config)


def sample(token: str, loader, images: Path) -> dict:
    from PIL import Image

    scene = loader.get_scene_from_token(token)
    agent_input = loader.get_agent_input_from_token(token)
    statuses = agent_input.ego_statuses
    current = statuses[-1]
    cam = agent_input.cameras[-1].cam_f0
    image_rel = f"images/{token}.jpg"
    src = getattr(cam, "camera_path", None)
    images.mkdir(parents=True, exist_ok=True)
    if src is not None and Path(src).is_file():
        shutil.copyfile(src, images / f"{token}.jpg")
    else:
        Image.fromarray(cam.image).save(images / f"{token}.jpg", quality=95)
    h, w = cam.image.shape[:2]
    k = cam.intrinsics
    n = len(statuses)
    history = [
        {"t": -0.5 * (n - 1 - i), "x": float(s.ego_pose[0]), "y": float(s.ego_pose[1]), "heading": float(s.ego_pose[2])}
        for i, s in enumerate(statuses)
    ]
    future = scene.get_future_trajectory(num_trajectory_frames=8).poses
    frame = scene.frames[scene.scene_metadata.num_history_frames - 1]
    return {
        "token": token,
        "log_name": scene.scene_metadata.log_name,
        "timestamp_us": int(frame.timestamp),
        "image": image_rel,
        "image_width": int(w),
        "image_height": int(h),
        "intrinsics": {"focal": float(k[0][0]), "cx": float(k[0][2]), "cy": float(k[1][2])} if k is not None else None,
        "driving_command": [int(v) for v in current.driving_command],
        "ego": {"vx": float(current.ego_velocity[0]), "vy": float(current.ego_velocity[1]),
                "ax": float(current.ego_acceleration[0]), "ay": float(current.ego_acceleration[1])},
        "history": history,
        "future": [{"x": float(p[0]), "y": float(p[1]), "heading": float(p[2])} for p in future],
        "meta_action": None,
        "focus": None,
        "objects": [],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--navsim-logs", type=Path, required=True, help="navsim_logs/<split> folder of .pkl logs")
    ap.add_argument("--sensor-blobs", type=Path, required=True, help="sensor_blobs/<split> folder")
    ap.add_argument("--metric-cache", type=Path, required=True, help="metric cache folder (with metadata/*.csv)")
    ap.add_argument("--split", required=True, help="name of the output split folder, e.g. navtest")
    ap.add_argument("--out", type=Path, required=True, help="output root")
    ap.add_argument("--tokens", type=Path, help="file with one token per line (default: all tokens of the loader)")
    ap.add_argument("--limit", type=int, default=0, help="export at most this many tokens (0: all)")
    args = ap.parse_args(argv)

    cache = load_metric_cache(args.metric_cache)
    loader = make_scene_loader(args.navsim_logs, args.sensor_blobs)
    tokens = args.tokens.read_text().split() if args.tokens else list(loader.tokens)
    if args.limit:
        tokens = tokens[: args.limit]
    split = args.out / args.split
    samples, scenes, skipped = [], [], 0
    for i, token in enumerate(tokens):
        if token not in cache:
            skipped += 1
            print(f"skip {token}: no metric cache entry", file=sys.stderr)
            continue
        scenes.append(json.dumps(pdm_scene(token, read_cache(cache[token]))))
        samples.append(json.dumps(sample(token, loader, split / "images")))
        if (i + 1) % 100 == 0:
            print(f"{i + 1}/{len(tokens)}", file=sys.stderr)
    atomic_write(split / "pdm_scenes.jsonl", "".join(s + "\n" for s in scenes))
    atomic_write(split / "samples.jsonl", "".join(s + "\n" for s in samples))
    print(f"{len(samples)} tokens written to {split} ({skipped} without a metric cache)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
