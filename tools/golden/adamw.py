"""Golden fixtures for focusdrive-train: torch AdamW + clip_grad_norm_ + cosine-with-warm-up.

Run: .venv/bin/python tools/golden/adamw.py   (torch, transformers, safetensors, numpy)
Writes crates/train/tests/fixtures/adamw/:
- tensors.safetensors: `init.<p>` (initial params), `grad.<k>.<p>` (the gradient given at
  step k, absent when p has none that step), `param.<k>.<p>` (params after step k), and
  `exp_avg.<p>` / `exp_avg_sq.<p>` (final optimiser moments); all float32.
- golden.json: groups (lr, weight_decay, param names), betas, eps, max_norm, steps, the
  schedule, per step the lr factor, every group's lr, the total norm clip_grad_norm_
  returned and which params had no gradient, final per-param step counts, and the factors
  of transformers.get_cosine_schedule_with_warmup for a few (warmup, total) settings.
The loop is the ordinary torch one: set p.grad, clip_grad_norm_, optimizer.step(),
scheduler.step().
"""
import json
import pathlib

import torch
from safetensors.torch import save_file
from transformers import get_cosine_schedule_with_warmup

OUT = pathlib.Path(__file__).resolve().parents[2] / "crates/train/tests/fixtures/adamw"

STEPS = 6
WARMUP = 2
MAX_NORM = 4.0
SHAPES = {"vlm.proj.weight": (3, 4), "vlm.norm": (5,), "adapter.conv": (2, 3, 2), "adapter.bias": (4,)}
GROUPS = [
    {"name": "vlm", "params": ["vlm.proj.weight", "vlm.norm"], "lr": 1e-2, "weight_decay": 0.05},
    {"name": "adapter", "params": ["adapter.conv", "adapter.bias"], "lr": 3e-2, "weight_decay": 0.01},
]
# (step, param) pairs without a gradient: torch skips them entirely that step.
NO_GRAD = {(1, "vlm.norm"), (3, "adapter.bias"), (4, "adapter.bias")}


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    gen = torch.Generator().manual_seed(1234)
    params = {n: torch.nn.Parameter(torch.randn(s, generator=gen)) for n, s in SHAPES.items()}
    tensors = {f"init.{n}": p.detach().clone() for n, p in params.items()}
    opt = torch.optim.AdamW(
        [{"params": [params[n] for n in g["params"]], "lr": g["lr"], "weight_decay": g["weight_decay"]} for g in GROUPS],
        betas=(0.9, 0.999),
        eps=1e-8,
    )
    sched = get_cosine_schedule_with_warmup(opt, num_warmup_steps=WARMUP, num_training_steps=STEPS)
    steps = []
    for k in range(STEPS):
        factor = sched.lr_lambdas[0](sched.last_epoch)
        lrs = [g["lr"] for g in opt.param_groups]
        missing = sorted(n for n in SHAPES if (k, n) in NO_GRAD)
        # Gradients grow with k so that clipping triggers in some steps and not in others.
        scale = 0.3 * (k + 1)
        for n, p in params.items():
            if n in missing:
                p.grad = None
            else:
                g = torch.randn(SHAPES[n], generator=gen) * scale
                tensors[f"grad.{k}.{n}"] = g.clone()
                p.grad = g
        total = torch.nn.utils.clip_grad_norm_(list(params.values()), MAX_NORM)
        opt.step()
        sched.step()
        for n, p in params.items():
            tensors[f"param.{k}.{n}"] = p.detach().clone()
        steps.append({"factor": factor, "lrs": lrs, "total_norm": float(total), "no_grad": missing,
                      "clipped": bool(float(total) > MAX_NORM)})
    for n, p in params.items():
        st = opt.state[p]
        tensors[f"exp_avg.{n}"] = st["exp_avg"].clone()
        tensors[f"exp_avg_sq.{n}"] = st["exp_avg_sq"].clone()
    schedules = []
    for warmup, total in [(WARMUP, STEPS), (0, 5), (3, 10), (100, 4000), (4, 3)]:
        dummy = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
        s = get_cosine_schedule_with_warmup(dummy, num_warmup_steps=warmup, num_training_steps=total)
        probe = sorted({0, 1, warmup, warmup + 1, total // 2, total - 1, total, total + 2})
        schedules.append({"warmup": warmup, "total": total,
                          "factors": [[t, s.lr_lambdas[0](t)] for t in probe]})
    save_file({k: v.contiguous() for k, v in tensors.items()}, OUT / "tensors.safetensors")
    golden = {
        "torch": torch.__version__,
        "groups": GROUPS,
        "shapes": {n: list(s) for n, s in SHAPES.items()},
        "betas": [0.9, 0.999],
        "eps": 1e-8,
        "max_norm": MAX_NORM,
        "warmup": WARMUP,
        "total_steps": STEPS,
        "steps": steps,
        "final_step": {n: int(opt.state[p]["step"]) for n, p in params.items()},
        "schedules": schedules,
    }
    (OUT / "golden.json").write_text(json.dumps(golden, indent=1) + "\n")
    print(f"wrote {OUT}: clipped in steps {[k for k, s in enumerate(steps) if s['clipped']]}")


if __name__ == "__main__":
    main()
