"""pi0.5 with a grafted vision path: `GraftedPI05Policy` and its `Adapter`.

The visual entry point is `policy.model.paligemma_with_expert.embed_image`: 256 tokens of the
Gemma width (2048 in the paper model), produced natively by the SigLIP-so400m tower and the
`multi_modal_projector`.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from lerobot.policies.pi05 import PI05Policy
from torch import nn

from ..base import Adapter, GraftedPolicyMixin
from ..loading import base_construction
from .tiny_patches import is_tiny, tiny_pi05


def _native_tokens(owner: nn.Module, image: torch.Tensor) -> torch.Tensor:
    return owner.paligemma.model.vision_tower(image.float()).last_hidden_state


def _drop_native(owner: nn.Module, keep_tower: bool) -> None:
    # Identity rather than None: pi0.5's train() still calls .eval() on the tower
    owner.paligemma.model.multi_modal_projector = nn.Identity()
    if not keep_tower:
        owner.paligemma.model.vision_tower = nn.Identity()


class _Key(str):
    """A checkpoint key standing in for its tensor: lerobot's key fixer only renames and clones."""

    def clone(self):
        return self


EMBEDDING = "model.paligemma_with_expert.paligemma.model.language_model.embed_tokens.weight"
HEAD = "model.paligemma_with_expert.paligemma.lm_head.weight"


def _remap_keys(policy: nn.Module, names: list[str]) -> dict[str, str]:
    """{policy key: checkpoint key}, renamed as lerobot's PI05Policy.from_pretrained renames a
    released checkpoint (`_fix_pytorch_state_dict_keys`, then the "model." prefix). Gemma ties its
    input embedding and output head, and a checkpoint may store that matrix under either name or
    both: lerobot fills the embedding from the head; a checkpoint with the embedding alone fills
    the head from it here (lerobot would leave the head random, pi0.5 never runs it), so the
    strict load holds for every layout."""
    import logging

    logging.disable(logging.WARNING)  # it warns once per vision key that it might need handling
    try:
        fixed = policy._fix_pytorch_state_dict_keys({n: _Key(n) for n in names}, policy.config)
    finally:
        logging.disable(logging.NOTSET)
    mapping = {(k if k.startswith("model.") else f"model.{k}"): str(v) for k, v in fixed.items()}
    if HEAD not in mapping and EMBEDDING in mapping:
        mapping[HEAD] = mapping[EMBEDDING]
    return mapping


ADAPTER = Adapter(
    name="pi05",
    vision_owner=lambda policy: policy.model.paligemma_with_expert,
    width=lambda policy: policy.model.paligemma_with_expert.paligemma.config.text_config.hidden_size,
    native_tokens=_native_tokens,
    native_channels=lambda owner: owner.paligemma.config.vision_config.hidden_size,
    native_connector=lambda owner: owner.paligemma.model.multi_modal_projector,
    drop_native=_drop_native,
    remap_keys=_remap_keys,
)


# graftbench's compute dtypes as PI05Config.dtype names them: lerobot's own bf16 layout keeps the
# vision tower, the projector and the norms in fp32 (PaliGemmaWithExpertModel.to_bfloat16_for_selected_params)
LEROBOT_DTYPE = {"fp32": "float32", "bf16": "bfloat16"}


class GraftedPI05Policy(GraftedPolicyMixin, PI05Policy):
    adapter = ADAPTER

    def __init__(self, config, graft=None, compute_dtype: str | None = None, empty_base: bool = False, **kwargs):
        """`compute_dtype` (fp32 / bf16; None: the config's own `dtype`) sets PI05Config.dtype, so
        lerobot lays the weights out itself; `empty_base`: the base on the meta device, for a
        checkpoint to fill (loading.base_construction)."""
        if compute_dtype is not None:
            config.dtype = LEROBOT_DTYPE[compute_dtype]
        with base_construction(config, empty_base):
            PI05Policy.__init__(self, config, **kwargs)
        self._init_graft(graft)

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path, **kwargs):
        raw = json.loads((Path(pretrained_name_or_path) / "config.json").read_text())
        if is_tiny(raw.get("paligemma_variant", "")):
            with tiny_pi05():
                return super().from_pretrained(pretrained_name_or_path, **kwargs)
        return super().from_pretrained(pretrained_name_or_path, **kwargs)
