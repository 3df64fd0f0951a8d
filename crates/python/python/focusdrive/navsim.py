"""Our PDM scene and planning sample from NAVSIM's own objects, the NAVSIM exporter, and a PDMS reward for GRPO.

The one converter from NAVSIM to FocusDrive: ``tools/navsim_export.py`` is a thin command line over
`export`. It runs in a NAVSIM environment (navsim + nuplan-devkit, the OpenScene logs and sensor blobs, a
metric cache written by NAVSIM's ``run_metric_caching.py``); the objects are read, never imported here at
module level, so ``focusdrive.navsim`` also imports without NAVSIM (the reward needs none).

What a scene holds (``pdm-scene-format.md``), read from a ``MetricCache`` (NAVSIM v2 and v1.1):

* ``ego``: ``ego_state`` (rear axle; body-frame velocity and acceleration); ``timestamp_us`` its time;
* ``pdm_closed``: the 41 states of ``trajectory`` at t0 + 0.1 k s (its own states where it has one at that
  time, as PDM-Closed's 10 Hz output does; otherwise interpolated by the trajectory itself);
* ``human``: ``human_trajectory.poses`` (v2 original scenes); ``history``: the states of
  ``past_human_trajectory`` before t0 (v2);
* ``centerline``, ``route_lane_ids``, ``map`` (``drivable_area_map``: token, layer, exterior ring);
* ``frames``: v2: every object of ``observation.detections_tracks`` per frame with its own box and velocity;
  v1.1 (no per-frame tracks in the cache): each occupancy-map polygon as a box (centre, heading, length,
  width from its corners; the first sighting's exact box where the polygon is that box) with the first
  sighting's type and velocity; red lights from the occupancy maps' ``red_light_<id>`` polygons.

What a cache cannot give back (so an exported scene differs from the scene a cache was built from only
in these, and scores identically): rings come back closed; objects come in nuPlan's type order; a v2
cache holds 41 frames; a v1.1 cache has no log name (taken from the cache path), no human, no history
and only first-sighting velocities; static objects carry no velocity; OpenScene logs store the agent's
ego status in float32.

The reward::

    from focusdrive import pdm
    from focusdrive.navsim import PdmReward

    reward = PdmReward(pdm.read_scenes("navtrain/pdm_scenes.jsonl"))       # EPDMS, failures -> 0
    trainer = GRPOTrainer(model=..., reward_funcs=[reward], train_dataset=ds, ...)   # ds has a "token" column
"""

from __future__ import annotations

import argparse
import json
import logging
import lzma
import math
import os
import pickle
import shutil
import sys
import tempfile
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

from . import _focusdrive
from .pdm import Scene, Scorer

__all__ = [
    "ConversionError",
    "ExportSummary",
    "PdmReward",
    "box_from_corners",
    "completion_text",
    "export",
    "log_name_of_cache_path",
    "main",
    "make_scene_loader",
    "metric_cache_paths",
    "read_metric_cache",
    "sample_from_scene",
    "scene_from_metric_cache",
]

log = logging.getLogger("focusdrive.navsim")

RED_LIGHT_PREFIX = "red_light_"
PDM_CLOSED_POSES = 41
STEP_US = 100_000


class ConversionError(ValueError):
    """A NAVSIM object that cannot become a PDM scene or sample; the message names the attribute."""


# ------------------------------------------------------------------------------------------ metric cache
def metric_cache_paths(cache_root: Union[str, Path]) -> Dict[str, Path]:
    """Token -> ``metric_cache.pkl`` path, from the ``metadata/*.csv`` files of a metric-cache folder.

    As NAVSIM's ``MetricCacheLoader`` reads them: a header line, then one path per line whose parent
    folder is the token. Relative paths are taken relative to the cache root.
    """
    root = Path(cache_root)
    meta = root / "metadata"
    if not meta.is_dir():
        raise FileNotFoundError(f"{meta}: no metadata folder (is {root} a NAVSIM metric cache?)")
    index: Dict[str, Path] = {}
    for csv in sorted(meta.glob("*.csv")):
        for line in csv.read_text().splitlines()[1:]:
            p = Path(line.strip())
            if p.name == "metric_cache.pkl":
                index[p.parent.name] = p if p.is_absolute() else root / p
    return index


def read_metric_cache(path: Union[str, Path]) -> Any:
    """Loads one ``metric_cache.pkl`` (an lzma-compressed pickle, as ``MetricCache.dump`` writes it)."""
    with lzma.open(path, "rb") as f:
        return pickle.load(f)


def log_name_of_cache_path(path: Union[str, Path]) -> str:
    """The log name in a cache path ``<cache>/<log_name>/<scenario_type>/<token>/metric_cache.pkl``."""
    return Path(path).parent.parent.parent.name


def _f(x: Any) -> float:
    return float(x)


def _pose(state: Any) -> List[float]:
    ra = state.rear_axle
    return [_f(ra.x), _f(ra.y), _f(ra.heading)]


def _ego(ego: Any) -> Dict[str, float]:
    d = ego.dynamic_car_state
    ra = ego.rear_axle
    return {
        "x": _f(ra.x), "y": _f(ra.y), "heading": _f(ra.heading),
        "vx": _f(d.rear_axle_velocity_2d.x), "vy": _f(d.rear_axle_velocity_2d.y),
        "ax": _f(d.rear_axle_acceleration_2d.x), "ay": _f(d.rear_axle_acceleration_2d.y),
        "steering_angle": _f(ego.tire_steering_angle), "steering_rate": _f(d.tire_steering_rate),
        "yaw_rate": _f(d.angular_velocity), "yaw_accel": _f(d.angular_acceleration),
    }


def _pdm_closed(trajectory: Any, t0: int) -> List[List[float]]:
    """41 poses at t0 + 0.1 k s: the trajectory's own states at those times, else its interpolation."""
    own = {s.time_point.time_us: s for s in trajectory.get_sampled_trajectory()}
    start, end = trajectory.start_time.time_us, trajectory.end_time.time_us
    poses = []
    for k in range(PDM_CLOSED_POSES):
        t = t0 + k * STEP_US
        state = own.get(t)
        if state is None:
            tp = type(trajectory.start_time)(min(max(t, start), end))  # nuPlan's TimePoint
            state = trajectory.get_state_at_time(tp)
        poses.append(_pose(state))
    return poses


def _history(past: Any, t0: int) -> List[Dict[str, float]]:
    out = []
    for s in past.get_sampled_trajectory():
        dt = s.time_point.time_us - t0
        if dt >= 0:
            continue
        d = s.dynamic_car_state
        out.append({
            "t": dt / 1e6, "x": _f(s.rear_axle.x), "y": _f(s.rear_axle.y), "heading": _f(s.rear_axle.heading),
            "vx": _f(d.rear_axle_velocity_2d.x), "vy": _f(d.rear_axle_velocity_2d.y),
            "ax": _f(d.rear_axle_acceleration_2d.x), "ay": _f(d.rear_axle_acceleration_2d.y),
        })
    return out


def _ring(geometry: Any, what: str) -> List[List[float]]:
    exterior = getattr(geometry, "exterior", None)
    if exterior is None:
        raise ConversionError(f"{what}: expected a polygon, got {type(geometry).__name__}")
    holes = len(getattr(geometry, "interiors", ()))
    if holes:
        raise ConversionError(
            f"{what}: the polygon has {holes} hole(s); the PDM scene format stores exterior rings only"
        )
    return [[_f(x), _f(y)] for x, y in exterior.coords]


def _map(dmap: Any) -> List[Dict[str, Any]]:
    # PDMDrivableMap keeps its polygons in `_geometries` (no public getter); tokens and map_types are public.
    geometries = dmap._geometries
    out = []
    for token, layer, polygon in zip(dmap.tokens, dmap.map_types, geometries):
        out.append({"token": str(token), "layer": layer.name.lower(),
                    "polygon": _ring(polygon, f"drivable_area_map `{token}`")})
    return out


def box_from_corners(coords: Sequence[Sequence[float]]) -> Tuple[float, float, float, float, float]:
    """Centre, heading, length and width of an nuPlan box polygon (corners FL, RL, RR, FR[, FL])."""
    fl, rl, rr, fr = coords[0], coords[1], coords[2], coords[3]
    cx = (fl[0] + rl[0] + rr[0] + fr[0]) / 4.0
    cy = (fl[1] + rl[1] + rr[1] + fr[1]) / 4.0
    heading = math.atan2(fl[1] - rl[1], fl[0] - rl[0])
    length = math.hypot(fl[0] - rl[0], fl[1] - rl[1])
    width = math.hypot(fl[0] - fr[0], fl[1] - fr[1])
    return cx, cy, heading, length, width


def _velocity(tracked: Any) -> Tuple[float, float]:
    v = getattr(tracked, "velocity", None)  # nuPlan Agents have one; StaticObjects do not
    return (_f(v.x), _f(v.y)) if v is not None else (0.0, 0.0)


def _object(token: str, tracked: Any, box: Tuple[float, float, float, float, float], velocity) -> Dict[str, Any]:
    cx, cy, heading, length, width = box
    return {"token": str(token), "type": tracked.tracked_object_type.name.lower(),
            "x": _f(cx), "y": _f(cy), "heading": _f(heading), "length": _f(length), "width": _f(width),
            "vx": velocity[0], "vy": velocity[1]}


def _exact_box(tracked: Any) -> Tuple[float, float, float, float, float]:
    b = tracked.box
    return b.center.x, b.center.y, b.center.heading, b.length, b.width


def _red_lights(occupancy: Any) -> List[Dict[str, Any]]:
    out = []
    for token, geometry in zip(occupancy.tokens, occupancy._geometries):
        if str(token).startswith(RED_LIGHT_PREFIX):
            rid = str(token)[len(RED_LIGHT_PREFIX):]
            out.append({"id": rid, "polygon": _ring(geometry, f"red light `{token}`")})
    return out


def _frames(obs: Any) -> List[Dict[str, Any]]:
    maps = obs._occupancy_maps  # one PDMOccupancyMap per 10 Hz frame (pickled state of PDMObservation)
    tracks = getattr(obs, "_detections_tracks", None)  # NAVSIM v2 only
    frames = []
    if tracks is not None:
        if len(tracks) != len(maps):
            raise ConversionError(
                f"observation: {len(tracks)} detections_tracks for {len(maps)} occupancy maps")
        for dets, occupancy in zip(tracks, maps):
            objects = [_object(o.track_token, o, _exact_box(o), _velocity(o))
                       for o in dets.tracked_objects.tracked_objects]
            frames.append({"objects": objects, "red_lights": _red_lights(occupancy)})
        return frames
    unique = obs._unique_objects
    for occupancy in maps:
        objects = []
        for token, geometry in zip(occupancy.tokens, occupancy._geometries):
            if str(token).startswith(RED_LIGHT_PREFIX):
                continue
            first = unique[token]
            coords = list(geometry.exterior.coords)
            exact = list(first.box.geometry.exterior.coords) == coords
            box = _exact_box(first) if exact else box_from_corners(coords)
            objects.append(_object(token, first, box, _velocity(first)))
        frames.append({"objects": objects, "red_lights": _red_lights(occupancy)})
    return frames


def scene_from_metric_cache(cache: Any, token: str, *, log_name: Optional[str] = None) -> Dict[str, Any]:
    """Our PDM scene (a dict, ``pdm-scene-format.md``) from a NAVSIM ``MetricCache`` (v2 or v1.1).

    ``log_name`` is used when the cache has none (v1.1); `export` takes it from the cache path.
    Raises `ConversionError` naming what cannot be converted.
    """
    t0 = int(cache.ego_state.time_point.time_us)
    name = getattr(cache, "log_name", None) or log_name
    if not name:
        raise ConversionError("metric cache has no log_name (NAVSIM v1.1); pass log_name")
    frame_type = getattr(cache, "scene_type", None)
    scene_type = "synthetic" if frame_type is not None and int(frame_type) == 1 else "original"
    human = getattr(cache, "human_trajectory", None)
    past = getattr(cache, "past_human_trajectory", None)
    return {
        "token": str(token),
        "log_name": str(name),
        "timestamp_us": t0,
        "scene_type": scene_type,
        "ego": _ego(cache.ego_state),
        "pdm_closed": _pdm_closed(cache.trajectory, t0),
        "human": None if human is None else [[_f(v) for v in row] for row in human.poses],
        "history": [] if past is None else _history(past, t0),
        "centerline": [[_f(x), _f(y)] for x, y in cache.centerline.linestring.coords],
        "route_lane_ids": [str(i) for i in cache.route_lane_ids],
        "map": _map(cache.drivable_area_map),
        "frames": _frames(cache.observation),
    }


# ------------------------------------------------------------------------------------------ planning sample
def sample_from_scene(scene: Any, agent_input: Any, image: str, image_size: Tuple[int, int]) -> Dict[str, Any]:
    """Our planning sample (``samples.jsonl``) from a NAVSIM ``Scene`` and its ``AgentInput``.

    ``image`` is the image path relative to the split folder, ``image_size`` its (width, height). History
    is the agent input's ego poses (2 Hz, ego frame at t0, t = -1.5 ... 0; float32 in OpenScene logs),
    future the 8 poses of ``Scene.get_future_trajectory``; labels are left empty.
    """
    statuses = agent_input.ego_statuses
    current = statuses[-1]
    cam = agent_input.cameras[-1].cam_f0
    k = cam.intrinsics
    n = len(statuses)
    meta = scene.scene_metadata
    frame = scene.frames[meta.num_history_frames - 1]
    future = scene.get_future_trajectory(num_trajectory_frames=8).poses
    return {
        "token": str(meta.initial_token),
        "log_name": str(meta.log_name),
        "timestamp_us": int(frame.timestamp),
        "image": image,
        "image_width": int(image_size[0]),
        "image_height": int(image_size[1]),
        "intrinsics": None if k is None else {"focal": _f(k[0][0]), "cx": _f(k[0][2]), "cy": _f(k[1][2])},
        "driving_command": [int(v) for v in current.driving_command],
        "ego": {"vx": _f(current.ego_velocity[0]), "vy": _f(current.ego_velocity[1]),
                "ax": _f(current.ego_acceleration[0]), "ay": _f(current.ego_acceleration[1])},
        "history": [{"t": -0.5 * (n - 1 - i), "x": _f(s.ego_pose[0]), "y": _f(s.ego_pose[1]),
                     "heading": _f(s.ego_pose[2])} for i, s in enumerate(statuses)],
        "future": [{"x": _f(p[0]), "y": _f(p[1]), "heading": _f(p[2])} for p in future],
        "meta_action": None,
        "focus": None,
        "objects": [],
    }


# ------------------------------------------------------------------------------------------ exporter
@dataclass
class ExportSummary:
    """What an export wrote and skipped: tokens written, and (token, reason) per failure."""

    written: List[str]
    failed: List[Tuple[str, str]]

    def reasons(self) -> Counter:
        """Failures counted per reason (the part of the message before the first colon)."""
        return Counter(reason.split(":")[0] for _, reason in self.failed)


class _Output:
    """The two JSONL files of a split, streamed to temp files and renamed only when the run completes."""

    def __init__(self, split: Path):
        split.mkdir(parents=True, exist_ok=True)
        self.split = split
        self.files = {}
        for name in ("samples.jsonl", "pdm_scenes.jsonl"):
            fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=split)
            self.files[name] = (os.fdopen(fd, "w"), Path(tmp))

    def add(self, sample_line: str, scene_line: str) -> None:
        for name, line in (("samples.jsonl", sample_line), ("pdm_scenes.jsonl", scene_line)):
            f, _ = self.files[name]
            f.write(line + "\n")
            f.flush()

    def commit(self) -> None:
        for name, (f, tmp) in self.files.items():
            f.close()
            os.replace(tmp, self.split / name)

    def discard(self) -> None:
        for f, tmp in self.files.values():
            f.close()
            tmp.unlink(missing_ok=True)


def _copy_atomic(src: Path, dst: Path) -> None:
    tmp = dst.with_name(f".{dst.name}.tmp")
    shutil.copyfile(src, tmp)
    os.replace(tmp, dst)


def _write_image(cam: Any, sensor_blobs: Path, images: Path, token: str) -> Tuple[str, Tuple[int, int]]:
    """Copies the CAM_F0 image's bytes (``camera_path`` is relative to the sensor blobs, where the loader just
    read it) and returns its path relative to the split folder and its (width, height)."""
    if cam.camera_path is None:
        raise ConversionError("agent input: CAM_F0 has no camera_path")
    src = Path(sensor_blobs) / cam.camera_path
    h, w = cam.image.shape[:2]
    images.mkdir(parents=True, exist_ok=True)
    ext = src.suffix.lower() or ".jpg"
    _copy_atomic(src, images / f"{token}{ext}")
    return f"images/{token}{ext}", (int(w), int(h))


def make_scene_loader(logs: Path, sensor_blobs: Path, synthetic_scenes: Optional[Path] = None,
                      synthetic_sensor_blobs: Optional[Path] = None, tokens: Optional[List[str]] = None):
    """NAVSIM's ``SceneLoader`` over ``logs`` with CAM_F0 at the current frame only (4 history frames,
    10 future), synthetic scenes included when their folder is given. NAVSIM v2 and v1.x signatures."""
    from navsim.common.dataclasses import SceneFilter, SensorConfig
    from navsim.common.dataloader import SceneLoader

    sensor_config = SensorConfig.build_no_sensors()
    sensor_config.cam_f0 = [3]  # the current frame (index num_history_frames - 1)
    synthetic = synthetic_scenes is not None
    filter_args: Dict[str, Any] = dict(num_history_frames=4, num_future_frames=10, has_route=True)
    if synthetic:
        filter_args.update(include_synthetic_scenes=True, synthetic_scene_tokens=tokens)
    scene_filter = SceneFilter(**filter_args)
    try:  # NAVSIM v2
        return SceneLoader(data_path=logs, original_sensor_path=sensor_blobs, scene_filter=scene_filter,
                           synthetic_sensor_path=synthetic_sensor_blobs or sensor_blobs,
                           synthetic_scenes_path=synthetic_scenes, sensor_config=sensor_config)
    except TypeError:  # NAVSIM v1.x: no synthetic scenes
        if synthetic:
            raise
        return SceneLoader(data_path=logs, sensor_blobs_path=sensor_blobs, scene_filter=scene_filter,
                           sensor_config=sensor_config)


def _export_token(token: str, loader: Any, cache_path: Path, blobs: Path, split: Path) -> Tuple[str, str]:
    cache = read_metric_cache(cache_path)
    scene_dict = scene_from_metric_cache(cache, token, log_name=log_name_of_cache_path(cache_path))
    scene_line = json.dumps(scene_dict)
    Scene(scene_line)  # the Rust reader validates what we write
    navsim_scene = loader.get_scene_from_token(token)
    agent_input = loader.get_agent_input_from_token(token)
    synthetic = token in getattr(loader, "synthetic_scenes", {})
    cam = agent_input.cameras[-1].cam_f0
    if cam.image is None:
        raise ConversionError("agent input: no CAM_F0 image at the current frame")
    image, size = _write_image(cam, blobs if not synthetic else loader._synthetic_sensor_path, split / "images", token)
    try:
        sample_line = json.dumps(sample_from_scene(navsim_scene, agent_input, image, size))
        _focusdrive.validate_sample(sample_line)
    except Exception:
        (split / image).unlink(missing_ok=True)
        raise
    return sample_line, scene_line


def export(logs: Union[str, Path], sensor_blobs: Union[str, Path], metric_cache: Union[str, Path],
           out_split: Union[str, Path], *, tokens: Optional[Iterable[str]] = None, limit: int = 0,
           synthetic_scenes: Optional[Union[str, Path]] = None,
           synthetic_sensor_blobs: Optional[Union[str, Path]] = None, loader: Any = None) -> ExportSummary:
    """Exports NAVSIM tokens to our planning layout under ``out_split``.

    Writes ``samples.jsonl``, ``pdm_scenes.jsonl`` (streamed to temp files, renamed when the run ends, so
    each file appears whole or not at all) and ``images/<token>.jpg`` (each atomically). Every token that
    converts is written; one that fails (no metric cache entry, not in the logs — e.g. a synthetic scene
    without ``synthetic_scenes`` —, an unconvertible object, a value the Rust reader rejects) is logged with
    its reason and counted. ``tokens`` default to the loader's; ``limit`` > 0 caps them.
    """
    blobs, split = Path(sensor_blobs), Path(out_split)
    token_list = None if tokens is None else [t for t in tokens]
    cache = metric_cache_paths(metric_cache)
    if loader is None:
        loader = make_scene_loader(Path(logs), blobs, None if synthetic_scenes is None else Path(synthetic_scenes),
                                   None if synthetic_sensor_blobs is None else Path(synthetic_sensor_blobs),
                                   token_list)
    known = set(loader.tokens)
    if token_list is None:
        token_list = list(loader.tokens)
    if limit:
        token_list = token_list[:limit]
    summary = ExportSummary(written=[], failed=[])
    output = _Output(split)
    try:
        for i, token in enumerate(token_list):
            if token not in cache:
                reason = "no metric cache entry"
            elif token not in known:
                reason = ("not in the navsim logs" if synthetic_scenes is not None or len(token) != 17
                          else "not in the navsim logs (a synthetic scene? pass the synthetic scenes folder)")
            else:
                try:
                    output.add(*_export_token(token, loader, cache[token], blobs, split))
                    summary.written.append(token)
                    reason = None
                except Exception as e:  # one bad token never stops the run
                    reason = f"{type(e).__name__}: {e}"
            if reason is not None:
                summary.failed.append((token, reason))
                log.warning("skip %s: %s", token, reason)
            if (i + 1) % 100 == 0:
                log.info("%d/%d tokens, %d written", i + 1, len(token_list), len(summary.written))
        if summary.written:
            output.commit()
        else:  # nothing to write: leave a previous export as it was
            output.discard()
    except BaseException:
        output.discard()
        raise
    return summary


def main(argv: Optional[Sequence[str]] = None) -> int:
    """The exporter's command line (``tools/navsim_export.py``); returns the exit code."""
    ap = argparse.ArgumentParser(description="Export NAVSIM tokens to FocusDrive's planning layout.")
    ap.add_argument("--navsim-logs", type=Path, required=True, help="navsim_logs/<split> folder of .pkl logs")
    ap.add_argument("--sensor-blobs", type=Path, required=True, help="sensor_blobs/<split> folder")
    ap.add_argument("--metric-cache", type=Path, required=True, help="metric cache folder (with metadata/*.csv)")
    ap.add_argument("--split", required=True, help="name of the output split folder, e.g. navtest")
    ap.add_argument("--out", type=Path, required=True, help="output root")
    ap.add_argument("--tokens", type=Path, help="file with one token per line (default: all tokens of the loader)")
    ap.add_argument("--limit", type=int, default=0, help="export at most this many tokens (0: all)")
    ap.add_argument("--synthetic-scenes", type=Path, help="folder of synthetic scene pickles (NAVSIM v2 navhard/warmup)")
    ap.add_argument("--synthetic-sensor-blobs", type=Path, help="sensor blobs of the synthetic scenes")
    ap.add_argument("--strict", action="store_true", help="exit 1 when any token fails")
    args = ap.parse_args(argv)
    for flag, path in (("--navsim-logs", args.navsim_logs), ("--sensor-blobs", args.sensor_blobs),
                       ("--metric-cache", args.metric_cache), ("--synthetic-scenes", args.synthetic_scenes)):
        if path is not None and not path.is_dir():
            ap.error(f"{flag}: {path} is not a folder")
    if args.limit < 0:
        ap.error(f"--limit: expected 0 (all) or a positive count, got {args.limit}")
    tokens = None
    if args.tokens is not None:
        if not args.tokens.is_file():
            ap.error(f"--tokens: {args.tokens} is not a file")
        tokens = args.tokens.read_text().split()
    split = args.out / args.split
    handler = logging.StreamHandler(sys.stderr)  # the command's own log lines, whatever the root logger does
    handler.setFormatter(logging.Formatter("%(levelname)s %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    log.propagate = False
    try:
        summary = export(args.navsim_logs, args.sensor_blobs, args.metric_cache, split, tokens=tokens,
                         limit=args.limit, synthetic_scenes=args.synthetic_scenes,
                         synthetic_sensor_blobs=args.synthetic_sensor_blobs)
    finally:
        log.removeHandler(handler)
        log.propagate = True
    n = len(summary.written)
    print(f"{n} token{'s' if n != 1 else ''} written to {split}; {len(summary.failed)} failed")
    for reason, count in summary.reasons().most_common():
        print(f"  {count} x {reason}", file=sys.stderr)
    if n == 0:
        return 1
    return 1 if args.strict and summary.failed else 0


# ------------------------------------------------------------------------------------------ GRPO reward
def _part_text(part: Any) -> str:
    if isinstance(part, str):
        return part
    if isinstance(part, Mapping) and isinstance(part.get("text"), str) and part.get("type", "text") == "text":
        return part["text"]
    return ""  # an image or other non-text part


def completion_text(completion: Any, index: int = 0) -> str:
    """The text of one completion as TRL passes it: a string as it is; for a conversational completion (a list
    of chat messages), the content of the last ``assistant`` message, a list of content parts joined from its
    text parts (``{"type": "text", "text": ...}``; images and other parts skipped).

    Raises ``ValueError`` for an empty list or one without an assistant message, ``TypeError`` for anything
    else, naming ``completions[index]``.
    """
    where = f"completions[{index}]"
    if isinstance(completion, str):
        return completion
    if not isinstance(completion, (list, tuple)):
        raise TypeError(f"{where}: expected a string or a list of chat messages, got {type(completion).__name__}")
    if not completion:
        raise ValueError(f"{where}: an empty list of messages; expected a string or a list of chat messages "
                         "holding the assistant's reply, e.g. [{{'role': 'assistant', 'content': '...'}}]")
    for i, m in enumerate(completion):
        if not isinstance(m, Mapping):
            raise TypeError(f"{where}[{i}]: expected a message dict with `role` and `content`, got {type(m).__name__}")
    replies = [m for m in completion if m.get("role") == "assistant"]
    if not replies:
        roles = ", ".join(str(m.get("role")) for m in completion)
        raise ValueError(f"{where}: no `assistant` message (roles: {roles}); expected the assistant's reply")
    content = replies[-1].get("content")
    if content is None:
        return ""
    if isinstance(content, str):
        return content
    if isinstance(content, (list, tuple)):
        return "".join(_part_text(p) for p in content)
    raise TypeError(f"{where}: the assistant's `content` is {type(content).__name__}; expected a string or a "
                    "list of content parts")


class PdmReward:
    """A GRPO reward function: completions -> PDMS / EPDMS of their parsed waypoints, failures -> ``failure``.

    Called as TRL calls a reward function, ``reward(completions, **columns)``: completion ``i`` is parsed with the
    FocusDrive answer parser (the same as the Rust side's: 8 waypoints, an incomplete tail padded by repeating the
    last) and scored on the scene of ``columns[token_column][i]``; a completion without a readable answer, or one
    that cannot be scored, gets ``failure``. Conversational completions read the last assistant message (see
    `completion_text`). Scoring runs in Rust, in parallel, with the GIL released.

    The waypoints are sampled as ``interval`` and ``horizon`` say (NAVSIM's ``TrajectorySampling``; the FocusDrive
    protocol's answers are NAVSIM's 8 poses at 0.5 s, the default) and resampled to the scorer's 0.1 s grid as NAVSIM
    does; a sampling that is not of 8 waypoints raises ``ValueError`` here, as does a ``column`` the scorer's version
    lacks.

    **EC is left out.** Extended comfort compares a frame's trajectory with the one chosen at the previous frame of
    the log, which a completion does not have (its group's other completions are alternatives, not its past), so
    the v2 reward is EPDMS of the one frame: the weighted mean over EP, TTC, LK and HC (weights 5, 5, 2, 2; 14 in
    all), as NAVSIM's ``pdm_score`` gives for a frame without a previous one and as ``Scorer.score`` returns it.
    ``focusdrive pdm score`` (and ``Scorer.score_batch``) pair consecutive frames of a log and add EC with weight 2
    (16 in all), so on log frames the two differ: the reward is higher by ``multiplier · (S/14 − (S + 2·EC)/16)``
    for the weighted sum ``S``, at most 0.125 (EC = 0, everything else 1). Measured on the 33 paired frames of a
    synthetic world of 11 logs x 4 frames (``focusdrive world generate --scenes 11 --seed 7 --log-share 1
    --log-frames 4 --test-every 0``) with the logged human's trajectories: largest difference 0.125 (1.0 vs 0.875
    where EC = 0), mean +0.012. ``column="ec"`` is refused. PDMS (v1) has no EC and equals ``pdm score --version v1``.
    """

    def __init__(self, scenes: Union[Mapping[str, Scene], Iterable[Scene]], scorer: Optional[Scorer] = None, *,
                 token_column: str = "token", column: Optional[str] = None, failure: float = 0.0,
                 name: str = "pdm_reward", interval: float = 0.5, horizon: Optional[float] = 4.0):
        """``scenes``: the PDM scenes of the prompts (a dict token -> `Scene` or any iterable of them); ``scorer``:
        the `Scorer` to use (default ``Scorer("v2")``: EPDMS, human filter on); ``token_column``: the dataset column
        holding each prompt's scene token; ``column``: the reward (default the aggregate, PDMS or EPDMS; any other
        sub-score but ``ec``); ``failure``: the reward of an unreadable or unscorable completion; ``name``: the
        ``__name__`` TRL logs it under; ``interval``, ``horizon``: the waypoints' sampling (see `Scorer.score`)."""
        if not isinstance(token_column, str):
            raise TypeError(f"PdmReward(token_column: str): expected str, got {type(token_column).__name__}")
        if not isinstance(name, str):
            raise TypeError(f"PdmReward(name: str): expected str, got {type(name).__name__}")
        if isinstance(failure, bool) or not isinstance(failure, (int, float)):
            raise TypeError(f"PdmReward(failure: float): expected float, got {type(failure).__name__}")
        if scorer is not None and not isinstance(scorer, Scorer):
            raise TypeError(f"PdmReward(scorer: Scorer | None): expected a focusdrive.pdm.Scorer, got "
                            f"{type(scorer).__name__}")
        expected = "expected a dict token -> focusdrive.pdm.Scene or an iterable of Scenes"
        if isinstance(scenes, (str, bytes)) or not isinstance(scenes, Iterable):
            raise TypeError(f"PdmReward(scenes): {expected}, got {type(scenes).__name__}")
        items = list(scenes.values()) if isinstance(scenes, Mapping) else list(scenes)
        for i, s in enumerate(items):
            if not isinstance(s, Scene):
                raise TypeError(f"PdmReward(scenes): {expected}; item {i} is {type(s).__name__}")
        self.scenes: Dict[str, Scene] = dict(scenes) if isinstance(scenes, Mapping) else {s.token: s for s in items}
        self.scorer = scorer if scorer is not None else Scorer("v2")
        self.token_column = token_column
        self.column = column
        self.failure = float(failure)
        self.interval = interval
        self.horizon = horizon
        # Checks column and sampling now, before any training step.
        self.scorer.rewards([], [], column=column, failure=self.failure, interval=interval, horizon=horizon)
        self.__name__ = name  # TRL logs each reward under its function's name

    def __call__(self, completions: Sequence[Any], **columns: Any) -> List[float]:
        """The rewards of ``completions`` (strings or lists of chat messages), one float each; ``columns`` are the
        dataset columns TRL passes (``prompts`` and the rest), of which ``token_column`` is read."""
        if self.token_column not in columns:
            raise KeyError(f"reward needs the dataset column `{self.token_column}` (the scene token of each prompt)")
        tokens = list(columns[self.token_column])
        if len(tokens) != len(completions):
            raise ValueError(f"{len(completions)} completions for {len(tokens)} tokens")
        missing = sorted({t for t in tokens if t not in self.scenes})
        if missing:
            raise KeyError(f"no PDM scene for token(s) {', '.join(map(str, missing[:5]))}")
        texts = [completion_text(c, i) for i, c in enumerate(completions)]
        rewards = self.scorer.rewards([self.scenes[t] for t in tokens], texts, column=self.column,
                                      failure=self.failure, interval=self.interval, horizon=self.horizon)
        return [float(r) for r in rewards]
