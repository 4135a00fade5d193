"""Building a grafted policy from a released checkpoint: the config settings the recipe fixes
(`RECIPE_SETTINGS`) and records, the compute-dtype layout its frozen weights are held in, the base
constructed on the meta device and filled from the file tensor by tensor with the base-loading
rule (only the graft's own parameters may be missing, only the removed native modules' be
unexpected), and `construct`, which does all of it for a backbone's `build`.
"""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

import torch
from torch import nn

from .base import Adapter, GraftSpec

# ---- settings a released config.json could carry ----------------------------------------------
# The recipe overrides device, chunk, features and resolution on a released config; these are the
# other settings a config.json may set that change what a cell computes or costs. Each is fixed
# here, for a released checkpoint and a local variant alike, and recorded (base.json, the rows):
#   compile_model           False: torch.compile wraps forward at construction, before the graft
#                           swaps embed_image, and makes the first steps minutes long
#   gradient_checkpointing  False (pi0.5): the paper's peaks and times are without recompute; the
#                           gradient reaches the head through the frozen VLM either way
# Read and recorded, not set (lerobot's own choices, which the study keeps): the flow-matching
# decoding steps (SmolVLA num_steps, pi0.5 num_inference_steps) and SmolVLA's KV cache, which
# evaluation's sampling depends on; lerobot's freeze flags (the graft sets requires_grad itself);
# and the attention implementation transformers built the modules with. A config cannot choose
# the language models' attention in either policy: SmolVLA's layers call lerobot's own eager
# attention, and pi0.5 switches its Gemma models to eager when it samples.
RECIPE_SETTINGS = {"compile_model": False, "gradient_checkpointing": False}
RECORDED_SETTINGS = ("num_steps", "num_inference_steps", "use_cache", "freeze_vision_encoder", "train_expert_only")


def fix_settings(config) -> None:
    """Set RECIPE_SETTINGS on a policy config (those of its fields it has) before it is built."""
    for name, value in RECIPE_SETTINGS.items():
        if hasattr(config, name):
            setattr(config, name, value)


def recipe_settings(policy: nn.Module) -> dict:
    """What RECIPE_SETTINGS and RECORDED_SETTINGS are on a built policy, and its attention
    implementations as transformers records them, for base.json and the results rows."""
    config = policy.config
    out = {n: getattr(config, n) for n in (*RECIPE_SETTINGS, *RECORDED_SETTINGS) if hasattr(config, n)}
    attention = sorted(
        {
            str(m.config._attn_implementation)
            for m in policy.modules()
            if getattr(getattr(m, "config", None), "_attn_implementation", None) is not None
        }
    )
    out["attn_implementation"] = ",".join(attention)
    return out


def released_checkpoint(repo_or_dir: str):
    """A released checkpoint's config and the path of its weights: at the locked commit with its
    files checked while a lock is pinned (graftbench.remote), else a local copy or the hub."""
    from lerobot.configs.policies import PreTrainedConfig

    from .. import remote

    if Path(repo_or_dir).is_dir():
        folder = Path(repo_or_dir)
    elif remote.active():
        folder = remote.folder(repo_or_dir)
    else:  # an unlocked hub id (tests, exploration): what the hub serves today
        from huggingface_hub import snapshot_download

        folder = Path(snapshot_download(repo_or_dir))
    return PreTrainedConfig.from_pretrained(folder), folder / "model.safetensors"


# ---- compute dtype and loading ----------------------------------------------------------------
# The dtype a backbone's frozen weights are held in while a cell runs (`backbones.<name>.cuda_dtype`
# on CUDA, train.precision elsewhere: recipe.precision.compute_dtype). "bf16" is lerobot's own bf16
# layout of each policy (pi0.5: PI05Config.dtype; SmolVLA: its VLM and expert), not a blanket cast.
COMPUTE_DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16}


@contextlib.contextmanager
def base_construction(config, empty: bool):
    """Construct a released policy's base with its parameters on the meta device when `empty`: no
    memory and no random draw for weights the checkpoint overwrites (accelerate's
    init_empty_weights; buffers stay real, so the values computed at construction, such as rotary
    frequencies, survive). lerobot moves the model to `config.device` at the end of __init__,
    which meta tensors cannot do: the device is set aside meanwhile (`build` moves the policy)."""
    if not empty:
        yield
        return
    from accelerate import init_empty_weights

    device = config.device
    config.device = None
    try:
        with init_empty_weights(include_buffers=False):
            yield
    finally:
        config.device = device


def train_in_fp32(policy: nn.Module) -> None:
    """Keep what a protocol trains in fp32 whatever the compute dtype (mixed precision's master
    weights: AdamW steps of lr 1e-4 are below bf16's resolution on most weights)."""
    for p in policy.parameters():
        if p.requires_grad and p.dtype != torch.float32:
            p.data = p.data.float()


def held_dtypes(policy: nn.Module) -> dict[str, int]:
    """{safetensors dtype name: parameter count} of a policy as it is held now."""
    from ..safetensors_stream import NAME

    out: dict[str, int] = {}
    for p in policy.parameters():
        out[NAME[p.dtype]] = out.get(NAME[p.dtype], 0) + p.numel()
    return dict(sorted(out.items()))


def load_base_weights(policy: nn.Module, state_dict: dict[str, torch.Tensor]) -> None:
    """Load a released (ungrafted) checkpoint into a grafted policy.

    The only keys allowed to be missing are the graft's own (new) parameters, and the only
    unexpected keys are those of the native modules the protocol removed; anything else
    (a renamed layer, a shape mismatch) is an error rather than a silently random weight.
    """
    own = policy.state_dict()
    missing = sorted(set(own) - set(state_dict))
    unexpected = sorted(set(state_dict) - set(own))
    bad_missing = [k for k in missing if ".grafted_vision." not in k]
    bad_unexpected = [k for k in unexpected if not any(r in k for r in REMOVED_NATIVE)]
    if bad_missing or bad_unexpected:
        raise RuntimeError(f"base checkpoint does not fit: missing {bad_missing[:5]}, unexpected {bad_unexpected[:5]}")
    policy.load_state_dict({k: v for k, v in state_dict.items() if k in own}, strict=False)


def load_base_file(policy: nn.Module, path: Path, adapter: Adapter, dropped=lambda key: False) -> dict:
    """Load a released checkpoint file into a grafted policy, tensor by tensor, with
    load_base_weights' rule: only the graft's own parameters may be missing, and only the removed
    native modules' (or a key `dropped` accepts: layers a declared depth reduction left out) may be
    unexpected. Returns what was read and how it is held (for the run's log and notes).

    Each tensor is read, cast to the dtype of the parameter it fills (the policy's compute-dtype
    layout, whatever mix of F32 and BF16 the file has) and put in place: a parameter still on the
    meta device (base_construction) is replaced by it, a real one is copied into. The safetensors
    file is opened per tensor so that only one tensor's pages are mapped at a time: a mapping held
    across the loop counts the whole file as resident (14.5 GB for pi0.5). The peak is the policy
    as held plus one tensor, never a second copy of the checkpoint."""
    from safetensors import safe_open

    from ..safetensors_stream import NAME, dtype_counts, read_header

    t0 = time.perf_counter()
    own = policy.state_dict(keep_vars=True)
    names = [k for k in read_header(path) if k != "__metadata__"]
    mapping = adapter.remap_keys(policy, names) if adapter.remap_keys else {k: k for k in names}
    missing = sorted(set(own) - set(mapping))
    unexpected = sorted(k for k in set(mapping) - set(own) if not dropped(k))
    bad_missing = [k for k in missing if ".grafted_vision." not in k]
    bad_unexpected = [k for k in unexpected if not any(r in k for r in REMOVED_NATIVE)]
    if bad_missing or bad_unexpected:
        raise RuntimeError(
            f"{path}: base checkpoint does not fit: missing {bad_missing[:5]}, unexpected {bad_unexpected[:5]}"
        )
    aliases: dict[int, list[str]] = {}  # a tied parameter answers to several names: all get the new tensor
    for name, p in policy.named_parameters(remove_duplicate=False):
        aliases.setdefault(id(p), []).append(name)
    read: dict[str, int] = {}
    with torch.no_grad():
        for key in sorted(set(own) & set(mapping)):
            target = own[key]
            with safe_open(str(path), framework="pt") as f:
                stored = f.get_tensor(mapping[key])
                read[NAME[stored.dtype]] = read.get(NAME[stored.dtype], 0) + stored.numel()
                if target.is_meta:  # a copy: the stored tensor is a view of the file's mapping
                    _put(policy, aliases.get(id(target), [key]), target, stored.to(target.dtype, copy=True))
                else:
                    target.copy_(stored)
                del stored
    still_meta = [n for n, t in policy.state_dict(keep_vars=True).items() if t.is_meta]
    if still_meta:
        raise RuntimeError(f"{path}: the checkpoint left {len(still_meta)} tensors unset: {still_meta[:5]}")
    return {
        "file": dtype_counts(path),
        "read": dict(sorted(read.items())),
        "load_s": round(time.perf_counter() - t0, 1),
    }


def _put(policy: nn.Module, names: list[str], old: torch.Tensor, value: torch.Tensor) -> None:
    """Replace the meta tensor `old` by `value` under every name it has (a tied weight has several)."""
    new = nn.Parameter(value, requires_grad=old.requires_grad) if isinstance(old, nn.Parameter) else value
    for name in names:
        owner, _, attr = name.rpartition(".")
        module = policy.get_submodule(owner)
        if isinstance(new, nn.Parameter):
            module.register_parameter(attr, new)
        else:
            module.register_buffer(attr, new, persistent=True)


REMOVED_NATIVE = ("vision_model.", "connector.", "vision_tower.", "multi_modal_projector.")


def construct(
    policy_cls,
    variant: str,
    local_config,
    common: dict,
    spec: GraftSpec,
    dropped=lambda key: False,
    adjust=None,
    compute_dtype: str = "fp32",
):
    """The grafted policy from a local config (random weights), or from the released checkpoint
    `variant` with the run's features and sizes (`common`) set on its config, then `adjust(config)`
    (what the checkpoint loads in turn, at its locked commit); its frozen weights held in
    `compute_dtype`'s layout, what it trains in fp32 -> (policy, config, load report or None).

    A released checkpoint's base is built on the meta device and filled from the file tensor by
    tensor (load_base_file): no random initialisation, no second copy."""
    if local_config is not None:
        fix_settings(local_config)
        policy = policy_cls(local_config, graft=spec, compute_dtype=compute_dtype)
        train_in_fp32(policy)
        return policy, local_config, None
    config, weights = released_checkpoint(variant)
    for k, v in common.items():
        setattr(config, k, v)
    if adjust is not None:
        adjust(config)
    fix_settings(config)
    policy = policy_cls(config, graft=spec, compute_dtype=compute_dtype, empty_base=True)
    train_in_fp32(policy)  # before the load: a trained tensor is read straight into fp32, not via bf16
    report = load_base_file(policy, weights, policy_cls.adapter, dropped)
    report["held"] = held_dtypes(policy)
    report["compute_dtype"] = compute_dtype
    return policy, config, report
