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
from ..loading import base_construction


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


def hold_in(policy: nn.Module, compute_dtype: str) -> None:
    """SmolVLA's layout in `compute_dtype`. "bf16" is what lerobot holds once it has loaded the VLM
    (SmolVLMWithExpertModel), and what `lerobot/smolvla_base` stores: the VLM bf16
    (`from_pretrained(..., torch_dtype="bfloat16")`) and the expert bf16 (built from the VLM's text
    config, whose dtype transformers then sets to bf16), except the k/v projections of the expert's
    cross-attention layers (every layer but each `self_attn_every_n_layers`-th, with a "cross"
    attention mode), which lerobot re-creates as plain nn.Linear after that, in torch's default
    fp32; SmolVLA's own projections (state, action, time) fp32. "fp32": everything fp32."""
    vlm_with_expert = policy.model.vlm_with_expert
    dtype = torch.bfloat16 if compute_dtype == "bf16" else torch.float32
    vlm_with_expert.vlm.to(dtype)
    vlm_with_expert.lm_expert.to(dtype)
    if "cross" in vlm_with_expert.attention_mode:
        every = vlm_with_expert.self_attn_every_n_layers
        for index, layer in enumerate(vlm_with_expert.lm_expert.layers):
            if not (every > 0 and index % every == 0):
                layer.self_attn.k_proj.float()
                layer.self_attn.v_proj.float()


class GraftedSmolVLAPolicy(GraftedPolicyMixin, SmolVLAPolicy):
    adapter = ADAPTER

    def __init__(self, config, graft=None, compute_dtype: str | None = None, empty_base: bool = False, **kwargs):
        """`compute_dtype` (fp32 / bf16; None: as lerobot builds it without the VLM's weights, fp32):
        the frozen weights' layout (`hold_in`), applied before the graft so the graft keeps its own;
        `empty_base`: the base on the meta device, for a checkpoint to fill (loading.base_construction)."""
        with base_construction(config, empty_base):
            SmolVLAPolicy.__init__(self, config, **kwargs)
        if compute_dtype is not None:
            hold_in(self, compute_dtype)
        self._init_graft(graft)
