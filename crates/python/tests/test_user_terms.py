"""The package as NAVSIM and TRL users meet it: trajectory sampling (against upstream at 10, 4 and 2 Hz), one
missing-value convention (NaN), errors in the user's terms, conversational completions and the reward's EC."""

import math

import numpy as np
import pytest

from conftest import PDM_FIXTURES, jsonl
from focusdrive import metrics, pdm
from focusdrive.format import parse_planning
from focusdrive.navsim import PdmReward, completion_text

V2 = ["nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "ec", "epdms"]


@pytest.fixture(scope="module")
def cases():
    return jsonl(PDM_FIXTURES / "public_subset.jsonl")


@pytest.fixture(scope="module")
def scenes(cases):
    return {c["scene"]["token"]: pdm.Scene(c["scene"]) for c in cases}


@pytest.fixture(scope="module")
def eight(cases):
    """A case whose trajectory has NAVSIM's 8 poses and scores well (golden EPDMS > 0.5): its scene and poses."""
    c = next(c for c in cases if len(c["trajectory"]["poses"]) == 8 and c["expected"]["v2"]["epdms"] > 0.5)
    return pdm.Scene(c["scene"]), np.array(c["trajectory"]["poses"])


def answer(poses):
    return "<think><plan>Keep going.</plan></think>\n<answer>" + ", ".join(
        f"[{float(x)!r}, {float(y)!r}, {float(h)!r}]" for x, y, h in poses) + "</answer>"


# ------------------------------------------------------------------ sampling
def test_sampled_trajectories_score_as_upstream(scenes):
    """tools/golden/pdm_sampling.py: upstream `pdm_score` with each trajectory's own TrajectorySampling."""
    scorer = pdm.Scorer("v2")
    golden = jsonl(PDM_FIXTURES / "sampling.jsonl")
    seen = set()
    for c in golden:
        scene, poses, interval = scenes[c["token"]], np.array(c["poses"]), c["interval"]
        seen.add(interval)
        r = scorer.score(scene, poses, interval=interval, horizon=len(poses) * interval, details=True)
        for m in V2:
            want = c["expected"]["v2"][m]
            if want is None:
                assert math.isnan(r[m]), (c["id"], m)
            else:
                assert abs(r[m] - want) <= (1e-9 if m in ("ep", "epdms") else 0.0), (c["id"], m, r[m], want)
        np.testing.assert_allclose(r["reference"], np.array(c["ref"]), rtol=0, atol=1e-9)
        group = scorer.score_group(scene, poses[None], interval=interval, horizon=None)
        assert group["epdms"][0] == r["epdms"], c["id"]
    assert seen == {0.1, 0.25, 0.5} and len(golden) == 43
    ten = [c for c in golden if c["id"].endswith("human_10hz")]
    batch = scorer.score_batch([scenes[c["token"]] for c in ten], [np.array(c["poses"]) for c in ten], interval=0.1)
    for row, c in zip(batch.rows(), ten):
        assert abs(row["epdms"] - c["expected"]["v2"]["epdms"]) <= 1e-9, c["id"]


def test_a_length_that_does_not_fit_the_sampling_is_refused_naming_both(eight):
    scene, poses = eight
    scorer = pdm.Scorer("v2")
    with pytest.raises(ValueError, match=r"the trajectory has 7 poses \(3.5 s at 0.5 s\), but its sampling "
                                         r"\(0.5 s interval, 4 s horizon\) says 8 poses"):
        scorer.score(scene, poses[:7])
    tenhz = np.repeat(poses, 5, axis=0)
    with pytest.raises(ValueError, match=r"40 poses \(20 s at 0.5 s\).*says 8 poses.*interval 0.1 for 10 Hz"):
        scorer.score(scene, tenhz)
    assert not math.isnan(scorer.score(scene, tenhz, interval=0.1)["epdms"])
    with pytest.raises(ValueError, match=r"^proposals: the trajectory has 40 poses"):
        scorer.score_group(scene, tenhz[None])
    with pytest.raises(ValueError, match=rf"^token `{scene.token}`: the trajectory has 7 poses"):
        scorer.score_batch([scene], [poses[:7]])
    # horizon=None: any length, as upstream pdm_score takes it (the last pose held past its end).
    assert scorer.score(scene, poses[:7], horizon=None)["hc"] in (0.0, 1.0)
    with pytest.raises(ValueError, match=r"^interval=0.0, horizon=4.0: interval 0 s: expected a positive number"):
        scorer.score(scene, poses, interval=0)
    with pytest.raises(ValueError, match=r"horizon 4 s: expected a positive whole multiple of the interval 0.3 s"):
        scorer.score(scene, poses, interval=0.3)
    with pytest.raises(TypeError, match=r"^interval: float: expected float, got str"):
        scorer.score(scene, poses, interval="0.5")
    with pytest.raises(TypeError, match=r"^horizon: float \| None: expected float, got str"):
        scorer.score_batch([scene], [poses], horizon="4")


def test_the_reward_takes_the_waypoints_sampling(eight):
    scene, poses = eight
    with pytest.raises(ValueError, match=r"the answer parser's 8 waypoints: the trajectory has 8 poses \(0.8 s at "
                                         r"0.1 s\).*says 40 poses"):
        PdmReward([scene], interval=0.1)
    slow = PdmReward([scene], interval=1.0, horizon=8.0)
    want = pdm.Scorer("v2").score(scene, poses, interval=1.0, horizon=8.0)["epdms"]
    assert slow([answer(poses)], token=[scene.token]) == [want]
    assert PdmReward([scene])([answer(poses)], token=[scene.token]) == [pdm.Scorer().score(scene, poses)["epdms"]]


# ------------------------------------------------------------------ missing values
def test_a_missing_number_is_nan_in_every_return(cases, scenes, eight):
    scene, poses = eight
    scorer = pdm.Scorer("v2")
    one = scorer.score(scene, poses, details=True)
    assert math.isnan(one["ec"])
    assert math.isnan(scorer.score_group(scene, poses[None])["ec"][0])
    batch = scorer.score_batch([scene, scenes[cases[2]["scene"]["token"]]], [poses, None])
    good, failed = batch.rows()
    assert good["valid"] and math.isnan(good["ec"])
    assert not failed["valid"] and all(math.isnan(failed[m]) for m in V2) and failed["error"]
    assert math.isnan(batch.column("ec")[0]) and math.isnan(batch.column("epdms")[1])
    assert math.isnan(batch.summary_dict()["means"]["ec"])
    # None stands for an absent object only: a synthetic scene has no logged human.
    synthetic = next(c for c in cases if c["scene"]["human"] is None and len(c["trajectory"]["poses"]) == 8)
    r = scorer.score(pdm.Scene(synthetic["scene"]), np.array(synthetic["trajectory"]["poses"]), details=True)
    assert r["human"] is None


# ------------------------------------------------------------------ errors in the user's terms
def test_wrong_types_name_the_argument_and_the_type(eight, tmp_path):
    scene, poses = eight
    scorer = pdm.Scorer()
    for call, message in [
        (lambda: pdm.Scorer(2), r"^Scorer\(version: str\): expected str, got int"),
        (lambda: pdm.Scorer(human_filter="yes"), r"^Scorer\(human_filter: bool\): expected bool, got str"),
        (lambda: pdm.Scorer(pre_151=1), r"^Scorer\(pre_151: bool\): expected bool, got int"),
        (lambda: scorer.score({"token": "x"}, poses), r"^scene: Scene: expected a focusdrive.pdm.Scene .*got dict"),
        (lambda: scorer.score(scene, poses, details="no"), r"^Scorer.score\(details: bool\): expected bool, got str"),
        (lambda: scorer.score_batch("ab", []), r"^scenes: Sequence\[Scene\]: expected a sequence, got str"),
        (lambda: scorer.score_batch([scene, 3], [poses, poses]), r"^scenes: Sequence\[Scene\]: item 1 is int"),
        (lambda: scorer.rewards([scene], [3]), r"^completions: Sequence\[str\]: item 0: expected str, got int"),
        (lambda: scorer.rewards([scene], ["x"], failure="0"), r"^Scorer.rewards\(failure: float\): expected float"),
        (lambda: scorer.score_batch([scene], [poses]).column(3), r"^Batch.column\(name: str\): expected str, got int"),
        (lambda: parse_planning(5), r"^parse_planning\(text: str\): expected str, got int"),
        (lambda: metrics.auc_b(np.ones((4, 4)), np.ones((4, 4)), seed=1.5), r"^seed: int: expected int, got float"),
        (lambda: metrics.sim(np.ones((4, 4)), np.ones((4, 4)), variant=3), r"^variant: str: expected str, got int"),
        (lambda: metrics.read_map(tmp_path / "x.png", size="big"), r"^size: tuple\[int, int\] \| None: expected"),
        (lambda: PdmReward([scene], failure="0"), r"^PdmReward\(failure: float\): expected float, got str"),
        (lambda: PdmReward([object()]), r"^PdmReward\(scenes\): expected .*; item 0 is object"),
    ]:
        with pytest.raises(TypeError, match=message):
            call()


def test_out_of_range_integers_are_value_errors_naming_the_argument():
    p, g = np.random.default_rng(0).random((8, 8)), np.eye(8)
    for kwargs, message in [
        (dict(seed=-1), r"^seed: int: expected an integer in \[0, 4294967295\], got -1"),
        (dict(seed=2**40), r"^seed: int: expected an integer in \[0, 4294967295\], got 1099511627776"),
        (dict(splits=0), r"^splits: int: expected an integer in \[1, 1000000\], got 0"),
    ]:
        with pytest.raises(ValueError, match=message):
            metrics.auc_b(p, g, **kwargs)
        with pytest.raises(ValueError, match=message):
            metrics.evaluate(p, g, **kwargs)
    with pytest.raises(ValueError, match=r"^size: width: expected an integer in \[1, 1048576\], got 0"):
        metrics.read_map("x.png", size=(0, 4))
    assert metrics.auc_b(p, g, seed=np.uint32(3)) == metrics.auc_b(p, g, seed=3)


# ------------------------------------------------------------------ conversational completions
def test_conversational_completions_read_the_assistants_text(eight):
    scene, poses = eight
    reward = PdmReward([scene])
    text = answer(poses)
    want = reward([text], token=[scene.token])
    assert want[0] > 0.0
    cut = text.index("<answer>") + 20  # a part boundary inside <answer>
    parts = [{"type": "text", "text": text[:cut]}, {"type": "image"}, {"type": "text", "text": text[cut:]}]
    for completion in [
        [{"role": "assistant", "content": parts}],
        [{"role": "assistant", "content": text}, {"role": "user", "content": "thanks"}],
        [{"role": "assistant", "content": "<answer>[0, 0, 0]</answer>"}, {"role": "assistant", "content": text}],
    ]:
        assert completion_text(completion) == text
        assert reward([completion], token=[scene.token]) == want
    assert reward([[{"role": "assistant", "content": None}]], token=[scene.token]) == [0.0]
    with pytest.raises(ValueError, match=r"^completions\[1\]: an empty list of messages; expected a string or a "
                                         r"list of chat messages holding the assistant's reply"):
        reward([text, []], token=[scene.token] * 2)
    with pytest.raises(ValueError, match=r"^completions\[0\]: no `assistant` message \(roles: user\)"):
        reward([[{"role": "user", "content": text}]], token=[scene.token])
    with pytest.raises(TypeError, match=r"^completions\[0\]\[0\]: expected a message dict"):
        reward([["just text"]], token=[scene.token])
    with pytest.raises(TypeError, match=r"^completions\[0\]: expected a string or a list of chat messages, got int"):
        reward([42], token=[scene.token])


# ------------------------------------------------------------------ the reward and EC
def test_the_reward_leaves_ec_out_and_differs_from_pdm_score_by_at_most_an_eighth():
    """EC needs the previous frame's chosen trajectory, which a completion has not: the reward is the frame's
    EPDMS without EC (`Scorer.score`), while `pdm score` on consecutive log frames adds EC (weight 2 of 16)."""
    scorer = pdm.Scorer("v2")
    diffs = []
    for c in jsonl(PDM_FIXTURES / "ec_subset.jsonl"):
        prev, cur = pdm.Scene(c["prev"]["scene"]), pdm.Scene(c["cur"]["scene"])
        poses = {k: np.array(c[k]["trajectory"]["poses"]) for k in ("prev", "cur")}
        row = scorer.score_batch([prev, cur], [poses["prev"], poses["cur"]], horizon=None).rows()[1]
        assert abs(row["epdms"] - c["expected"]["v2_cur"]["epdms"]) <= 1e-9  # what `pdm score` reports
        if len(poses["cur"]) != 8:
            continue
        got = PdmReward([cur])([answer(poses["cur"])], token=[cur.token])[0]
        alone = scorer.score(cur, poses["cur"])
        assert got == alone["epdms"] and math.isnan(alone["ec"])
        mult = row["nc"] * row["dac"] * row["ddc"] * row["tlc"]
        s = 5 * row["ep"] + 5 * row["ttc"] + 2 * row["lk"] + 2 * row["hc"]
        assert abs((got - row["epdms"]) - mult * (s / 14 - (s + 2 * row["ec"]) / 16)) <= 1e-12
        diffs.append(got - row["epdms"])
    assert diffs and all(abs(d) <= 0.125 for d in diffs)
    assert any(d != 0 for d in diffs), diffs
    with pytest.raises(ValueError, match=r"^column: `ec` \(extended comfort\) compares a frame's trajectory"):
        PdmReward([cur], column="ec")
    assert "EC is left out" in PdmReward.__doc__ and "0.125" in PdmReward.__doc__
