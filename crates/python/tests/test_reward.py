"""The GRPO reward and the answer parser: the Rust parser's fixture table, golden PDM scores through completions,
and 0 for garbage."""


import numpy as np
import pytest

from conftest import PDM_FIXTURES, REPO, jsonl
from focusdrive import pdm
from focusdrive.format import parse_planning
from focusdrive.navsim import PdmReward

MESSAGES = {"MissingAnswer": "completion has no `<answer>` span", "NoWaypoint": "holds no complete `[x, y, heading]` waypoint"}


def test_parser_cases_of_the_rust_fixture_table():
    cases = jsonl(REPO / "crates/format/tests/fixtures/completions/cases.jsonl")
    for case in cases:
        if "error" in case:
            with pytest.raises(ValueError, match=MESSAGES[case["error"]].replace("[", r"\[").replace("]", r"\]")):
                parse_planning(case["text"])
            continue
        p = parse_planning(case["text"])
        assert p["read"] == case["read"], case["name"]
        assert p["waypoints"].shape == (8, 3)
        assert list(p["waypoints"][7]) == case["last"], case["name"]
        assert p["plan"] == case["plan"], case["name"]
        focus = p["focus"]
        assert (focus or {}).get("description") == case["description"], case["name"]
        assert (focus or {}).get("reference") == case["reference"], case["name"]
    assert len(cases) == 9


def answer(poses, think="<think><plan>Ego should keep speed and go straight.</plan></think>\n"):
    # repr() prints the shortest text that reads back to the same float: the parser then reads the poses exactly.
    return think + "<answer>" + ", ".join(f"[{x!r}, {y!r}, {h!r}]" for x, y, h in poses) + "</answer>"


@pytest.fixture(scope="module")
def cases():
    return [c for c in jsonl(PDM_FIXTURES / "public_subset.jsonl") if len(c["trajectory"]["poses"]) == 8]


@pytest.fixture(scope="module")
def scenes(cases):
    return {c["scene"]["token"]: pdm.Scene(c["scene"]) for c in cases}


def test_rewards_are_the_golden_scores_of_the_parsed_answers(cases, scenes):
    reward = PdmReward(scenes)
    assert reward.__name__ == "pdm_reward"
    completions = [answer(c["trajectory"]["poses"]) for c in cases]
    tokens = [c["scene"]["token"] for c in cases]
    got = reward(completions=completions, prompts=["p"] * len(cases), token=tokens, extra=[1] * len(cases))
    for r, c in zip(got, cases):
        assert abs(r - c["expected"]["v2"]["epdms"]) <= 1e-9, c["id"]
    v1 = PdmReward(list(scenes.values()), pdm.Scorer("v1"))(completions, token=tokens)
    for r, c in zip(v1, cases):
        assert abs(r - c["expected"]["v1"]["pdms"]) <= 1e-9, c["id"]
    ttc = PdmReward(scenes, column="ttc")(completions, token=tokens)
    assert ttc == [c["expected"]["v2"]["ttc"] for c in cases]
    chat = [[{"role": "assistant", "content": t}] for t in completions]
    assert reward(chat, token=tokens) == got


def test_incomplete_answers_are_padded_with_the_last_waypoint(cases, scenes):
    c = cases[0]
    scene = scenes[c["scene"]["token"]]
    poses = c["trajectory"]["poses"][:3]
    text = answer(poses)[:-len("</answer>")] + ", [9.0, 1."  # cut inside the fourth group
    padded = np.array(poses + [poses[-1]] * 5)
    want = pdm.Scorer("v2").score(scene, padded)["epdms"]
    assert PdmReward({scene.token: scene})([text], token=[scene.token]) == [want]


@pytest.mark.parametrize(
    "text",
    ["", "no answer here", "<answer></answer>", "<answer>[nan, 1, 2]</answer>", "<answer>[1, 2]</answer>",
     "<answer>[inf, 0, 0]</answer>", "<think><plan>stop</plan></think>", "\x00\xff" * 50, "<answer>" + "[" * 1000],
)
def test_garbage_completions_get_zero(cases, scenes, text):
    token = cases[0]["scene"]["token"]
    assert PdmReward(scenes)([text], token=[token]) == [0.0]
    assert PdmReward(scenes, failure=-1.0)([text], token=[token]) == [-1.0]


def test_reward_misuse_raises(cases, scenes):
    reward = PdmReward(scenes)
    with pytest.raises(KeyError, match="needs the dataset column `token`"):
        reward(["x"], prompts=["p"])
    with pytest.raises(KeyError, match="no PDM scene for token"):
        reward(["x"], token=["nope"])
    with pytest.raises(ValueError, match="2 completions for 1 tokens"):
        reward(["x", "y"], token=[cases[0]["scene"]["token"]])
    with pytest.raises(TypeError, match="expected a string or a list of chat messages"):
        reward([42], token=[cases[0]["scene"]["token"]])
    with pytest.raises(ValueError, match="column: `pdms` is not a v2 column"):
        PdmReward(scenes, column="pdms")(["x"], token=[cases[0]["scene"]["token"]])
