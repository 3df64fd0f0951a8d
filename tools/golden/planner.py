"""The FocusDrive planner's forward in PyTorch: transformers' Qwen3-VL with PaDT's visual references.

What it is: the pieces that tools/golden/plan_losses.py (the planning-loss fixtures) and
tools/bench/plan_step.py (the PyTorch twin of the planner's training steps) share, on
transformers' Qwen3VLForConditionalGeneration (float32, eager attention):
    e, ds  = get_image_features(pixel_values, grid);  P = LN(e) + W_up W_down LN(e)
    x      = embed(ids); x[<|image_pad|>] = e; x[id = V + k] = P[k];  h = language_model(x, ...)
    logits = h @ [W ; P]^T                      (text ∪ the image's own references)
The embedding / scatter / deepstack steps of Qwen3VLModel.forward are done by hand, as in
tools/bench/gaze_step.py, because that forward cannot embed reference ids (>= V) as prototypes.
What it is not: a loss (each caller writes its own) or a sampler.
"""
import torch


class Projector(torch.nn.Module):
    """PaDT's visual prototype projection, under the checkpoint's names."""

    def __init__(self, d, rank, eps=1e-5):
        super().__init__()
        self.vis_norm = torch.nn.LayerNorm(d, eps=eps)
        self.vis_proj = torch.nn.Sequential(
            torch.nn.Linear(d, rank, bias=False), torch.nn.Linear(rank, d, bias=False)
        )

    def forward(self, e):
        n = self.vis_norm(e)
        return n + self.vis_proj(n)


def image_features(model, proj, pixel_values, grid):
    """The merged image embeddings e (N, D), the deepstack features and the prototypes P (N, D)."""
    vis = model.model.get_image_features(pixel_values, grid, return_dict=True)
    e = torch.cat(vis.pooler_output, dim=0)
    deepstack = [torch.cat(f, dim=0) for f in vis.deepstack_features]
    return e, deepstack, proj(e)


def inputs(model, ids, e, protos, v):
    """Input embeddings (B, L, D) of `ids` (B, L): text ids from the table, `<|image_pad|>` rows
    the image embeddings e in order, reference ids V + k the prototypes P[k]; with the ids fed to
    the text table (references as placeholder id 0) and the image positions."""
    is_ref = ids >= v
    fed = torch.where(is_ref, torch.zeros_like(ids), ids)
    image_mask = fed == model.config.image_token_id
    x = model.model.get_input_embeddings()(fed)
    x = x.masked_scatter(image_mask[..., None], e).clone()
    x[is_ref] = protos[ids[is_ref] - v]
    return x, fed, image_mask


def hidden(model, proj, ids, pixel_values, grid, v):
    """Last hidden states (L, D) of one prompt-with-image sequence `ids` and its prototypes."""
    e, deepstack, protos = image_features(model, proj, pixel_values, grid)
    x, fed, image_mask = inputs(model, torch.tensor(ids)[None], e, protos, v)
    position_ids, _ = model.model.get_rope_index(
        fed, mm_token_type_ids=image_mask.int(), image_grid_thw=grid
    )
    h = model.model.language_model(
        inputs_embeds=x,
        position_ids=position_ids,
        visual_pos_masks=image_mask,
        deepstack_visual_embeds=deepstack,
    ).last_hidden_state[0]
    return h, protos


def completion_logits(model, proj, prompt, completion, pixel_values, grid, v):
    """Teacher-forced logits (T, V + N) predicting each of `completion`'s T tokens after `prompt`."""
    h, protos = hidden(model, proj, prompt + completion, pixel_values, grid, v)
    rows = h[len(prompt) - 1 : len(prompt) - 1 + len(completion)]
    return rows @ torch.cat([model.lm_head.weight, protos]).T
