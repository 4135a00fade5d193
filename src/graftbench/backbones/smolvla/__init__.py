"""SmolVLA-450M (lerobot `SmolVLAPolicy`): configuration (variants) and modeling (the graft)."""

from __future__ import annotations

import contextlib
import io

from ..base import Built, GraftSpec
from ..features import Features, norm_stats_tensors
from ..loading import construct
from .configuration import RELEASED, VARIANTS, native_resolution, vlm_dir
from .modeling import ADAPTER, GraftedSmolVLAPolicy

UNIFIED_RESOLUTION = 224
LOCAL_VARIANTS = tuple(VARIANTS)  # random weights, generated here


def build(
    variant: str, graft, features: Features, norm_stats=None, device: str = "cpu", compute_dtype: str = "fp32"
) -> Built:
    """`variant`: 'tiny' / 'real500m' (local, random weights) or a released checkpoint id/folder.
    `compute_dtype`: the frozen weights' layout (modeling.hold_in)."""
    from lerobot.policies.smolvla import SmolVLAConfig, make_smolvla_pre_post_processors

    spec = GraftSpec.from_dict(graft)
    side = UNIFIED_RESOLUTION if spec.uses_candidate_encoder else native_resolution(variant)
    common = features.policy_config(device, resize_imgs_with_padding=(side, side))
    local = (
        SmolVLAConfig(vlm_model_name=str(vlm_dir(variant)), load_vlm_weights=False, **common)
        if variant in VARIANTS
        else None
    )
    # lerobot prints "Reducing the number of VLM layers to N" for every policy it builds: the
    # configured depth, not news to the user, once per cell and worker
    with contextlib.redirect_stdout(io.StringIO()):
        policy, config, load = construct(
            GraftedSmolVLAPolicy, variant, local, common, spec, adjust=_released_config, compute_dtype=compute_dtype
        )
    pre, post = make_smolvla_pre_post_processors(config, dataset_stats=norm_stats_tensors(norm_stats))
    return Built(policy.to(device), pre, post, spec, compute_dtype, load)


def _released_config(config) -> None:
    """A released checkpoint carries every VLM weight SmolVLA keeps (load_base_file refuses a missing
    one), so the VLM is built from its config rather than loaded twice; its config, processor and
    tokenizer come from `vlm_model_name` at the locked commit (graftbench.remote) when one is pinned."""
    from ... import remote

    config.load_vlm_weights = False
    if remote.active():
        config.vlm_model_name = str(remote.folder(config.vlm_model_name))


def tokenizer_folder(variant: str):
    """The tokenizer of a local variant (its generated VLM folder, which SmolVLA's processor
    reads as `vlm_model_name`); None for a released checkpoint (its VLM repository's)."""
    return vlm_dir(variant) if variant in VARIANTS else None


__all__ = [
    "ADAPTER",
    "GraftedSmolVLAPolicy",
    "LOCAL_VARIANTS",
    "RELEASED",
    "VARIANTS",
    "build",
    "tokenizer_folder",
    "vlm_dir",
]
