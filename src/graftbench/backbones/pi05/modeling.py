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


def _remap_keys(policy: nn.Module, names: list[str]) -> dict[str, str]:
    """{policy key: checkpoint key}, renamed as lerobot's PI05Policy.from_pretrained renames a
    released checkpoint (`_fix_pytorch_state_dict_keys`, then the "model." prefix)."""
    import logging

    logging.disable(logging.WARNING)  # it warns once per vision key that it might need handling
    try:
        fixed = policy._fix_pytorch_state_dict_keys({n: _Key(n) for n in names}, policy.config)
    finally:
        logging.disable(logging.NOTSET)
    return {(k if k.startswith("model.") else f"model.{k}"): str(v) for k, v in fixed.items()}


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


class GraftedPI05Policy(GraftedPolicyMixin, PI05Policy):
    adapter = ADAPTER

    def __init__(self, config, graft=None, **kwargs):
        PI05Policy.__init__(self, config, **kwargs)
        self._init_graft(graft)

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path, **kwargs):
        raw = json.loads((Path(pretrained_name_or_path) / "config.json").read_text())
        if is_tiny(raw.get("paligemma_variant", "")):
            with tiny_pi05():
                return super().from_pretrained(pretrained_name_or_path, **kwargs)
        return super().from_pretrained(pretrained_name_or_path, **kwargs)
