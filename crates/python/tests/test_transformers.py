"""The exported model as a transformers and PyTorch user meets it: ``RUN/model`` of a tiny planner (``focusdrive
plan warmup --model tiny``) loads in transformers as it is — its chat template renders the prompt ``focusdrive chat``
builds and greedy ``generate`` gives ``focusdrive chat --temperature 0``'s tokens — and ``focusdrive.torch`` loads its
PaDT projector (checked on the golden PaDT fixture of ``tools/golden/padt.py``).

Needs torch and transformers (``crates/python/run-tests.sh`` runs this file in its ``target/py/hf`` environment) and
the ``focusdrive`` binary (``FOCUSDRIVE_BIN``, default ``target/debug/focusdrive``); skips, saying which is missing,
elsewhere.
"""

import json
import os
import subprocess

import numpy as np
import pytest

from conftest import REPO

torch = pytest.importorskip("torch", reason="torch is not installed (run-tests.sh runs this in target/py/hf)")
transformers = pytest.importorskip("transformers", reason="transformers is not installed")

from focusdrive.torch import HEAD_PREFIXES, PROJECTOR_KEYS, VisualProjector, head_state_dict, reference_logits  # noqa: E402

BIN = os.environ.get("FOCUSDRIVE_BIN", str(REPO / "target/debug/focusdrive"))
IMAGE = REPO / "crates/model/tests/fixtures/qwen3vl-tiny/images/main.png"
PROMPT = "Plan the next 4 seconds."
NEW_TOKENS = 12


def focusdrive(*args):
    out = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return out.stdout


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    if not os.access(BIN, os.X_OK):
        pytest.skip(f"skipping: no focusdrive binary at {BIN} (cargo build -p focusdrive-cli, or set FOCUSDRIVE_BIN)")
    tmp = tmp_path_factory.mktemp("export")
    world = tmp / "world"
    focusdrive("world", "generate", "--scenes", "6", "--seed", "3", "--out", world, "--width", "256", "--height", "144")
    run = tmp / "run"
    focusdrive("plan", "warmup", "--data", world, "--model", "tiny", "--out", run, "--steps", "1", "--batch-size", "1",
               "--grad-accum", "1", "--warmup-steps", "1", "--lr", "1e-3", "--eval-split", "none")
    return run / "model"


def test_the_export_carries_the_chat_template(exported):
    assert (exported / "chat_template.jinja").is_file()
    assert not (exported.parent / "base" / "chat_template.jinja").exists(), "the tiny base has none of its own"
    processor = transformers.AutoProcessor.from_pretrained(exported)
    messages = [{"role": "user", "content": [{"type": "image"}, {"type": "text", "text": PROMPT}]}]
    text = processor.apply_chat_template(messages, add_generation_prompt=True, tokenize=False)
    assert text == ("<|im_start|>user\n<|vision_start|><|image_pad|><|vision_end|>" + PROMPT
                    + "<|im_end|>\n<|im_start|>assistant\n")


def test_greedy_generate_in_transformers_equals_focusdrive_chat(exported):
    from PIL import Image

    ours = json.loads(focusdrive("chat", "--model", exported, "--image", IMAGE, "--prompt", PROMPT, "--json",
                                 "--temperature", "0", "--max-new-tokens", NEW_TOKENS))
    processor = transformers.AutoProcessor.from_pretrained(exported)
    model = transformers.Qwen3VLForConditionalGeneration.from_pretrained(exported, dtype=torch.float32).eval()
    messages = [{"role": "user", "content": [{"type": "image"}, {"type": "text", "text": PROMPT}]}]
    text = processor.apply_chat_template(messages, add_generation_prompt=True, tokenize=False)
    inputs = processor(text=[text], images=[Image.open(IMAGE).convert("RGB")], return_tensors="pt")
    assert inputs["input_ids"].shape[1] == ours["prompt_tokens"]
    with torch.no_grad():
        out = model.generate(**inputs, max_new_tokens=NEW_TOKENS, do_sample=False)
    theirs = out[0, inputs["input_ids"].shape[1]:].tolist()
    mine = [t["id"] for t in ours["tokens"]]
    assert theirs[: len(mine)] == mine and len(mine) >= 1, (theirs, mine)


def test_the_projector_loads_in_pytorch_and_survives_only_outside_save_pretrained(exported, tmp_path):
    desc = json.loads((exported / "focusdrive.json").read_text())
    projector = VisualProjector.from_pretrained(exported)
    heads = head_state_dict(exported)
    assert set(PROJECTOR_KEYS) <= set(heads) and all(k.startswith(HEAD_PREFIXES) for k in heads)
    assert projector.vis_proj[0].weight.shape[0] == desc["padt"]["rank"]
    assert projector.vis_norm.eps == desc["padt"]["ln_eps"]
    for k, v in projector.state_dict().items():
        assert torch.equal(v, heads[k]), k
    model = transformers.Qwen3VLForConditionalGeneration.from_pretrained(exported)
    model.save_pretrained(tmp_path / "resaved")
    from safetensors.torch import load_file

    resaved = {}
    for f in (tmp_path / "resaved").glob("*.safetensors"):
        resaved.update(load_file(str(f)))
    assert not any(k.startswith(HEAD_PREFIXES) for k in resaved), "transformers keeps no FocusDrive head"


def test_the_projector_reproduces_the_padt_golden_fixture():
    from safetensors.torch import load_file

    g = load_file(str(REPO / "crates/model/tests/fixtures/padt/golden.safetensors"))
    w = load_file(str(REPO / "crates/model/tests/fixtures/qwen3vl-tiny/model/model.safetensors"))[
        "model.language_model.embed_tokens.weight"]
    rank, hidden = g["vis_proj.0.weight"].shape
    projector = VisualProjector(hidden, rank)
    projector.load_state_dict({k: g[k] for k in PROJECTOR_KEYS})
    with torch.no_grad():
        protos = projector(g["e"])
        logits = reference_logits(g["hidden"], w, protos)
    np.testing.assert_allclose(protos.numpy(), g["prototypes"].numpy(), rtol=0, atol=1e-5)
    np.testing.assert_allclose(logits.numpy(), g["logits"].numpy(), rtol=0, atol=1e-4)
    assert logits.shape[-1] == w.shape[0] + g["e"].shape[0]
