"""Golden cases for trajectory sampling: upstream NAVSIM v2 scores of trajectories at 10 Hz, 4 Hz and 2 Hz.

Run (from the repository root, in the upstream harness's environment, ../shared/navsim-upstream/README.md):
    VENV=target/py/upstream ../shared/navsim-upstream/setup.sh
    target/py/upstream/bin/python tools/golden/pdm_sampling.py      (NAVSIM_UPSTREAM=DIR: the harness elsewhere)
Writes crates/pdm/tests/fixtures/pdm/sampling.jsonl: for every scene of the fixture subset
(crates/pdm/tests/fixtures/pdm/public_subset.jsonl, scenes referred to by token) a few trajectories with
their sampling, each scored by upstream `pdm_score` + the one-stage aggregation (EPDMS, human filter on)
exactly as the harness does, except that the submitted `Trajectory` carries
`TrajectorySampling(num_poses=len(poses), interval_length=interval)` instead of the harness's fixed 0.5 s.
Each line: {"id", "token", "interval", "poses", "expected": {"v2": {nc, ..., epdms}}, "ref": the 41 reference
poses `get_trajectory_as_array(transform_trajectory(...))` gives the tracker}.

Trajectories (ego frame): PDM-Closed's own 10 Hz poses 1..40 (40 poses at 0.1 s); the logged human's 8 poses
linearly resampled to 10 Hz and 4 Hz (where the scene has a human); the fixture's 8-pose
trajectory at 2 Hz as it is, linearly resampled to 10 Hz (40 at 0.1 s) and 4 Hz (16 at 0.25 s), and
extended to 6 s at 2 Hz (12 poses, the last step repeated).
"""
import json
import math
import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
HARNESS = pathlib.Path(os.environ.get("NAVSIM_UPSTREAM", ROOT.parent / "shared" / "navsim-upstream"))
SUBSET = ROOT / "crates/pdm/tests/fixtures/pdm/public_subset.jsonl"
OUT = ROOT / "crates/pdm/tests/fixtures/pdm/sampling.jsonl"

sys.path.insert(0, str(HARNESS))
import harness  # noqa: E402


class Sampled(harness.Upstream):
    """The harness with the submitted trajectory's interval as a parameter."""

    interval = 0.5

    def build(self, scene, poses):
        U, np = self.U, self.np
        arr = np.array(poses, dtype=np.float64).reshape(-1, 3)
        sampling = U["TrajectorySampling"](num_poses=len(arr), interval_length=self.interval)
        return self.metric_cache(scene), U["Trajectory"](arr, sampling)


def ego_frame(origin, pose):
    dx, dy = pose[0] - origin[0], pose[1] - origin[1]
    c, s = math.cos(origin[2]), math.sin(origin[2])
    return [c * dx + s * dy, -s * dx + c * dy, pose[2] - origin[2]]


def resample(poses, interval, new_interval, n_new):
    """Linear in x, y and heading over t = interval·(k+1), from the origin pose at t = 0."""
    ts = [0.0] + [interval * (k + 1) for k in range(len(poses))]
    ps = [[0.0, 0.0, 0.0]] + [list(p) for p in poses]
    out = []
    for k in range(n_new):
        t = new_interval * (k + 1)
        j = min(max(1, next((i for i, x in enumerate(ts) if x >= t - 1e-12), len(ts) - 1)), len(ts) - 1)
        w = (t - ts[j - 1]) / (ts[j] - ts[j - 1])
        out.append([ps[j - 1][i] + w * (ps[j][i] - ps[j - 1][i]) for i in range(3)])
    return out


def trajectories(case):
    scene = case["scene"]
    e = scene["ego"]
    origin = [e["x"], e["y"], e["heading"]]
    out = [("pdm_closed_10hz", 0.1, [ego_frame(origin, p) for p in scene["pdm_closed"][1:41]])]
    human = scene.get("human")
    if human:
        out += [("human_10hz", 0.1, resample(human, 0.5, 0.1, 40)), ("human_4hz", 0.25, resample(human, 0.5, 0.25, 16))]
    poses = case["trajectory"]["poses"]
    if len(poses) == 8:
        last = [poses[-1][i] + 4 * (poses[-1][i] - poses[-2][i]) for i in range(3)]
        out += [
            ("golden_2hz", 0.5, poses),
            ("golden_10hz", 0.1, resample(poses, 0.5, 0.1, 40)),
            ("golden_4hz", 0.25, resample(poses, 0.5, 0.25, 16)),
            ("golden_2hz_6s", 0.5, poses + resample(poses + [last], 0.5, 0.5, 12)[8:]),
        ]
    return out


def main():
    up = Sampled("v2")
    np = up.np
    from navsim.evaluate.pdm_score import get_trajectory_as_array, transform_trajectory

    cases = [json.loads(line) for line in SUBSET.read_text().splitlines() if line.strip()]
    lines = []
    for case in cases:
        token = case["scene"]["token"]
        for name, interval, poses in trajectories(case):
            up.interval = interval
            values, _ = up.score_units([(token, case["scene"], poses)])
            mc, traj = up.build(case["scene"], poses)
            ref = get_trajectory_as_array(transform_trajectory(traj, mc.ego_state), up.sampling,
                                          mc.ego_state.time_point)[:, :3]
            lines.append({
                "id": f"{case['id']}-{name}", "token": token, "interval": interval,
                "poses": [[float(v) for v in p] for p in poses],
                "expected": {"v2": values[token]},
                "ref": np.asarray(ref, dtype=np.float64).tolist(),
            })
            print(lines[-1]["id"], values[token]["epdms"], flush=True)
    tmp = OUT.with_suffix(".jsonl.tmp")
    tmp.write_text("".join(json.dumps(line) + "\n" for line in lines))
    tmp.replace(OUT)
    print(f"wrote {len(lines)} cases to {OUT.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
