"""Golden fixtures for the planning losses with their gradients, on the tiny Qwen3-VL fixture.

Run (from the repository root; torch 2.15, transformers 5.27, safetensors, pillow):
    .venv/bin/python tools/golden/plan_losses.py
Writes crates/train/tests/fixtures/plan_losses/{golden.safetensors,cases.json}, which
crates/train/tests/train/plan_losses.rs reads.

Model: transformers' Qwen3VLForConditionalGeneration loaded from
crates/model/tests/fixtures/qwen3vl-tiny/model (float32, eager attention) plus PaDT's visual
prototype projector (LayerNorm + W_up W_down, rank 8) with perturbed weights — one projector for the
policy and another for the frozen reference. Input: the fixture's chat prompt with images/main.png
(6 merged cells), pixel values from the checkpoint's own image processor. As in
tools/bench/gaze_step.py, the embedding / scatter / deepstack steps of Qwen3VLModel.forward are
done by hand, because that forward cannot embed reference ids (>= V) as prototypes:
    e, ds  = get_image_features(pixel_values, grid);  P = LN(e) + W_up W_down LN(e)
    x      = embed(ids); x[<|image_pad|>] = e; x[id = V + k] = P[k];  h = language_model(x, ...)
    logits = h @ [W ; P]^T                      (text ∪ the image's own references)

1. Planning SFT (PaDT's completion loss, paper eq. planning-loss; App. A.3.2): a completion mixing
   text and two references, `<|im_end|>` last, prompt masked:
       sft = sum_t -log softmax(logits_{p-1+t})[y_t] / (T + 1e-4)
1b. Multi-focus SFT (beyond the paper): the same loss on a multi-focus completion written as text —
   two focus spans, each with its reference, then plan and answer — tokenized the way PaDT does
   (each `<|VRT_k|>` an added, non-normalised token, so the text between them is encoded on its
   own; the added token's id mapped to V + k), `<|im_end|>` appended.
1c. Multi-focus SFT with the robust CE (PaDT's `use_sft_vp_mask`, at every focus reference):
   the 1b completion, where at each reference's predicting position the other cells of that
   focus's object get -inf before the softmax — objects {1, 2} (the light, cell 2) and {4, 5}
   (the car, cell 5) — so cell 1 is masked at the first reference and cell 4 at the second.
2. GRPO (paper eq. grpo-objective; App. A.3.3) over a group of 4 completions of different lengths —
   one ending with <|im_end|>, one with tokens after its <|im_end|> (excluded), one cut at the token
   limit (no <|im_end|>), one that is <|im_end|> alone — with fixed rewards:
       A_i  = (r_i - mean r) / (std r + 1e-4)          torch.std: unbiased, as TRL
       lp   = log softmax(logits / 1.1)[y]            policy (with gradients), TRL's temperature
       lr   = the same under the reference projector  (no gradients)
       k3   = exp(lr - lp) - (lr - lp) - 1
       loss = mean_i [ sum_t m_it (-A_i lp_it + 0.04 k3_it) / sum_t m_it ]
   m masks the tokens after the first <|im_end|>. A second group's rewards have std < 0.05 (left
   out of the update by the paper's rule); its std is recorded.
Saved: both projectors, the pixel values, every loss value, the per-token log-probabilities and
k3, and for both losses the gradient norm of every parameter plus two full gradients.
"""
import json
import pathlib

import torch
import torch.nn.functional as F
from PIL import Image
from safetensors.torch import save_file
from tokenizers import AddedToken
from transformers import AutoTokenizer, Qwen2VLImageProcessor, Qwen3VLForConditionalGeneration
from transformers.utils import logging

from planner import Projector, completion_logits

ROOT = pathlib.Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "crates/model/tests/fixtures/qwen3vl-tiny"
OUT = ROOT / "crates/train/tests/fixtures/plan_losses"
RANK, TEMPERATURE, BETA = 8, 1.1, 0.04
FULL_GRADS = ["vis_proj.0.weight", "model.language_model.layers.0.self_attn.q_proj.weight"]
# The robust CE's object cells of the two foci of MULTI_FOCUS_TEXT, in order.
MULTI_FOCUS_OBJECTS = [[1, 2], [4, 5]]
# The multi-focus completion (two foci, most relevant first) on the fixture image's 6 cells.
MULTI_FOCUS_TEXT = (
    "<think><focus>Ego should focus on the red traffic light <|VRT_2|>.</focus>"
    "<focus>Ego should focus on the white car <|VRT_5|>.</focus>"
    "<plan>Ego should slow down and go straight.</plan></think>\n"
    "<answer>[1.20, 0.00, 0.00], [2.30, 0.01, 0.00]</answer>"
)


def padt_ids(tokenizer, text, v, cells):
    """Text with `<|VRT_k|>` as ids: PaDT's added tokens, each mapped to V + k."""
    refs = [f"<|VRT_{k}|>" for k in range(cells)]
    tokenizer.add_tokens([AddedToken(r, normalized=False, special=False) for r in refs])
    to_ref = {tokenizer.convert_tokens_to_ids(r): v + k for k, r in enumerate(refs)}
    ids = tokenizer(text, add_special_tokens=False)["input_ids"]
    return [to_ref.get(i, i) for i in ids]


def perturbed(d, seed):
    torch.manual_seed(seed)
    p = Projector(d, RANK)
    with torch.no_grad():
        p.vis_norm.weight.copy_(1.0 + 0.3 * torch.randn(d))
        p.vis_norm.bias.copy_(0.1 * torch.randn(d))
        p.vis_proj[0].weight.copy_(0.2 * torch.randn(RANK, d))
        p.vis_proj[1].weight.copy_(0.2 * torch.randn(d, RANK))
    return p


def grads_of(named):
    return {n: p.grad.detach().clone() for n, p in named.items() if p.grad is not None}


def main():
    logging.set_verbosity_error()
    cases = json.loads((FIXTURE / "cases.json").read_text())
    model = Qwen3VLForConditionalGeneration.from_pretrained(
        FIXTURE / "model", dtype=torch.float32, attn_implementation="eager"
    )
    v = model.config.text_config.vocab_size
    eos = cases["token_ids"]["<|im_end|>"]
    d = model.config.text_config.hidden_size
    policy, reference = perturbed(d, 1), perturbed(d, 2)
    for p in reference.parameters():
        p.requires_grad_(False)
    processor = Qwen2VLImageProcessor.from_pretrained(FIXTURE / "model")
    image = Image.open(FIXTURE / cases["chat"]["image"]).convert("RGB")
    inputs = processor(images=[image], return_tensors="pt")
    pixel_values, grid = inputs["pixel_values"], inputs["image_grid_thw"]
    prompt = cases["chat"]["input_ids"]
    named = dict(model.named_parameters())
    named.update(policy.named_parameters())

    # 1. SFT.
    sft_completion = [139, 243, 20, v + 2, 30, 31, v + 5, 45, 46, eos]
    logits = completion_logits(model, policy, prompt, sft_completion, pixel_values, grid, v)
    sft = F.cross_entropy(logits, torch.tensor(sft_completion), reduction="sum") / (
        len(sft_completion) + 1e-4
    )
    sft.backward()
    sft_grads = grads_of(named)
    for p in named.values():
        p.grad = None

    # 1b. Multi-focus SFT.
    cells = int(grid[0].prod()) // 4
    tokenizer = AutoTokenizer.from_pretrained(FIXTURE / "model")
    multi_completion = padt_ids(tokenizer, MULTI_FOCUS_TEXT, v, cells) + [eos]
    assert [i - v for i in multi_completion if i >= v] == [2, 5]
    logits = completion_logits(model, policy, prompt, multi_completion, pixel_values, grid, v)
    multi = F.cross_entropy(logits, torch.tensor(multi_completion), reduction="sum") / (
        len(multi_completion) + 1e-4
    )
    multi.backward()
    multi_grads = grads_of(named)
    for p in named.values():
        p.grad = None

    # 1c. Multi-focus SFT with the robust CE at both references.
    logits = completion_logits(model, policy, prompt, multi_completion, pixel_values, grid, v)
    mask = torch.zeros_like(logits)
    ref_rows = [t for t, i in enumerate(multi_completion) if i >= v]
    for t, cells_of in zip(ref_rows, MULTI_FOCUS_OBJECTS):
        for k in cells_of:
            if v + k != multi_completion[t]:
                mask[t, v + k] = float("-inf")
    robust = F.cross_entropy(logits + mask, torch.tensor(multi_completion), reduction="sum") / (
        len(multi_completion) + 1e-4
    )
    robust.backward()
    robust_grads = grads_of(named)
    for p in named.values():
        p.grad = None

    # 2. GRPO.
    group = [
        [139, 20, v + 1, 30, eos],
        [243, 243, 31, eos, 77, 88],
        [20, v + 4, 45, 46, 47, 48],
        [eos],
    ]
    rewards = torch.tensor([0.9, 0.2, 0.55, 0.0])
    adv = (rewards - rewards.mean()) / (rewards.std() + 1e-4)
    skipped_rewards = torch.tensor([0.5, 0.5, 0.52, 0.5])
    per_seq, tensors = [], {}
    for i, c in enumerate(group):
        # TRL's completion mask: everything up to and including the first <|im_end|>.
        n = c.index(eos) + 1 if eos in c else len(c)
        lp = F.log_softmax(
            completion_logits(model, policy, prompt, c, pixel_values, grid, v) / TEMPERATURE, -1
        ).gather(1, torch.tensor(c)[:, None])[:, 0]
        with torch.no_grad():
            lr = F.log_softmax(
                completion_logits(model, reference, prompt, c, pixel_values, grid, v)
                / TEMPERATURE,
                -1,
            ).gather(1, torch.tensor(c)[:, None])[:, 0]
        m = (torch.arange(len(c)) < n).float()
        delta = lr - lp
        k3 = torch.exp(delta) - delta - 1
        per_token = -adv[i] * lp + BETA * k3
        per_seq.append((per_token * m).sum() / m.sum())
        tensors[f"grpo.logp.{i}"] = lp.detach()[:n].contiguous()
        tensors[f"grpo.ref_logp.{i}"] = lr[:n].contiguous()
        tensors[f"grpo.k3.{i}"] = k3.detach()[:n].contiguous()
    grpo = torch.stack(per_seq).mean()
    grpo.backward()
    grpo_grads = grads_of(named)

    OUT.mkdir(parents=True, exist_ok=True)
    for prefix, proj in [("policy.", policy), ("reference.", reference)]:
        for k, t in proj.state_dict().items():
            tensors[prefix + k] = t.detach().contiguous()
    tensors["pixel_values"] = pixel_values.contiguous()
    for name in FULL_GRADS:
        tensors[f"sft.grad.{name}"] = sft_grads[name].contiguous()
        tensors[f"multi_focus_sft.grad.{name}"] = multi_grads[name].contiguous()
        tensors[f"multi_focus_robust_sft.grad.{name}"] = robust_grads[name].contiguous()
        tensors[f"grpo.grad.{name}"] = grpo_grads[name].contiguous()
    save_file(tensors, str(OUT / "golden.safetensors"))
    doc = {
        "rank": RANK,
        "temperature": TEMPERATURE,
        "beta": BETA,
        "vrt_base": v,
        "eos": eos,
        "grid": grid[0].tolist(),
        "prompt": prompt,
        "sft": {
            "completion": sft_completion,
            "loss": sft.item(),
            "grad_norms": {n: g.norm().item() for n, g in sorted(sft_grads.items())},
        },
        "multi_focus_sft": {
            "text": MULTI_FOCUS_TEXT,
            "completion": multi_completion,
            "loss": multi.item(),
            "grad_norms": {n: g.norm().item() for n, g in sorted(multi_grads.items())},
        },
        "multi_focus_robust_sft": {
            "object_patches": MULTI_FOCUS_OBJECTS,
            "loss": robust.item(),
            "grad_norms": {n: g.norm().item() for n, g in sorted(robust_grads.items())},
        },
        "grpo": {
            "group": group,
            "rewards": rewards.tolist(),
            "advantages": adv.tolist(),
            "loss": grpo.item(),
            "grad_norms": {n: g.norm().item() for n, g in sorted(grpo_grads.items())},
            "skipped_rewards": skipped_rewards.tolist(),
            "skipped_std": skipped_rewards.std().item(),
        },
    }
    (OUT / "cases.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(
        f"wrote {OUT}: sft {sft.item():.6f}, multi-focus sft {multi.item():.6f}, "
        f"robust {robust.item():.6f}, grpo {grpo.item():.6f}"
    )


if __name__ == "__main__":
    main()
