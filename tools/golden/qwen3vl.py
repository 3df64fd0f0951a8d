#!/usr/bin/env python3
"""Golden reference outputs for the Rust Qwen3-VL port (crates/model, module `qwen3vl`).

Builds a tiny random Qwen3-VL (3 text layers, 4 vision blocks, deepstack at vision blocks 0, 2, 3)
with a small byte-level BPE tokenizer of its own that carries the Qwen special tokens, saves it as
a Hugging Face checkpoint directory, and saves reference outputs computed by transformers:

* processor outputs (pixel levels, grid_thw) for images of several sizes,
* vision embeddings (merger output) and deepstack features,
* MRoPE position ids and rope delta of a chat prompt with one image,
* logits and final hidden states of that prompt,
* a 16-token greedy continuation and the logits (scores) of every decode step.

Usage (from the repository root; needs torch, torchvision, transformers, pillow, safetensors; the
committed outputs were made with torch 2.15.0, torchvision 0.29.2, transformers 5.27.1 — the
`rope_parameters` / `processor_config.json` spellings it writes are those of transformers >= 5):

    python tools/golden/qwen3vl.py [--out crates/model/tests/fixtures/qwen3vl-tiny]

Output layout (under --out):

    model/                    the HF checkpoint directory (config.json, model.safetensors,
                              tokenizer.json, tokenizer_config.json, preprocessor_config.json,
                              chat_template.jinja, generation_config.json)
    images/<name>.png         the processor input images (synthetic, deterministic)
    reference.safetensors     reference tensors, named as in `cases.json`
    cases.json                metadata: processor cases, the chat prompt, rendered text, ids, tokens

Pixel values are stored as uint8 levels v (pixel_values == (v - 127.5) / 127.5 exactly, the fused
rescale+normalise of the fast processor with mean = std = 0.5), which keeps the fixture small.
"""

import argparse
import json
import math
import os
import shutil

import numpy as np
import torch
from PIL import Image
from safetensors.torch import save_file
from tokenizers import Regex, Tokenizer, decoders, models, normalizers, pre_tokenizers, trainers
from transformers import (
    PreTrainedTokenizerFast,
    Qwen2VLImageProcessor,
    Qwen3VLConfig,
    Qwen3VLForConditionalGeneration,
    Qwen3VLProcessor,
    Qwen3VLVideoProcessor,
)

# The Qwen2/Qwen3 pre-tokenizer split pattern.
QWEN_SPLIT = (
    r"(?i:'s|'t|'re|'ve|'m|'ll|'d)|[^\r\n\p{L}\p{N}]?\p{L}+|\p{N}| ?[^\s\p{L}\p{N}]+[\r\n]*"
    r"|\s*[\r\n]+|\s+(?!\S)|\s+"
)

# Special tokens in Qwen order (ids are assigned after the BPE vocabulary, as in Qwen).
SPECIALS = [
    "<|endoftext|>",
    "<|im_start|>",
    "<|im_end|>",
    "<|object_ref_start|>",
    "<|object_ref_end|>",
    "<|box_start|>",
    "<|box_end|>",
    "<|quad_start|>",
    "<|quad_end|>",
    "<|vision_start|>",
    "<|vision_end|>",
    "<|vision_pad|>",
    "<|image_pad|>",
    "<|video_pad|>",
]
NON_SPECIAL_ADDED = ["<think>", "</think>"]

# The Qwen3-VL Instruct chat template, without the tool-calling branches (FocusDrive never sends tools).
CHAT_TEMPLATE = """{%- if messages[0].role == 'system' %}
    {{- '<|im_start|>system\\n' }}
    {%- if messages[0].content is string %}
        {{- messages[0].content }}
    {%- else %}
        {%- for content in messages[0].content %}
            {%- if 'text' in content %}
                {{- content.text }}
            {%- endif %}
        {%- endfor %}
    {%- endif %}
    {{- '<|im_end|>\\n' }}
{%- endif %}
{%- set image_count = namespace(value=0) %}
{%- set video_count = namespace(value=0) %}
{%- for message in messages %}
    {%- if message.role == "user" %}
        {{- '<|im_start|>' + message.role + '\\n' }}
        {%- if message.content is string %}
            {{- message.content }}
        {%- else %}
            {%- for content in message.content %}
                {%- if content.type == 'image' or 'image' in content or 'image_url' in content %}
                    {%- set image_count.value = image_count.value + 1 %}
                    {%- if add_vision_id %}Picture {{ image_count.value }}: {% endif -%}
                    <|vision_start|><|image_pad|><|vision_end|>
                {%- elif content.type == 'video' or 'video' in content %}
                    {%- set video_count.value = video_count.value + 1 %}
                    {%- if add_vision_id %}Video {{ video_count.value }}: {% endif -%}
                    <|vision_start|><|video_pad|><|vision_end|>
                {%- elif 'text' in content %}
                    {{- content.text }}
                {%- endif %}
            {%- endfor %}
        {%- endif %}
        {{- '<|im_end|>\\n' }}
    {%- elif message.role == "assistant" %}
        {{- '<|im_start|>' + message.role + '\\n' }}
        {%- if message.content is string %}
            {{- message.content }}
        {%- else %}
            {%- for content_item in message.content %}
                {%- if 'text' in content_item %}
                    {{- content_item.text }}
                {%- endif %}
            {%- endfor %}
        {%- endif %}
        {{- '<|im_end|>\\n' }}
    {%- endif %}
{%- endfor %}
{%- if add_generation_prompt %}
    {{- '<|im_start|>assistant\\n' }}
{%- endif %}
"""

CORPUS = [
    "The ego vehicle approaches an intersection with a red traffic light.",
    "A pedestrian is crossing the road ahead; the car should slow down and stop.",
    "Keep the lane, follow the lead vehicle at a safe distance, then turn left.",
    "Waypoints: (1.25, 0.02), (2.51, 0.05), (3.80, 0.11), (5.02, 0.20).",
    "Describe the image. What is the most important object for driving?",
    "There is a cyclist on the right side near the parked truck.",
    "The road is wet and the visibility is low, so accelerate gently.",
    "Focus on the bus that is merging from the left lane 20 metres ahead.",
]

PROMPT = "Describe the driving scene and plan the next move."


def train_tokenizer() -> Tokenizer:
    tok = Tokenizer(models.BPE(unk_token=None, fuse_unk=False, byte_fallback=False))
    tok.normalizer = normalizers.NFC()
    tok.pre_tokenizer = pre_tokenizers.Sequence(
        [
            pre_tokenizers.Split(Regex(QWEN_SPLIT), behavior="isolated", invert=False),
            pre_tokenizers.ByteLevel(add_prefix_space=False, trim_offsets=False, use_regex=False),
        ]
    )
    tok.decoder = decoders.ByteLevel(add_prefix_space=False, trim_offsets=False, use_regex=False)
    trainer = trainers.BpeTrainer(
        vocab_size=400,
        min_frequency=1,
        show_progress=False,
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
        special_tokens=[],
    )
    tok.train_from_iterator(CORPUS * 4, trainer=trainer)
    from tokenizers import AddedToken

    tok.add_special_tokens([AddedToken(s, special=True, normalized=False) for s in SPECIALS])
    tok.add_tokens([AddedToken(s, special=False, normalized=False) for s in NON_SPECIAL_ADDED])
    return tok


def make_image(name: str, width: int, height: int, seed: int) -> Image.Image:
    """A deterministic synthetic image: smooth gradients, a few rectangles and mild noise."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:height, 0:width].astype(np.float64)
    r = 127 + 100 * np.sin(x / max(width, 1) * 6.0 + seed)
    g = 127 + 100 * np.cos(y / max(height, 1) * 5.0 - seed)
    b = 127 + 80 * np.sin((x + y) / max(width + height, 1) * 9.0)
    img = np.stack([r, g, b], axis=-1)
    for _ in range(4):
        x0, y0 = rng.integers(0, width), rng.integers(0, height)
        x1, y1 = min(width, x0 + rng.integers(3, max(4, width // 3))), min(height, y0 + rng.integers(3, max(4, height // 3)))
        img[y0:y1, x0:x1] = rng.integers(0, 256, size=3)
    img += rng.normal(0, 6, size=img.shape)
    return Image.fromarray(np.clip(np.round(img), 0, 255).astype(np.uint8), mode="RGB")


def levels_from_pixel_values(pv: torch.Tensor) -> torch.Tensor:
    levels = torch.round(pv * 127.5 + 127.5)
    back = (levels - 127.5) / 127.5
    assert torch.equal(back.to(torch.float32), pv), "pixel_values are not (v - 127.5) / 127.5"
    return levels.to(torch.uint8)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="crates/model/tests/fixtures/qwen3vl-tiny")
    args = ap.parse_args()
    torch.set_num_threads(1)
    out = args.out
    model_dir = os.path.join(out, "model")
    img_dir = os.path.join(out, "images")
    for d in (model_dir, img_dir):
        shutil.rmtree(d, ignore_errors=True)
        os.makedirs(d)

    # 1. Tokenizer with Qwen special tokens.
    raw_tok = train_tokenizer()
    tokenizer = PreTrainedTokenizerFast(
        tokenizer_object=raw_tok,
        eos_token="<|im_end|>",
        pad_token="<|endoftext|>",
        clean_up_tokenization_spaces=False,
        model_max_length=4096,
    )
    ids = {s: raw_tok.token_to_id(s) for s in SPECIALS + NON_SPECIAL_ADDED}
    n_tok = raw_tok.get_vocab_size(with_added_tokens=True)
    vocab_size = int(math.ceil((n_tok + 10) / 64.0) * 64)  # unused rows at the end, like the real table

    # 2. Processor: 16-px patches, merge 2, small pixel budget so that images are resized both ways.
    image_processor = Qwen2VLImageProcessor(
        size={"shortest_edge": 64 * 64, "longest_edge": 128 * 128},
        patch_size=16,
        temporal_patch_size=2,
        merge_size=2,
        image_mean=[0.5, 0.5, 0.5],
        image_std=[0.5, 0.5, 0.5],
    )
    processor = Qwen3VLProcessor(
        image_processor=image_processor,
        tokenizer=tokenizer,
        video_processor=Qwen3VLVideoProcessor(patch_size=16, temporal_patch_size=2, merge_size=2),
        chat_template=CHAT_TEMPLATE,
    )

    # 3. Tiny config.
    config = Qwen3VLConfig(
        text_config=dict(
            vocab_size=vocab_size,
            hidden_size=64,
            intermediate_size=128,
            num_hidden_layers=3,
            num_attention_heads=4,
            num_key_value_heads=2,
            head_dim=32,
            hidden_act="silu",
            max_position_embeddings=4096,
            rms_norm_eps=1e-6,
            rope_parameters={
                "rope_type": "default",
                "rope_theta": 5000000.0,
                "mrope_section": [6, 5, 5],
                "mrope_interleaved": True,
            },
            attention_bias=False,
            initializer_range=0.1,
            tie_word_embeddings=True,
            bos_token_id=ids["<|endoftext|>"],
            eos_token_id=ids["<|im_end|>"],
            pad_token_id=ids["<|endoftext|>"],
        ),
        vision_config=dict(
            depth=4,
            hidden_size=32,
            hidden_act="gelu_pytorch_tanh",
            intermediate_size=64,
            num_heads=2,
            in_channels=3,
            patch_size=16,
            spatial_merge_size=2,
            temporal_patch_size=2,
            out_hidden_size=64,
            num_position_embeddings=64,
            deepstack_visual_indexes=[0, 2, 3],
            initializer_range=0.1,
        ),
        image_token_id=ids["<|image_pad|>"],
        video_token_id=ids["<|video_pad|>"],
        vision_start_token_id=ids["<|vision_start|>"],
        vision_end_token_id=ids["<|vision_end|>"],
        tie_word_embeddings=True,
    )
    torch.manual_seed(1234)
    model = Qwen3VLForConditionalGeneration(config).eval().to(torch.float32)
    # Norm weights start at exactly 1 and biases at 0; perturb them so that a port which ignores a
    # norm weight or a bias cannot pass.
    with torch.no_grad():
        for name, p in model.named_parameters():
            if p.dim() == 1:
                p.add_(torch.randn_like(p) * 0.1)
    model.generation_config.eos_token_id = [ids["<|im_end|>"], ids["<|endoftext|>"]]
    model.generation_config.pad_token_id = ids["<|endoftext|>"]
    model.generation_config.bos_token_id = ids["<|endoftext|>"]
    model.generation_config.do_sample = True
    model.generation_config.temperature = 0.7
    model.generation_config.top_p = 0.8
    model.generation_config.top_k = 20
    model.save_pretrained(model_dir, safe_serialization=True)
    processor.save_pretrained(model_dir)

    tensors: dict[str, torch.Tensor] = {}
    cases: dict = {"processor": [], "token_ids": ids, "vocab_size": vocab_size, "tokenizer_size": n_tok}

    # 4. Processor cases: upscale (min_pixels), downscale (max_pixels), rounding, and no-op.
    sizes = [("main", 100, 70), ("small", 37, 45), ("large", 300, 200), ("wide", 160, 90), ("exact", 64, 64)]
    images = {}
    for i, (name, w, h) in enumerate(sizes):
        img = make_image(name, w, h, seed=i + 1)
        path = os.path.join(img_dir, f"{name}.png")
        img.save(path)
        img = Image.open(path).convert("RGB")
        images[name] = img
        res = image_processor(images=[img], return_tensors="pt")
        tensors[f"proc.{name}.levels"] = levels_from_pixel_values(res["pixel_values"])
        tensors[f"proc.{name}.grid"] = res["image_grid_thw"][0].to(torch.int64)
        cases["processor"].append(
            {"name": name, "file": f"images/{name}.png", "width": w, "height": h, "grid_thw": res["image_grid_thw"][0].tolist()}
        )

    # 5. Chat prompt with the main image.
    messages = [{"role": "user", "content": [{"type": "image"}, {"type": "text", "text": PROMPT}]}]
    text = processor.apply_chat_template(messages, add_generation_prompt=True, tokenize=False)
    inputs = processor(text=[text], images=[images["main"]], return_tensors="pt")
    input_ids = inputs["input_ids"]
    cases["chat"] = {
        "prompt": PROMPT,
        "image": "images/main.png",
        "template_text": text,
        "input_ids": input_ids[0].tolist(),
        "image_grid_thw": inputs["image_grid_thw"][0].tolist(),
    }

    with torch.no_grad():
        vis = model.model.get_image_features(inputs["pixel_values"], inputs["image_grid_thw"], return_dict=True)
        tensors["vision.embeds"] = torch.cat(vis.pooler_output, dim=0).contiguous()
        for k, feats in enumerate(vis.deepstack_features):
            tensors[f"vision.deepstack.{k}"] = torch.cat(feats, dim=0).contiguous()
        pos, delta = model.model.get_rope_index(
            input_ids, mm_token_type_ids=inputs["mm_token_type_ids"], image_grid_thw=inputs["image_grid_thw"]
        )
        tensors["rope.position_ids"] = pos[:, 0, :].contiguous().to(torch.int64)
        tensors["rope.delta"] = delta.reshape(1).to(torch.int64)
        fwd = model(**inputs, output_hidden_states=True, return_dict=True)
        tensors["prefill.logits"] = fwd.logits[0].contiguous()
        tensors["prefill.hidden"] = model.model(**inputs, return_dict=True).last_hidden_state[0].contiguous()

        gen = model.generate(
            **inputs,
            max_new_tokens=16,
            do_sample=False,
            output_scores=True,
            return_dict_in_generate=True,
        )
    new_tokens = gen.sequences[0, input_ids.shape[1] :]
    scores = torch.stack([s[0] for s in gen.scores], dim=0)
    tensors["greedy.tokens"] = new_tokens.to(torch.int64).contiguous()
    tensors["greedy.scores"] = scores.contiguous()
    top2 = torch.topk(scores, 2, dim=-1).values
    margin = float((top2[:, 0] - top2[:, 1]).min())
    cases["greedy"] = {
        "tokens": new_tokens.tolist(),
        "text": tokenizer.decode(new_tokens, skip_special_tokens=False),
        "min_top2_margin": margin,
    }
    print(f"greedy tokens {new_tokens.tolist()} (smallest top-2 logit margin {margin:.4f})")
    assert margin > 1e-3, "greedy decision too close to a tie for a stable golden test; change the seed"

    save_file(tensors, os.path.join(out, "reference.safetensors"))
    with open(os.path.join(out, "cases.json"), "w") as f:
        json.dump(cases, f, indent=1)
        f.write("\n")
    total = sum(os.path.getsize(os.path.join(dp, fn)) for dp, _, fns in os.walk(out) for fn in fns)
    print(f"wrote {out} ({total / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
