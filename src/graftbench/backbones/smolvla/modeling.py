"""SmolVLA with a grafted vision path: `GraftedSmolVLAPolicy` and its `Adapter`.

The visual entry point is `policy.model.vlm_with_expert.embed_image`: 64 tokens of the VLM
width. SmolVLA's `embed_prefix` multiplies its output by sqrt(width) afterwards, for the native
and the grafted path alike, so the graft returns the same scale of tensor the connector did.
"""

from __future__ import annotations

import torch
from lerobot.policies.smolvla import SmolVLAPolicy
from torch import nn

from ..base import Adapter, GraftedPolicyMixin


def _native_tokens(owner: nn.Module, image: torch.Tensor) -> torch.Tensor:
    tower = owner.get_vlm_model().vision_model
    return tower(pixel_values=image.to(dtype=tower.dtype), patch_attention_mask=None).last_hidden_state


def _drop_native(owner: nn.Module, keep_tower: bool) -> None:
    # Identity rather than None: SmolVLA's train() still calls .eval() on the tower
    model = owner.get_vlm_model()
    model.connector = nn.Identity()
    if not keep_tower:
        model.vision_model = nn.Identity()


ADAPTER = Adapter(
    name="smolvla",
    vision_owner=lambda policy: policy.model.vlm_with_expert,
    width=lambda policy: policy.model.vlm_with_expert.config.text_config.hidden_size,
    native_tokens=_native_tokens,
    native_channels=lambda owner: owner.config.vision_config.hidden_size,
    native_connector=lambda owner: owner.get_vlm_model().connector,
    drop_native=_drop_native,
)


class GraftedSmolVLAPolicy(GraftedPolicyMixin, SmolVLAPolicy):
    adapter = ADAPTER

    def __init__(self, config, graft=None, **kwargs):
        SmolVLAPolicy.__init__(self, config, **kwargs)
        self._init_graft(graft)
