"""Golden fixtures for focusdrive-model's PaDT head: projector, extended logits, SFT loss.

Run: .venv/bin/python tools/golden/padt.py   (the repo venv: torch + safetensors)
Writes crates/model/tests/fixtures/padt/golden.safetensors.

What PyTorch computes here, transcribed from PaDT (`padt.py`, `padt_sft_trainer.py`, spec
`../shared/spec/qwen3vl-padt.md` §6.2-6.5) onto the tiny Qwen3-VL fixture's tied embedding
table W (V x D):
  P      = LN(e) + W2(W1(LN(e)))        nn.LayerNorm(D, eps=1e-5), nn.Linear(D, r, bias=False),
                                        nn.Linear(r, D, bias=False), weights perturbed off init
  logits = h @ cat([W, P]).T            (1, L, V + N)
  robust CE (use_sft_vp_mask): at a VRT target the object's other patches get -inf
  loss   = sum_t CE_t * m_t / (sum_t m_t + 1e-4)   (one sample, so the batch mean is itself)
"""
import pathlib

import torch
from safetensors.torch import load_file, save_file

ROOT = pathlib.Path(__file__).resolve().parents[2]
MODEL = ROOT / "crates/model/tests/fixtures/qwen3vl-tiny/model/model.safetensors"
OUT = ROOT / "crates/model/tests/fixtures/padt"

N, R, L = 6, 8, 12


def main():
    torch.manual_seed(0)
    w = load_file(str(MODEL))["model.language_model.embed_tokens.weight"]
    v, d = w.shape
    norm = torch.nn.LayerNorm(d, eps=1e-5)
    down = torch.nn.Linear(d, R, bias=False)
    up = torch.nn.Linear(R, d, bias=False)
    with torch.no_grad():
        norm.weight.copy_(1.0 + 0.3 * torch.randn(d))
        norm.bias.copy_(0.1 * torch.randn(d))
        down.weight.copy_(0.2 * torch.randn(R, d))
        up.weight.copy_(0.2 * torch.randn(d, R))
    e = torch.randn(N, d) * 2.0 + 0.5
    hidden = 0.3 * torch.randn(1, L, d)
    with torch.no_grad():
        ln = norm(e)
        protos = ln + up(down(ln))
        logits = hidden @ torch.cat([w, protos], 0).T  # (1, L, V + N)
        # Completion from position 7 on: targets [text, VRT_2, VRT_4, text, text]; object {2, 4, 5}.
        positions = torch.tensor([6, 7, 8, 9, 10])
        targets = torch.tensor([20, v + 2, v + 4, 30, 402])
        obj = [2, 4, 5]
        rows = logits[0, positions].clone()
        for i, t in enumerate(targets.tolist()):
            if t >= v:
                for k in obj:
                    if v + k != t:
                        rows[i, v + k] = float("-inf")
        ce = torch.nn.functional.cross_entropy(rows, targets, reduction="none")
        m = torch.ones_like(ce)
        loss = (ce * m).sum() / (m.sum() + 1e-4)
        plain = torch.nn.functional.cross_entropy(logits[0, positions], targets, reduction="none")
        plain_loss = plain.sum() / (m.sum() + 1e-4)
    OUT.mkdir(parents=True, exist_ok=True)
    save_file(
        {
            "vis_norm.weight": norm.weight.detach().contiguous(),
            "vis_norm.bias": norm.bias.detach().contiguous(),
            "vis_proj.0.weight": down.weight.detach().contiguous(),
            "vis_proj.1.weight": up.weight.detach().contiguous(),
            "e": e.contiguous(),
            "hidden": hidden.contiguous(),
            "prototypes": protos.contiguous(),
            "logits": logits.contiguous(),
            "loss": loss.reshape(1),
            "plain_loss": plain_loss.reshape(1),
        },
        str(OUT / "golden.safetensors"),
    )
    print(f"wrote {OUT / 'golden.safetensors'}: loss {loss.item():.6f}, plain {plain_loss.item():.6f}")


if __name__ == "__main__":
    main()
