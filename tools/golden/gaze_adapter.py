"""Golden fixtures for focusdrive-model's gaze adapter and gaze loss (module `gaze`).

Run (from the repository root; needs torch, numpy, safetensors):
    python tools/golden/gaze_adapter.py [--out crates/model/tests/fixtures/gaze-adapter]
The committed outputs were made with torch 2.15.

Builds the adapter of `crates/model/src/gaze/mod.rs` in PyTorch: z-score across patches
(unbiased std + 1e-6), reshape to the grid, conv3x3 -> ReLU, 3 x (conv3x3 -> ReLU -> x2
F.interpolate bilinear, align_corners=False), conv3x3 to 1 channel, F.interpolate bilinear to
the output size. Weights come from torch's default nn.Conv2d init in float32 (so they are exact
in f32); the reference forward, loss and gradients run in float64 on those weights and are saved
as float32. Loss = F.binary_cross_entropy_with_logits(logits, G) + 0.5 * KL, with
    P = p / (1e-7 + p.sum((1, 2), keepdim=True)),  p = sigmoid(logits)
    Q = G / (1e-7 + G.sum((1, 2), keepdim=True))
    KL = (Q * torch.log(1e-7 + Q / (1e-7 + P))).sum((1, 2)).mean()
and G = target_u8 / 255 (stored as uint8).

Writes reference.safetensors and cases.json. For each adapter case `<c>`:
    <c>.weights.<name>    the parameters, named as the Rust VarBuilder names them
    <c>.z                 (B, N) raw scores
    <c>.target_u8         (B, H, W) ground-truth levels
    <c>.logits            (B, len(rows), len(cols)) logits at the rows/cols listed in cases.json
    <c>.grad.z, <c>.grad.<name>   gradients of bce + 0.5 * kl
cases.json holds grid, batch, channels, out_size, rows, cols, bce, kl per case. Interpolation
matrices `interp.<n_in>_<n_out>` are F.interpolate of an identity image (so A = A_h).
"""
import argparse
import json
import pathlib

import numpy as np
import torch
import torch.nn.functional as F
from safetensors.torch import save_file

ROOT = pathlib.Path(__file__).resolve().parents[2]
EPS_Z = 1e-6
EPS_KL = 1e-7
KL_WEIGHT = 0.5


class GazeAdapter(torch.nn.Module):
    def __init__(self, channels):
        super().__init__()
        c = channels
        self.input = torch.nn.Conv2d(1, c, 3, padding=1)
        self.middle = torch.nn.ModuleList([torch.nn.Conv2d(c, c, 3, padding=1) for _ in range(3)])
        self.output = torch.nn.Conv2d(c, 1, 3, padding=1)

    def forward(self, z, grid, out_size):
        b = z.shape[0]
        zt = (z - z.mean(-1, keepdim=True)) / (z.std(-1, keepdim=True, unbiased=True) + EPS_Z)
        x = zt.reshape(b, 1, *grid)
        x = F.relu(self.input(x))
        for conv in self.middle:
            x = F.interpolate(F.relu(conv(x)), scale_factor=2, mode="bilinear", align_corners=False)
        x = self.output(x)
        x = F.interpolate(x, size=tuple(out_size), mode="bilinear", align_corners=False)
        return x[:, 0]


def gaze_loss(logits, g):
    bce = F.binary_cross_entropy_with_logits(logits, g)
    p = torch.sigmoid(logits)
    P = p / (EPS_KL + p.sum((1, 2), keepdim=True))
    Q = g / (EPS_KL + g.sum((1, 2), keepdim=True))
    kl = (Q * torch.log(EPS_KL + Q / (EPS_KL + P))).sum((1, 2)).mean()
    return bce, kl


def gaze_like(rng, b, h, w):
    """8-bit maps of a few Gaussian blobs plus texture, with exact zeros, like W3DA's."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    out = np.zeros((b, h, w), np.uint8)
    for i in range(b):
        m = np.zeros((h, w))
        for _ in range(3):
            cx, cy = rng.uniform(0, w), rng.uniform(0, h)
            sx, sy = rng.uniform(0.05, 0.2) * w, rng.uniform(0.05, 0.2) * h
            m += rng.uniform(0.3, 1.0) * np.exp(-((xx - cx) ** 2 / (2 * sx**2) + (yy - cy) ** 2 / (2 * sy**2)))
        m = m / m.max() + rng.uniform(0, 0.03, size=m.shape)
        m[m < 0.05] = 0.0
        out[i] = np.rint(np.clip(m, 0, 1) * 255).astype(np.uint8)
    return out


def sample_index(n, step):
    return sorted(set(range(0, n, step)) | {n - 1})


def adapter_case(name, grid, batch, channels, out_size, step, seed, tensors, meta):
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = GazeAdapter(channels)  # float32 default init
    for k, v in model.state_dict().items():
        tensors[f"{name}.weights.{k}"] = v.clone().contiguous()
    model = model.double()
    z32 = (torch.randn(batch, grid[0] * grid[1]) * 2.5 + 0.7).float()
    tensors[f"{name}.z"] = z32.clone()
    target = gaze_like(rng, batch, *out_size)
    tensors[f"{name}.target_u8"] = torch.from_numpy(target)
    z = z32.double().requires_grad_(True)
    logits = model(z, grid, out_size)
    bce, kl = gaze_loss(logits, torch.from_numpy(target).double() / 255.0)
    (bce + KL_WEIGHT * kl).backward()
    rows, cols = sample_index(out_size[0], step), sample_index(out_size[1], step)
    sub = logits.detach()[:, rows][:, :, cols]
    tensors[f"{name}.logits"] = sub.float().contiguous()
    tensors[f"{name}.grad.z"] = z.grad.float()
    for k, p in model.named_parameters():
        tensors[f"{name}.grad.{k}"] = p.grad.float().contiguous()
    meta["adapters"][name] = {
        "grid": list(grid),
        "batch": batch,
        "channels": channels,
        "out_size": list(out_size),
        "rows": rows,
        "cols": cols,
        "bce": bce.item(),
        "kl": kl.item(),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "crates/model/tests/fixtures/gaze-adapter"))
    out = pathlib.Path(ap.parse_args().out)
    out.mkdir(parents=True, exist_ok=True)
    tensors, meta = {}, {"adapters": {}, "interp": []}
    # The paper's grid and output size; subsampled logits (loss and gradients cover every pixel).
    adapter_case("paper", (18, 32), 1, 8, (256, 256), 5, 20261214, tensors, meta)
    # An odd grid, batch 3, a non-square output that downscales in W (56 -> 24), all logits.
    adapter_case("odd", (5, 7), 3, 4, (40, 24), 1, 7, tensors, meta)
    for n_in, n_out in [(9, 4), (13, 5), (100, 37), (5, 12), (18, 36), (7, 7), (3, 1), (1, 4)]:
        eye = torch.eye(n_in, dtype=torch.float64).reshape(1, 1, n_in, n_in)
        a = F.interpolate(eye, size=(n_out, n_in), mode="bilinear", align_corners=False)[0, 0]
        tensors[f"interp.{n_in}_{n_out}"] = a.float().contiguous()
        meta["interp"].append([n_in, n_out])
    save_file(tensors, str(out / "reference.safetensors"))
    (out / "cases.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(f"wrote {out}: {sum(t.numel() * t.element_size() for t in tensors.values())} bytes")


if __name__ == "__main__":
    main()
