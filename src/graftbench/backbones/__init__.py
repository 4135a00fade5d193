"""Backbones: one folder per released policy (configuration / modeling), listed in
registry/backbones.yaml.

`build(backbone, variant, graft, features, norm_stats)` returns a `Built` policy with its lerobot
pre/post-processors. Adding a backbone: a folder with an `Adapter`, a policy subclass, a `build`
function and its `LOCAL_VARIANTS` (the random-weight variants it generates), and its registry
entry (`code: graftbench.backbones.<name>`); the folder's code joins the keys of that backbone's
cells only, and nothing else changes. A backbone module also names the tokenizer its processor
reads for a local variant (`tokenizer_folder(variant)`), so an exported cell's processor finds it
anywhere.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from ..engine import registry


def backbone_module(name: str):
    code = registry.section("backbones", name, "code")
    if code is None:
        raise KeyError(f"unknown backbone '{name}'; see registry/backbones.yaml")
    return importlib.import_module(code)


def is_local_variant(name: str, variant: str | None) -> bool:
    """True for a variant generated here with random weights (`tiny`, ...), not a released
    checkpoint: a released one is a hub id (`org/name`) or a folder. Decided from the name alone,
    so the stages that only print it (stats, the model card) hold no backbone code in their keys;
    a test checks it against every backbone's LOCAL_VARIANTS."""
    return bool(variant) and "/" not in variant and not Path(variant).exists()


def tokenizer_folder(name: str, variant: str):
    """The generated tokenizer folder a local variant's processor reads (None: a released one's)."""
    return backbone_module(name).tokenizer_folder(variant)


BACKBONE_INIT_SEED = 0


def build(
    name: str,
    variant: str,
    graft,
    features,
    norm_stats=None,
    device: str = "cpu",
    layers: int | None = None,
    compute_dtype: str = "fp32",
    precision: str | None = None,
):
    """The policy with its graft. Random-weight variants are drawn from a fixed seed, so every
    cell of the study grafts onto the same frozen backbone (as with a released checkpoint).
    `layers` (`backbones.<name>.layers`, a declared deviation) is passed only when set.
    `compute_dtype` ("fp32" / "bf16", loading.COMPUTE_DTYPES): the layout the frozen weights are held
    in (recipe.precision.compute_dtype resolves it for the device); what the protocol trains stays fp32.
    `precision`: the autocast every forward of it runs under (None: bf16 for a bf16 layout, which
    needs it, else fp32); see base.Built for the rule."""
    import torch

    from .loading import recipe_settings

    torch.manual_seed(BACKBONE_INIT_SEED)
    extra = {} if layers is None else {"layers": layers}
    built = backbone_module(name).build(
        variant, graft, features, norm_stats, device, compute_dtype=compute_dtype, **extra
    )
    built.device = device
    built.precision = precision or ("bf16" if compute_dtype == "bf16" else "fp32")
    built.settings = recipe_settings(built.policy)
    return built
