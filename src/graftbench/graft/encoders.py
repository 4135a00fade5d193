"""The candidate encoders: registry entries (registry/encoders.yaml) built as timm models with
one uniform API.

An entry's `model` section names the timm architecture, where to read its feature map (the
*tap*), its create kwargs and where LoRA goes under protocol P2; which weights it loads is the profile's `encoders.<name>.pretrained_tag`, timm's full
`<architecture>.<tag>` (never timm's default tag: for SigLIP-B/16 that is SigLIP 2, not the study's
SigLIP). `build_encoder(name, pretrained_tag=...)` returns an `Encoder` whose `features(x)` is always
a (B, C, H, W) grid, whatever the architecture. The taps and loaded parameter counts are documented
at the top of registry/encoders.yaml.

`facts` (the confound table's ImageNet figures) and `display` (the name tables print, the colour
figures draw) are separate sections, so a stage that builds an encoder does not hold them in its
key. `native` is the entry of the backbone's own tower (protocols native /
native_through_interface): named and coloured like a candidate, built by the backbone. An entry
whose `model` names an `extractor` is a planted-information rung of the calibration ladder
(graft.rungs): built there, with the same interface and no weights.

Adding an encoder: an entry in registry/encoders.yaml and the profile's `encoders.<name>` block
(with its pretrained tag); freeze.yaml's `axes.encoder` and `encoder_weights` too if it is part of
the pre-registered study (docs/grafting.md). Only its own cells and the stages that read every
entry re-run.
"""

from __future__ import annotations

import hashlib
import importlib
from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn

from ..engine import registry
from ..registry_schema import NATIVE, EncoderModel

__all__ = ["NATIVE", "Encoder", "add_lora", "build_encoder", "colour", "display_name", "facts", "model_entry"]


def _vit_attention(name: str, module: nn.Module) -> bool:
    return isinstance(module, nn.Linear) and name.endswith(("attn.qkv", "attn.proj"))


def _pointwise(name: str, module: nn.Module) -> bool:
    """Channel mixers of conv nets (1x1, ungrouped) and the attention projections of hybrids."""
    if isinstance(module, nn.Conv2d):
        return module.kernel_size == (1, 1) and module.groups == 1
    return isinstance(module, nn.Linear) and name.endswith(("qkv", "proj"))


LORA_TARGETS: dict[str, Callable[[str, nn.Module], bool]] = {
    "none": lambda name, module: False,
    "vit_attention": _vit_attention,
    "pointwise": _pointwise,
}


def model_entry(name: str) -> EncoderModel:
    """The `model` section of a registry entry (what defines the encoder's output)."""
    data = registry.section("encoders", name, "model")
    if data is None:
        raise KeyError(f"unknown encoder '{name}'; see registry/encoders.yaml")
    return EncoderModel(**data)


def display_name(name: str | None) -> str:
    """What tables and legends print for an encoder (its study name if it is not registered)."""
    display = registry.section("encoders", name, "display") if name else None
    return display["name"] if display else (name or "--")


def colour(name: str) -> str | None:
    display = registry.section("encoders", name, "display")
    return display.get("colour") if display else None


def facts(name: str) -> dict:
    """The confound table's facts of an encoder (ImageNet top-1 and its protocol, pretraining)."""
    return registry.section("encoders", name, "facts") or {}


def check_tag(name: str, architecture: str, pretrained_tag: str | None) -> str:
    """The pinned `<architecture>.<tag>`, refused if missing, of another architecture, or unknown
    to timm (so nothing ever resolves through timm's default tag)."""
    import timm

    field = f"encoders.{name}.pretrained_tag"
    if not pretrained_tag:
        raise ValueError(f"{field} is not set: pin timm's full pretrained tag ({architecture}.<tag>; see freeze.yaml)")
    arch, _, tag = pretrained_tag.partition(".")
    if arch != architecture or not tag:
        raise ValueError(f"{field} is {pretrained_tag!r}: it must be {architecture}.<tag> (registry/encoders.yaml)")
    known = timm.list_pretrained(architecture)
    if pretrained_tag not in known:
        raise ValueError(f"{field}: timm {timm.__version__} has no {pretrained_tag!r}; its tags: {known}")
    return pretrained_tag


class Encoder(nn.Module):
    """A frozen timm model that returns its feature grid (B, C, H, W). Always in eval mode.
    `pretrained_tag` and `hf_hub_id` say which weights it stands for (with random weights: whose
    architecture and pretrained config)."""

    def __init__(self, name: str, spec: EncoderModel, model: nn.Module, pretrained_tag: str):
        super().__init__()
        self.name = name
        self.spec = spec
        self.model = model
        self.pretrained_tag = pretrained_tag
        self.hf_hub_id = model.pretrained_cfg.get("hf_hub_id")
        self.channels = self._probe_channels()
        self.mean = tuple(model.pretrained_cfg["mean"])
        self.std = tuple(model.pretrained_cfg["std"])

    def _probe_channels(self) -> int:
        if self.spec.tap == "last_stage":
            return self.model.feature_info[-1]["num_chs"]
        return self.model.num_features

    def train(self, mode: bool = True):
        # BatchNorm statistics and dropout stay frozen, also when LoRA (P2) trains inside
        return super().train(False)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        m = self.model
        if self.spec.tap == "tokens":
            tokens = m.forward_features(x)[:, m.num_prefix_tokens :]
            b, n, c = tokens.shape
            side = int(round(n**0.5))
            return tokens.transpose(1, 2).reshape(b, c, side, side)
        if self.spec.tap == "last_stage":
            return m.forward_intermediates(x, indices=[-1], intermediates_only=True)[-1]
        return m.forward_features(x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.features(x)


def build_encoder(
    name: str,
    pretrained: bool = False,
    weights_file: str | Path | None = None,
    weights_sha256: str | None = None,
    *,
    pretrained_tag: str | None,
) -> Encoder:
    """timm model by study name at its pinned `<architecture>.<tag>`; `pretrained` from the hub
    (at the lock's commit), or from a local file checked by sha256; else random weights. A
    registry entry with an `extractor` is a planted-information rung instead (graft.rungs.Rung: the
    same interface, no weights)."""
    import timm

    spec = model_entry(name)
    if spec.is_rung:  # a planted-information rung: no architecture, no weights
        if pretrained or weights_file or pretrained_tag:
            raise ValueError(
                f"encoders.{name}: a planted-information rung has no weights: set pretrained: false and no pretrained_tag"
            )
        # by the entry's `code` (graftbench.graft.rungs), not an import here: so the rungs' code is in
        # the keys of the cells that use a rung, not of every encoder's (docs/design.md, Registries)
        return importlib.import_module(registry.section("encoders", name, "code")).build(name, spec)
    if not spec.timm:
        raise KeyError(f"encoder '{name}' is built by the backbone, not by timm")
    tag = check_tag(name, spec.timm, pretrained_tag)
    kwargs = dict(spec.create_kwargs, num_classes=0)
    if weights_file:
        path = Path(weights_file)
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if weights_sha256 and digest != weights_sha256:
            raise ValueError(f"{path}: sha256 {digest} != expected {weights_sha256}")
        model = timm.create_model(tag, pretrained=True, pretrained_cfg_overlay={"file": str(path)}, **kwargs)
    else:
        overlay = locked_weights(tag) if pretrained else None
        if overlay:
            kwargs["pretrained_cfg_overlay"] = overlay
        model = timm.create_model(tag, pretrained=pretrained, **kwargs)
    enc = Encoder(name, spec, model, tag)
    enc.requires_grad_(False)
    return enc.eval()


def locked_weights(pretrained_tag: str) -> dict | None:
    """While a lock is pinned (graftbench.remote): the tag's weights repository at its locked
    commit, its files checked (`hf_hub_id@<commit>`, which timm resolves through huggingface_hub);
    a repository the lock does not name is refused. None otherwise (timm resolves as usual)."""
    import timm

    from .. import remote

    if not remote.active():
        return None
    hub_id = timm.models.get_pretrained_cfg(pretrained_tag).hf_hub_id
    remote.folder(hub_id)
    return {"hf_hub_id": f"{hub_id}@{remote.revision(hub_id)}"}


def add_lora(encoder: Encoder, rank: int, alpha: int | None = None) -> list[str]:
    """Rank-r LoRA (peft) on the encoder's registry-chosen layers; returns the adapted module names."""
    from peft import LoraConfig, inject_adapter_in_model

    if encoder.spec.is_rung:
        raise ValueError(
            f"{encoder.name}: a planted-information rung has no layers to adapt (LoRA needs a timm encoder)"
        )
    wanted = LORA_TARGETS[encoder.spec.lora]
    targets = [n for n, m in encoder.model.named_modules() if n and wanted(n, m)]
    if not targets:
        raise ValueError(f"{encoder.name}: no LoRA target modules (registry lora: {encoder.spec.lora})")
    config = LoraConfig(r=rank, lora_alpha=alpha or 2 * rank, lora_dropout=0.0, target_modules=targets)
    inject_adapter_in_model(config, encoder.model)
    for n, p in encoder.named_parameters():
        p.requires_grad_("lora_" in n)
    return targets


def parameter_count(module: nn.Module, trainable_only: bool = False) -> int:
    return sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)
