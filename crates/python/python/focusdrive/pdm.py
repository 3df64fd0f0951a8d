"""NAVSIM's PDM scorer: PDMS (v1.1) and EPDMS (v2, with the navsim #151 fix), exact to upstream.

A scene (our PDM scene format, `pdm-scene-format.md`: what NAVSIM's metric cache holds for one token, as
plain JSON) is validated and prepared once; a `Scorer` then scores one trajectory, a GRPO group of
proposals or a batch of scenes in parallel, with the GIL released::

    import numpy as np
    from focusdrive import pdm

    scenes = pdm.read_scenes("pdm_scenes.jsonl")          # or pdm.Scene(scene_dict)
    scorer = pdm.Scorer("v2")                              # human filter on, as NAVSIM's default config
    group = np.zeros((16, 8, 3)); group[:, :, 0] = np.arange(1, 9) * 4.0  # 16 proposals x 8 poses
    scores = scorer.score_group(scenes[0], group)          # {"nc": array(16), ..., "epdms": array(16)}
    batch = scorer.score_batch(scenes, pdm.read_trajectories("trajectories.jsonl"))
    print(batch.table())                                   # the table `focusdrive pdm score` prints

Poses are ego-frame rear-axle ``[x, y, heading]`` (m, rad). Every scoring call takes their sampling as NAVSIM's
``Trajectory`` carries it (``TrajectorySampling(time_horizon, interval_length)``): ``interval`` (s between poses,
the first one interval after t0; default 0.5) and ``horizon`` (s the poses span; default 4.0, so 8 poses; ``None``
takes any number, as NAVSIM's ``pdm_score`` does). The poses are resampled to the scorer's 41 states at 0.1 s with
NAVSIM's own interpolation (``transform_trajectory`` + ``get_trajectory_as_array``: linear, the last pose held past
the end); a trajectory whose length does not fit its sampling raises ``ValueError`` naming both, e.g. 10 Hz poses
need ``interval=0.1``::

    scorer.score(scenes[0], poses_10hz, interval=0.1)                # 40 poses over 4 s
    scorer.score(scenes[0], short_poses, horizon=None)               # any length, the last pose held

Missing values: a number that does not exist (EC of a frame without a previous one, every column of a failed
row) is NaN in every return (dicts, arrays, ``Batch.rows()``, ``summary_dict()``), as in NAVSIM's score
dataframe; ``None`` only stands for an absent object (``details["human"]`` without a logged human).

Bad input raises ``ValueError`` (a malformed scene dict names the key path as written, e.g.
``scene["frames"][3]["objects"][0]["type"]``; a JSON line names its field and column as the CLI does) or
``TypeError`` naming the argument and the type expected (``Scorer(version: str): expected str, got int``).
"""

from ._focusdrive import Batch, Scene, Scorer, read_scenes, read_trajectories

__all__ = ["Batch", "Scene", "Scorer", "read_scenes", "read_trajectories"]
