"""pi0.5-3.3B (lerobot `PI05Policy`): tiny offline variant (tiny_patches), modeling (the graft)."""

from __future__ import annotations

import contextlib
import functools
import json
import re
from pathlib import Path

from ..base import Built, GraftSpec
from ..features import Features, norm_stats_tensors
from ..loading import construct
from .modeling import ADAPTER, LEROBOT_DTYPE, GraftedPI05Policy
from .tiny_patches import is_tiny, tiny_pi05

RELEASED = "lerobot/pi05_base"
TOKENIZER = "google/paligemma-3b-pt-224"  # what lerobot's pi0.5 processor loads (processor_pi05)
LOCAL_VARIANTS = ("tiny",)  # random weights, generated here (tiny_patches)
RESOLUTION = 224  # pi0.5's own input size, also the unified graft size
GEMMA_LAYER = re.compile(r"(language_model|gemma_expert\.model)\.layers\.(\d+)\.")


def build(
    variant: str,
    graft,
    features: Features,
    norm_stats=None,
    device: str = "cpu",
    layers=None,
    compute_dtype: str = "fp32",
) -> Built:
    """`variant`: 'tiny' (random weights, offline) or a released checkpoint id/folder (a folder of a
    tiny checkpoint too: tests). `layers`: keep only the first N layers of the Gemma VLM and of the
    expert (a declared rehearsal deviation; the joint attention needs both at the same depth); None
    keeps all 18. `compute_dtype`: the frozen weights' layout (PI05Config.dtype, lerobot's own)."""
    from lerobot.policies.pi05 import PI05Config, make_pi05_pre_post_processors

    spec = GraftSpec.from_dict(graft)
    common = features.policy_config(device, image_resolution=(RESOLUTION, RESOLUTION))
    tiny = variant == "tiny"
    if layers is not None and tiny:
        raise ValueError("backbones.pi05.layers applies to a released checkpoint, not to the tiny variant")
    with tiny_pi05() if tiny or _tiny_folder(variant) else _released(layers):
        local = (
            PI05Config(
                paligemma_variant="tiny_vlm",
                action_expert_variant="tiny_expert",
                tokenizer_max_length=48,
                dtype=LEROBOT_DTYPE[compute_dtype],
                **common,
            )
            if tiny
            else None
        )
        dropped = (lambda key: bool((m := GEMMA_LAYER.search(key)) and int(m.group(2)) >= layers)) if layers else None
        policy, config, load = construct(
            GraftedPI05Policy,
            variant,
            local,
            common,
            spec,
            dropped=dropped or (lambda k: False),
            compute_dtype=compute_dtype,
        )
        pre, post = make_pi05_pre_post_processors(config, dataset_stats=norm_stats_tensors(norm_stats))
    return Built(policy.to(device), pre, post, spec, compute_dtype, load)


def _tiny_folder(variant: str) -> bool:
    """A local checkpoint folder of the tiny architecture (its config needs the tiny patches to parse)."""
    config = Path(variant) / "config.json"
    return config.is_file() and is_tiny(json.loads(config.read_text()).get("paligemma_variant", ""))


@contextlib.contextmanager
def _released(layers: int | None):
    """A released pi0.5: its tokenizer at the locked commit while a lock is pinned
    (graftbench.remote), and the Gemma depth cut to `layers` when one is given."""
    import lerobot.policies.pi05.modeling_pi05 as mp
    import lerobot.policies.pi05.processor_pi05 as pp

    from ... import remote

    stock_get, stock_step = mp.get_gemma_config, pp.TokenizerProcessorStep
    if layers is not None:

        def get_gemma_config(variant):
            cfg = stock_get(variant)
            cfg.depth = min(cfg.depth, layers)
            return cfg

        mp.get_gemma_config = get_gemma_config
    if remote.active():
        from transformers import AutoTokenizer

        tokenizer = AutoTokenizer.from_pretrained(remote.folder(TOKENIZER))
        pp.TokenizerProcessorStep = functools.partial(stock_step, tokenizer=tokenizer)
    try:
        yield
    finally:
        mp.get_gemma_config, pp.TokenizerProcessorStep = stock_get, stock_step


def tokenizer_folder(variant: str):
    """The tokenizer of the tiny variant (generated, tiny_patches); None for a released
    checkpoint (the hub's PaliGemma tokenizer, `TOKENIZER`)."""
    from .tiny_patches import tokenizer_dir

    return tokenizer_dir() if variant in LOCAL_VARIANTS else None


__all__ = [
    "ADAPTER",
    "GraftedPI05Policy",
    "LOCAL_VARIANTS",
    "RELEASED",
    "TOKENIZER",
    "build",
    "tiny_pi05",
    "tokenizer_folder",
]
