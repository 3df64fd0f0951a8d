"""Side-by-side check and benchmark of one FocusDrive gaze training step: Rust vs PyTorch.

Run (from the repository root), after the Rust example wrote DIR:
    target/release/focusdrive world generate --scenes 10 --out /tmp/world
    RAYON_NUM_THREADS=1 cargo run --release -p focusdrive-train --example gaze_step -- \
        --data /tmp/world/w3da --out /tmp/gaze-step --steps 10
    .venv/bin/python tools/bench/gaze_step.py /tmp/gaze-step --threads 1 --steps 10
Exits 1 when a loss term or gradient norm differs from Rust's by more than --tol (relative).

Reads DIR/gaze_model (a Hugging Face Qwen3-VL directory + focusdrive.json; its safetensors also
hold the PaDT projector `vis_norm.*`, `vis_proj.{0,1}.weight` and the adapter `gaze_adapter.*`)
and DIR/step.{json,safetensors} (ids, pixel_values, grid, targets, t*, ground truth, Rust's loss
terms, gradient norms and step times). Recomputes, in float32 with eager attention:
    e, deepstack = Qwen3VLModel.get_image_features(pixel_values, grid)      (transformers)
    P      = LN(e) + W_up W_down LN(e)                                       (PaDT projector)
    x      = embed(ids); x[<|image_pad|>] = e; x[id = V + k] = P[k]          (PaDT input side)
    h      = Qwen3VLTextModel(x, M-RoPE from get_rope_index, deepstack)       (transformers)
    lm     = sum_t CE([W h_t ; P h_t], y_t) / (T + 1e-4)                      (PaDT SFT loss)
    z      = P h[t*];  bce, kl = gaze_loss(adapter(z))                        (tools/golden/gaze_adapter.py)
    total  = lm + gaze_weight * (bce + kl_weight * kl)
The embedding/scatter/deepstack steps are those of transformers' Qwen3VLModel.forward, done here
by hand because that forward cannot embed reference ids (>= V) as prototypes.
Then times forward + backward over --steps runs (median, ms) with torch.set_num_threads(--threads)
and prints both sides' timings and their ratio.
"""
import json
import pathlib
import sys
import time

import torch
import torch.nn.functional as F
from safetensors.torch import load_file
from transformers import Qwen3VLForConditionalGeneration

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools" / "golden"))
from gaze_adapter import GazeAdapter, gaze_loss  # noqa: E402
from planner import Projector, hidden  # noqa: E402
from step_dump import open_dump  # noqa: E402


def sub_state(tensors, prefix):
    return {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}


def load(dir_):
    model_dir = dir_ / "gaze_model"
    fd = json.loads((model_dir / "focusdrive.json").read_text())
    model, info = Qwen3VLForConditionalGeneration.from_pretrained(
        model_dir, dtype=torch.float32, attn_implementation="eager", output_loading_info=True
    )
    if info["missing_keys"]:
        sys.exit(f"transformers is missing {sorted(info['missing_keys'])}")
    model.train()
    tensors = load_file(model_dir / "model.safetensors")
    d = model.config.text_config.hidden_size
    proj = Projector(d, fd["padt"]["rank"], fd["padt"]["ln_eps"])
    proj.load_state_dict({k: v for k, v in tensors.items() if k.startswith("vis_")})
    adapter = GazeAdapter(fd["gaze_adapter"]["channels"])
    adapter.load_state_dict(sub_state(tensors, "gaze_adapter."))
    return model, proj, adapter, fd


def loss_terms(model, proj, adapter, fd, step, tensors):
    v = step["vrt_base"]
    grid = torch.tensor([step["grid"]])
    # 1–3. Vision tower, input embeddings (text, image rows, reference rows P[k]), M-RoPE and the decoder.
    h, protos = hidden(model, proj, tensors["ids"].long().tolist(), tensors["pixel_values"], grid, v)
    # 4. PaDT LM loss over text ∪ the image's own references.
    pos = torch.tensor(step["target_positions"])
    tgt = torch.tensor(step["target_ids"])
    logits = h[pos] @ torch.cat([model.lm_head.weight, protos]).T
    lm = F.cross_entropy(logits, tgt, reduction="sum") / (len(step["target_ids"]) + 1e-4)
    # 5. Gaze readout and loss.
    z = h[step["t_star"]][None] @ protos.T
    out_size = fd["gaze_adapter"]["out_size"]
    g_logits = adapter(z, tuple(step["cells"]), out_size)
    bce, kl = gaze_loss(g_logits, tensors["gaze"])
    total = lm + step["gaze_weight"] * (bce + step["kl_weight"] * kl)
    return dict(lm=lm, bce=bce, kl=kl, total=total)


def main():
    a, step, tensors = open_dump(__doc__.splitlines()[0])
    model, proj, adapter, fd = load(a.dir)
    params = dict(model.named_parameters())
    params.update(proj.named_parameters())
    params.update({f"gaze_adapter.{k}": p for k, p in adapter.named_parameters()})
    all_params = list(params.values())

    # Agreement.
    terms = loss_terms(model, proj, adapter, fd, step, tensors)
    terms["total"].backward()
    worst = 0.0
    print(f"{'quantity':58} {'rust':>14} {'torch':>14} {'rel diff':>9}")
    rows = [(k, step["loss"][k], terms[k].item()) for k in ("lm", "bce", "kl", "total")]
    rows += [(f"|grad| {n}", r, params[n].grad.norm().item()) for n, r in step["grad_norms"].items()]
    for name, r, t in rows:
        rel = abs(r - t) / max(abs(t), 1e-12)
        worst = max(worst, rel)
        print(f"{name:58} {r:14.7g} {t:14.7g} {rel:9.2e}")
    print(f"max rel. difference {worst:.2e} (tolerance {a.tol:.0e})")

    # Timing: forward + backward.
    ms = []
    for _ in range(a.steps):
        for p in all_params:
            p.grad = None
        t0 = time.perf_counter()
        loss_terms(model, proj, adapter, fd, step, tensors)["total"].backward()
        ms.append((time.perf_counter() - t0) * 1e3)
    med = sorted(ms)[len(ms) // 2]  # the upper median, as the Rust example
    rust = step["median_ms"]
    print(
        f"timing (loss + backward, median): rust {rust:.1f} ms ({step['threads']} threads, "
        f"{len(step['step_ms'])} steps), torch {med:.1f} ms ({a.threads} threads, {a.steps} steps), "
        f"rust/torch {rust / med:.2f}"
    )
    if step["threads"] != a.threads:
        print(f"warning: rust ran with {step['threads']} threads, torch with {a.threads}")
    sys.exit(0 if worst <= a.tol else 1)


if __name__ == "__main__":
    main()
