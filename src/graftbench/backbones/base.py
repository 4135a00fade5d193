"""What every backbone provides, and the backbone-independent grafting machinery.

A backbone module (smolvla/, pi05/) supplies an `Adapter`: where its single visual entry point
lives, its width and native token count, its native tower and connector, and how to build its
config, policy and processors. `apply_graft` then does the same thing for every backbone:

1. build a `GraftedVision` (candidate encoder, or the native tower's tokens) + interface head;
2. register it on the module that owns `embed_image` and swap that module's class for a
   subclass whose `embed_image` calls it, so the language model and action expert receive
   exactly the native token count and width (a class swap, not an instance attribute: a method
   on the class is what every caller resolves);
3. drop the native tower/connector the protocol no longer uses;
4. freeze everything, then unfreeze what the protocol trains.

The policy classes graft in `__init__` and record the `GraftSpec` in `graft.json` beside the
checkpoint; `from_pretrained` re-applies it and loads strictly, so a grafted checkpoint can never
silently come back with a random tower (lerobot's own loader is non-strict).

Building a policy from a released checkpoint (the settings the recipe fixes, the compute-dtype
layout, loading the file tensor by tensor) is loading.py's job.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from torch import nn

from ..graft.encoders import add_lora, build_encoder
from ..graft.interface import GraftedVision, InterfaceSpec
from ..graft.protocols import protocol as get_protocol

GRAFT_FILE = "graft.json"
ENCODER_INIT_SEED = 0


@dataclasses.dataclass(frozen=True)
class GraftSpec:
    protocol: str = "P1"
    encoder: str = "native"
    grid: int = 8
    pretrained: bool = False
    pretrained_tag: str | None = None  # timm's `<architecture>.<tag>` of the candidate encoder
    weights_file: str | None = None
    weights_sha256: str | None = None
    normalisation: str = "unified"
    lora_rank: int = 8
    seed: int = 0  # initialises the trainable head (and LoRA); not the frozen weights
    input_size: int | None = None  # the candidate encoder's input side (None: the frame as served)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict | GraftSpec) -> GraftSpec:
        return d if isinstance(d, GraftSpec) else cls(**d)

    @property
    def uses_candidate_encoder(self) -> bool:
        return get_protocol(self.protocol).vision == "encoder"


@dataclasses.dataclass
class Adapter:
    """Backbone-specific facts the grafting machinery needs (see smolvla/ and pi05/)."""

    name: str
    vision_owner: Callable[[nn.Module], nn.Module]  # policy -> module with embed_image
    width: Callable[[nn.Module], int]  # policy -> hidden size of image tokens
    native_tokens: Callable[[nn.Module, torch.Tensor], torch.Tensor]  # owner, image -> (B, N, C) tower tokens
    native_channels: Callable[[nn.Module], int]
    native_connector: Callable[[nn.Module], nn.Module]  # owner -> the native projection
    drop_native: Callable[[nn.Module, bool], None]  # owner, keep_tower -> remove unused modules
    # policy, checkpoint keys -> {policy key: checkpoint key}: how lerobot's own loader renames a
    # released checkpoint's keys (None: unchanged)
    remap_keys: Callable[[nn.Module, list[str]], dict[str, str]] | None = None


_GRAFTED_CLASSES: dict[type, type] = {}


def _grafted_class(base: type) -> type:
    if base not in _GRAFTED_CLASSES:

        def embed_image(self, image: torch.Tensor) -> torch.Tensor:
            return self.grafted_vision(image)

        _GRAFTED_CLASSES[base] = type(f"Grafted{base.__name__}", (base,), {"embed_image": embed_image})
    return _GRAFTED_CLASSES[base]


def apply_graft(policy: nn.Module, adapter: Adapter, spec: GraftSpec) -> None:
    proto = get_protocol(spec.protocol)
    owner = adapter.vision_owner(policy)
    if proto.vision == "native":
        pass  # the unmodified tower and connector
    elif proto.vision == "native_tower":
        torch.manual_seed(spec.seed)
        iface = InterfaceSpec(adapter.native_channels(owner), adapter.width(policy), spec.grid)
        _install(owner, GraftedVision(iface, None, tower_fn=lambda image: adapter.native_tokens(owner, image)))
        adapter.drop_native(owner, True)
    else:
        encoder = frozen_encoder(spec)
        torch.manual_seed(spec.seed)
        if proto.lora:
            add_lora(encoder, spec.lora_rank)
        iface = InterfaceSpec(
            encoder.channels,
            adapter.width(policy),
            spec.grid,
            proto.pool,
            spec.normalisation,
            proto.image_control,
            spec.input_size,
        )
        _install(owner, GraftedVision(iface, encoder))
        adapter.drop_native(owner, False)
    set_trainable(policy, adapter, spec)


def frozen_encoder(spec: GraftSpec):
    """The cell's candidate encoder. A random-weight one (pretrained=False) is drawn from a fixed
    seed, so it is the same in every cell and every process, like released weights."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(ENCODER_INIT_SEED)
        return build_encoder(
            spec.encoder, spec.pretrained, spec.weights_file, spec.weights_sha256, pretrained_tag=spec.pretrained_tag
        )


def _install(owner: nn.Module, vision: GraftedVision) -> None:
    owner.add_module("grafted_vision", vision)
    owner.__class__ = _grafted_class(type(owner))


def set_trainable(policy: nn.Module, adapter: Adapter, spec: GraftSpec) -> list[str]:
    """Freeze every parameter, then unfreeze what the protocol trains; returns their names."""
    proto = get_protocol(spec.protocol)
    owner = adapter.vision_owner(policy)
    policy.requires_grad_(False)
    if proto.vision == "native":
        adapter.native_connector(owner).requires_grad_(True)
    else:
        owner.grafted_vision.head.requires_grad_(True)
        if proto.lora:
            for n, p in owner.grafted_vision.encoder.named_parameters():
                p.requires_grad_("lora_" in n)
    return [n for n, p in policy.named_parameters() if p.requires_grad]


def trainable_parameter_count(policy: nn.Module) -> int:
    return sum(p.numel() for p in policy.parameters() if p.requires_grad)


class GraftedPolicyMixin:
    """For policy subclasses: graft in __init__, save graft.json, load strictly."""

    adapter: Adapter

    def _init_graft(self, graft: GraftSpec | dict | None) -> None:
        self.graft_spec = GraftSpec.from_dict(graft) if graft is not None else GraftSpec(protocol="native")
        apply_graft(self, self.adapter, self.graft_spec)

    def _save_pretrained(self, save_directory: Path, state_dict=None) -> None:
        super()._save_pretrained(save_directory, state_dict)
        (Path(save_directory) / GRAFT_FILE).write_text(json.dumps(self.graft_spec.to_dict(), indent=1, sort_keys=True))

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path, *, config=None, **kwargs: Any):
        """Re-graft from graft.json, then load strictly: any missing or unexpected key raises.

        Implemented here rather than through lerobot's loaders: PreTrainedPolicy.from_pretrained
        is non-strict, and PI05Policy.from_pretrained catches a failed load and keeps going
        with random weights.
        """
        from lerobot.configs.policies import PreTrainedConfig
        from safetensors.torch import load_model

        path = Path(pretrained_name_or_path)
        graft_file = path / GRAFT_FILE
        if not graft_file.is_file():
            raise FileNotFoundError(
                f"{graft_file}: not a graftbench checkpoint (no {GRAFT_FILE}); "
                f"released base checkpoints are loaded with load_base_weights()"
            )
        config = config or PreTrainedConfig.from_pretrained(path)
        policy = cls(config, graft=json.loads(graft_file.read_text()), **kwargs)
        load_model(policy, str(path / "model.safetensors"), strict=True, device=str(config.device or "cpu"))
        return policy.to(config.device).eval()


@dataclasses.dataclass
class Built:
    """A grafted policy with the lerobot processors that feed it and read its output.

    The layout rule: a policy is held in `compute_dtype` (frozen weights; what it trains stays
    fp32) and every forward of it runs under `precision`'s autocast on `device`, whatever calls it
    (training, evaluation, `token_grid`, a zero-image grid, an exported policy's `select_action`).
    In the bf16 layout the fp32 trained modules meet bf16 frozen ones (SmolVLA's native connector
    reads the bf16 tower), and only autocast's matmuls accept both: a forward outside `autocast()`
    fails there. `recipe.precision.compute_dtype` refuses a bf16 layout without bf16 autocast."""

    policy: nn.Module
    preprocessor: Any
    postprocessor: Any
    spec: GraftSpec
    compute_dtype: str = "fp32"  # the layout its frozen weights are held in (COMPUTE_DTYPES)
    load: dict | None = None  # a released checkpoint's load report (load_base_file); None: local random weights
    device: str = "cpu"
    precision: str = "fp32"  # the autocast of every forward (recipe.precision.PRECISIONS)
    settings: dict = dataclasses.field(default_factory=dict)  # the config settings the recipe fixes (recipe_settings)

    @property
    def vision(self) -> GraftedVision | None:
        return getattr(self.policy.adapter.vision_owner(self.policy), "grafted_vision", None)

    def autocast(self):
        """The context every forward of this policy runs in (the layout rule above)."""
        from ..recipe.precision import autocast

        return autocast(torch.device(self.device).type, self.precision)

    def token_grid(self) -> str:
        """ "<tokens>x<width>" of one camera's image tokens as the language model receives them
        (e.g. 64x960 for SmolVLA, 256x2048 for pi0.5): one zero image through `embed_image`."""
        cfg = self.policy.config
        side = (getattr(cfg, "resize_imgs_with_padding", None) or getattr(cfg, "image_resolution", None))[0]
        owner = self.policy.adapter.vision_owner(self.policy)
        with torch.no_grad(), self.autocast():
            tokens = owner.embed_image(torch.zeros(1, 3, side, side, device=self.device))
        return f"{tokens.shape[1]}x{tokens.shape[2]}"
