"""pi0.5-3.3B (lerobot `PI05Policy`): tiny offline variant (tiny_patches), modeling (the graft)."""

from __future__ import annotations

import contextlib

from ..base import Built, GraftSpec, construct
from ..features import Features, norm_stats_tensors
from .modeling import ADAPTER, GraftedPI05Policy
from .tiny_patches import tiny_pi05

RELEASED = "lerobot/pi05_base"
LOCAL_VARIANTS = ("tiny",)  # random weights, generated here (tiny_patches)
RESOLUTION = 224  # pi0.5's own input size, also the unified graft size


def build(variant: str, graft, features: Features, norm_stats=None, device: str = "cpu") -> Built:
    """`variant`: 'tiny' (random weights, offline) or a released checkpoint id/folder."""
    from lerobot.policies.pi05 import PI05Config, make_pi05_pre_post_processors

    spec = GraftSpec.from_dict(graft)
    common = features.policy_config(device, image_resolution=(RESOLUTION, RESOLUTION))
    tiny = variant == "tiny"
    with tiny_pi05() if tiny else contextlib.nullcontext():
        local = (
            PI05Config(
                paligemma_variant="tiny_vlm",
                action_expert_variant="tiny_expert",
                tokenizer_max_length=48,
                dtype="float32",
                **common,
            )
            if tiny
            else None
        )
        policy, config = construct(GraftedPI05Policy, variant, local, common, spec)
        pre, post = make_pi05_pre_post_processors(config, dataset_stats=norm_stats_tensors(norm_stats))
    return Built(policy.to(device), pre, post, spec)


__all__ = ["ADAPTER", "GraftedPI05Policy", "LOCAL_VARIANTS", "RELEASED", "build", "tiny_pi05"]
