"""The FocusDrive heads of an exported model in PyTorch: the PaDT visual projector and the reference logits.

An exported model directory (``RUN/model``) is a Qwen3-VL checkpoint that transformers loads as it is
(``Qwen3VLForConditionalGeneration.from_pretrained(RUN/model)``, ``AutoProcessor`` with its chat template); the
tensors transformers does not know — the FocusDrive heads — are skipped with a warning, and a
``save_pretrained`` round trip drops them. They live in ``model.safetensors`` under these keys:

=========================  ===========  ==================================================================
key                        shape        what
=========================  ===========  ==================================================================
``vis_norm.weight``        (D,)         LayerNorm of the merged visual embeddings (eps ``padt.ln_eps``)
``vis_norm.bias``          (D,)
``vis_proj.0.weight``      (r, D)       down projection, no bias (r = ``padt.rank`` of ``focusdrive.json``)
``vis_proj.1.weight``      (D, r)       up projection, no bias
``vrt_id_embed.weight``    (K, D)       learned reference-id input embeddings (``learned_id`` variant only)
``gaze_adapter.*``                      the gaze readout (gaze models only)
=========================  ===========  ==================================================================

`VisualProjector` is that projector as a ``torch.nn.Module`` whose state-dict keys are the checkpoint's:
``P = LN(e) + W_up·W_down·LN(e)`` for the merged visual embeddings ``e`` (N, D) of one image — what Qwen3-VL places at
its ``<|image_pad|>`` positions (``model.model.get_image_features``). Reference ``<|VRT_k|>`` (id V + k) then scores
``h · P[k]`` next to the text logits (`reference_logits`). To keep the heads across a transformers
``save_pretrained``, copy `head_state_dict` into the new ``model.safetensors`` (or keep the original file)::

    from transformers import AutoProcessor, Qwen3VLForConditionalGeneration
    from focusdrive.torch import VisualProjector, reference_logits

    model = Qwen3VLForConditionalGeneration.from_pretrained("RUN/model")
    processor = AutoProcessor.from_pretrained("RUN/model")
    projector = VisualProjector.from_pretrained("RUN/model")

Needs ``torch`` and ``safetensors`` (both come with transformers); the rest of ``focusdrive`` does not.
Reference: PaDT ``padt.py`` (the projector), ``../shared/spec/qwen3vl-padt.md`` §6.2–6.5.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, Union

import torch
from safetensors.torch import load_file

__all__ = ["HEAD_PREFIXES", "PROJECTOR_KEYS", "VisualProjector", "head_state_dict", "reference_logits"]

#: Key prefixes of the FocusDrive heads in ``model.safetensors`` (everything else is Qwen3-VL's).
HEAD_PREFIXES = ("vis_norm.", "vis_proj.", "vrt_id_embed.", "gaze_adapter.")
#: The projector's keys, as in ``model.safetensors`` and `VisualProjector.state_dict`.
PROJECTOR_KEYS = ("vis_norm.weight", "vis_norm.bias", "vis_proj.0.weight", "vis_proj.1.weight")

WEIGHTS = "model.safetensors"
DESCRIPTION = "focusdrive.json"


def head_state_dict(model_dir: Union[str, Path]) -> Dict[str, torch.Tensor]:
    """The FocusDrive head tensors of an exported model directory (keys as in its ``model.safetensors``)."""
    path = Path(model_dir) / WEIGHTS
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no {WEIGHTS} (is {model_dir} an exported FocusDrive model?)")
    return {k: v for k, v in load_file(str(path)).items() if k.startswith(HEAD_PREFIXES)}


class VisualProjector(torch.nn.Module):
    """PaDT's visual projector: merged visual embeddings (N, D) -> reference prototypes (N, D)."""

    def __init__(self, hidden_size: int, rank: int, eps: float = 1e-5):
        """A projector for width ``hidden_size`` (D) with bottleneck ``rank`` (r) and LayerNorm ``eps``."""
        super().__init__()
        self.vis_norm = torch.nn.LayerNorm(hidden_size, eps=eps)
        self.vis_proj = torch.nn.Sequential(
            torch.nn.Linear(hidden_size, rank, bias=False), torch.nn.Linear(rank, hidden_size, bias=False)
        )

    def forward(self, merged: torch.Tensor) -> torch.Tensor:
        """``LN(e) + W_up·W_down·LN(e)`` for the merged embeddings ``e`` of one image, (N, D) -> (N, D)."""
        normed = self.vis_norm(merged)
        return normed + self.vis_proj(normed)

    @classmethod
    def from_pretrained(cls, model_dir: Union[str, Path]) -> "VisualProjector":
        """The projector of an exported model directory: rank and eps from ``focusdrive.json``, weights from
        ``model.safetensors``. Raises ``ValueError`` for a model without references (a text variant)."""
        model_dir = Path(model_dir)
        desc_path = model_dir / DESCRIPTION
        if not desc_path.is_file():
            raise FileNotFoundError(f"{desc_path}: no {DESCRIPTION} (is {model_dir} an exported FocusDrive model?)")
        padt = json.loads(desc_path.read_text()).get("padt", {})
        heads = head_state_dict(model_dir)
        missing = [k for k in PROJECTOR_KEYS if k not in heads]
        if missing:
            raise ValueError(f"{model_dir}: no visual projector ({', '.join(missing)} absent; variant "
                             f"{padt.get('variant')!r} has no references)")
        down = heads["vis_proj.0.weight"]
        rank, hidden = down.shape
        if padt.get("rank", rank) != rank:
            raise ValueError(f"{model_dir}: vis_proj.0.weight is {tuple(down.shape)}, but padt.rank is {padt['rank']}")
        projector = cls(hidden, rank, eps=float(padt.get("ln_eps", 1e-5)))
        projector.load_state_dict({k: heads[k] for k in PROJECTOR_KEYS})
        return projector.to(down.dtype)


def reference_logits(hidden: torch.Tensor, embed_weight: torch.Tensor, prototypes: torch.Tensor) -> torch.Tensor:
    """Logits over text and references, ``hidden @ cat([W, P]).T``: ``hidden`` (..., D), the tied embedding table
    ``W`` (V, D) and one image's prototypes ``P`` (N, D) give (..., V + N), column V + k scoring ``<|VRT_k|>``."""
    table = torch.cat([embed_weight, prototypes.to(embed_weight.dtype)], dim=0)
    return hidden.to(table.dtype) @ table.T
