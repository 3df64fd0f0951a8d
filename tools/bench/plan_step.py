"""Side-by-side check and benchmark of the planner's training steps (one planning SFT step, one
GRPO step): Rust vs PyTorch.

Run (from the repository root), after the Rust example wrote DIR:
    target/release/focusdrive world generate --scenes 10 --out WORLD
    RAYON_NUM_THREADS=1 target/release/examples/plan_step --data WORLD --out DIR \
        [--config tiny|mid] --steps 10
    PYTHON tools/bench/plan_step.py DIR --threads 1 --steps 10
(PYTHON: torch 2.15, transformers 5.27, safetensors). tools/bench/plan_step.sh runs both sides
interleaved at 1 and 2 threads on both shapes. Exits 1 when a loss, log-probability sum or
gradient norm differs from Rust's by more than --tol (relative), before any timing.

Reads DIR/plan_model (a Hugging Face Qwen3-VL directory + focusdrive.json; its safetensors also
hold the PaDT projector `vis_norm.*`, `vis_proj.{0,1}.weight`), loaded twice — the policy and the
frozen reference — and DIR/step.{json,safetensors} (each scene's prompt, completion, grid and
pixel values, the group's rows and advantages, Rust's losses, sums and gradient norms, and its
step times). Recomputes, in float32 with eager attention, on the forward of
tools/golden/planner.py (P = LN(e) + W_up W_down LN(e); references embedded as P[k]; logits over
text ∪ the image's references, h @ [W ; P]^T):
    sft  = sum_t CE(logits_{p-1+t}, y_t) / (T + 1e-4)            scene 0, one sample (batch 1)
    grpo, per scene, a group of G rows y_i (focusdrive-train's plan::grpo):
         the prompt prefilled once (its cache kept in the graph for the policy), the cache
         repeated to the G rows, then one right-padded forward of the rows (all but their last
         token) — the same computation as the Rust side's `completion_logprobs`
         lp_i = log softmax(logits / temperature)[y_i]          policy, with the graph
         lr_i = the same under the reference                    under torch.no_grad()
         k3   = exp(lr - lp) - (lr - lp) - 1
         loss = (1/G) sum_i (1/|y_i|) sum_t (-A_i lp_it + beta k3_it);  loss.backward()
    the scenes one after another, their gradients accumulated.
Then times each step (median wall and CPU time — user + system, all threads — over --steps runs,
after the check) with torch.set_num_threads(--threads) and prints both sides' figures and the
torch / rust ratio of the medians.
"""
import json
import pathlib
import resource
import sys
import time

import torch
import torch.nn.functional as F
from safetensors.torch import load_file
from transformers import Qwen3VLForConditionalGeneration

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools" / "golden"))
from planner import Projector, completion_logits, image_features, inputs  # noqa: E402
from step_dump import open_dump  # noqa: E402


def load(model_dir, trainable):
    """The planner of `model_dir`: transformers' Qwen3-VL and the PaDT projector."""
    fd = json.loads((model_dir / "focusdrive.json").read_text())
    model, info = Qwen3VLForConditionalGeneration.from_pretrained(
        model_dir, dtype=torch.float32, attn_implementation="eager", output_loading_info=True
    )
    if info["missing_keys"]:
        sys.exit(f"transformers is missing {sorted(info['missing_keys'])}")
    tensors = load_file(model_dir / "model.safetensors")
    proj = Projector(model.config.text_config.hidden_size, fd["padt"]["rank"], fd["padt"]["ln_eps"])
    proj.load_state_dict({k: v for k, v in tensors.items() if k.startswith("vis_")})
    for m in (model, proj):
        m.train(trainable)
        for p in m.parameters():
            p.requires_grad_(trainable)
    return model, proj


def sft_loss(model, proj, scene, pixel_values, v):
    c = scene["completion"]
    logits = completion_logits(
        model, proj, scene["prompt"], c, pixel_values, torch.tensor([scene["grid"]]), v
    )
    return F.cross_entropy(logits, torch.tensor(c), reduction="sum") / (len(c) + 1e-4)


def group_logprobs(model, proj, scene, pixel_values, v, temperature):
    """Per-row log-probabilities (|y_i|,) of the scene's rows after its prompt."""
    prompt, rows = scene["prompt"], scene["rows"]
    grid = torch.tensor([scene["grid"]])
    lm = model.model.language_model
    # 1. The prompt, once: its last state, the prototypes, the cache.
    e, deepstack, protos = image_features(model, proj, pixel_values, grid)
    x, fed, image_mask = inputs(model, torch.tensor(prompt)[None], e, protos, v)
    position_ids, deltas = model.model.get_rope_index(
        fed, mm_token_type_ids=image_mask.int(), image_grid_thw=grid
    )
    out = lm(
        inputs_embeds=x,
        position_ids=position_ids,
        visual_pos_masks=image_mask,
        deepstack_visual_embeds=deepstack,
        use_cache=True,
    )
    last = out.last_hidden_state[0, -1:]
    # 2. The rows after it, each fed all but its last token, right-padded (causal: the padding
    #    comes after every real token and changes none).
    width = max(len(r) for r in rows) - 1
    if width > 0:
        out.cache.batch_repeat_interleave(len(rows))
        fed_rows = torch.tensor([r[:-1] + [0] * (width + 1 - len(r)) for r in rows])
        xr, _, _ = inputs(model, fed_rows, e, protos, v)
        start = len(prompt) + int(deltas.reshape(-1)[0])
        pos = (start + torch.arange(width)).view(1, 1, -1).expand(3, len(rows), width)
        hr = lm(inputs_embeds=xr, position_ids=pos, cache=out.cache).last_hidden_state
    # 3. Per row: log softmax over text ∪ the image's references at the temperature.
    head = torch.cat([model.lm_head.weight, protos])
    lps = []
    for b, r in enumerate(rows):
        h = torch.cat([last, hr[b, : len(r) - 1]]) if len(r) > 1 else last
        logp = F.log_softmax((h @ head.T) / temperature, -1)
        lps.append(logp.gather(1, torch.tensor(r)[:, None])[:, 0])
    return lps


def group_loss(lp, lr, advantages, beta, group):
    per_seq = []
    for l, r, a in zip(lp, lr, advantages):
        delta = r - l
        k3 = torch.exp(delta) - delta - 1
        per_seq.append((-a * l + beta * k3).sum() / len(l))
    return torch.stack(per_seq).sum() / group


def cpu_ms():
    u = resource.getrusage(resource.RUSAGE_SELF)
    return (u.ru_utime + u.ru_stime) * 1e3


def timed(n, step, reset):
    wall, cpu = [], []
    for _ in range(n):
        reset()
        c0, t0 = cpu_ms(), time.perf_counter()
        step()
        wall.append((time.perf_counter() - t0) * 1e3)
        cpu.append(cpu_ms() - c0)
    return wall, cpu


def median(v):
    return sorted(v)[len(v) // 2]  # the upper median, as the Rust example


def summary(wall, cpu, threads):
    return (
        f"median {median(wall):.1f} ms wall (min {min(wall):.1f}, max {max(wall):.1f}), "
        f"{median(cpu):.1f} ms CPU per step over {len(wall)} steps ({threads} threads)"
    )


def main():
    a, step, tensors = open_dump(__doc__.splitlines()[0])
    model, proj = load(a.dir / "plan_model", True)
    ref_model, ref_proj = load(a.dir / "plan_model", False)
    v = step["vrt_base"]
    if v != model.config.text_config.vocab_size:
        sys.exit(f"vrt_base {v} is not the vocabulary size {model.config.text_config.vocab_size}")
    scenes = step["scenes"]
    for i, s in enumerate(scenes):
        p, c = len(s["prompt"]), s["completion"]
        if s["robust_targets"] or s["target_ids"] != c or s["target_positions"] != list(
            range(p - 1, p - 1 + len(c))
        ):
            sys.exit(f"scene {i}: the targets are not the plain completion ({p} prompt ids)")
    pixels = [tensors[f"pixel_values.{i}"] for i in range(len(scenes))]
    params = dict(model.named_parameters())
    params.update(proj.named_parameters())
    all_params = list(params.values())
    temperature, beta, group, adv = step["temperature"], step["beta"], step["group"], step["advantages"]

    def reset():
        for p in all_params:
            p.grad = None

    def sft():
        loss = sft_loss(model, proj, scenes[0], pixels[0], v)
        loss.backward()
        return loss

    def grpo():
        losses, scales, sums = [], [], None
        for s, pv in zip(scenes, pixels):
            lp = group_logprobs(model, proj, s, pv, v, temperature)
            with torch.no_grad():
                lr = group_logprobs(ref_model, ref_proj, s, pv, v, temperature)
            loss = group_loss(lp, lr, adv, beta, group)
            loss.backward()
            losses.append(loss.item())
            # The size of the advantage terms that cancel in the loss (its differences' scale).
            scales.append(sum(abs(a) * l.mean().abs().item() for l, a in zip(lp, adv)) / group)
            if sums is None:
                sums = ([l.sum().item() for l in lp], [r.sum().item() for r in lr])
        return losses, scales, sums

    # Agreement, before any timing. Each row: name, rust, torch, the scale its difference is
    # relative to (the value itself, or for a GRPO loss — a difference of ±A terms of similar
    # size — the size of those terms).
    rows = []
    reset()
    t = sft().item()
    rows.append(("sft loss", step["sft"]["loss"], t, abs(t)))
    rows += [(f"sft |grad| {n}", r, params[n].grad.norm().item(), None) for n, r in step["sft"]["grad_norms"].items()]
    reset()
    losses, scales, (lp_sums, lr_sums) = grpo()
    g = step["grpo"]
    rows.append(("grpo loss (sum over scenes), vs its terms' size", g["loss"], sum(losses), sum(scales)))
    rows += [
        (f"grpo loss, scene {i}, vs its terms' size", r, t, c)
        for i, (r, t, c) in enumerate(zip(g["scene_losses"], losses, scales))
    ]
    rows += [(f"grpo sum log p, scene 0 row {i}", r, t, None) for i, (r, t) in enumerate(zip(g["logp_sums"], lp_sums))]
    rows += [
        (f"grpo sum log p_ref, scene 0 row {i}", r, t, None) for i, (r, t) in enumerate(zip(g["ref_logp_sums"], lr_sums))
    ]
    rows += [(f"grpo |grad| {n}", r, params[n].grad.norm().item(), None) for n, r in g["grad_norms"].items()]
    worst = 0.0
    print(f"{'quantity':66} {'rust':>14} {'torch':>14} {'rel diff':>9}")
    for name, r, t, scale in rows:
        rel = abs(r - t) / max(abs(t) if scale is None else scale, 1e-12)
        worst = max(worst, rel)
        print(f"{name:66} {r:14.7g} {t:14.7g} {rel:9.2e}")
    print(f"max rel. difference {worst:.2e} (tolerance {a.tol:.0e}); config {step['config']}")
    if worst > a.tol:
        sys.exit(1)

    # Timing.
    for name, fn in (("sft", sft), ("grpo", grpo)):
        wall, cpu = timed(a.steps, fn, reset)
        print(f"torch {name}: {summary(wall, cpu, a.threads)}")
        ours = step[name]
        if "median_ms" in ours:
            print(
                f"{name} (median): rust {ours['median_ms']:.1f} ms wall, {ours['median_cpu_ms']:.1f} ms CPU "
                f"({step['threads']} threads, {len(ours['step_ms'])} steps); torch {median(wall):.1f} ms wall, "
                f"{median(cpu):.1f} ms CPU ({a.threads} threads, {a.steps} steps); "
                f"torch/rust {median(wall) / ours['median_ms']:.2f}"
            )
    if step["threads"] != a.threads:
        print(f"warning: rust ran with {step['threads']} threads, torch with {a.threads}")


if __name__ == "__main__":
    main()
