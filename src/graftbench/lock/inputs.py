"""A profile's remote inputs: which repositories it reads, found from its values alone (no
registry is read, so the check before every run stays cheap), and what a released checkpoint
loads in turn."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING

from ..engine.errors import ConfigError
from ..registry_schema import NATIVE

if TYPE_CHECKING:
    from ..profile_schema import Profile

PI05_TOKENIZER = "google/paligemma-3b-pt-224"  # lerobot.policies.pi05.processor_pi05


@dataclasses.dataclass(frozen=True)
class RemoteInput:
    repo_id: str
    repo_type: str  # "dataset" or "model"
    role: str  # what reads it: "data.suites.spatial", "backbones.smolvla", "encoders.siglip_base", ...
    reads: str = ""  # how the code reads it, a key of graftbench.hub.READS ("" = from the role)
    revision: str | None = None  # a revision the profile pins (data.suites.*.revision); None: resolved

    def reads_as(self) -> str:
        if self.reads:
            return self.reads
        if self.repo_type == "dataset":
            return "dataset"
        if self.role.startswith("encoders."):
            return "timm"
        if self.role.endswith("(vlm_model_name)"):
            return "vlm"
        if self.role.endswith("(tokenizer)"):
            return "tokenizer"
        return "checkpoint"


def remote_inputs(profile: Profile) -> list[RemoteInput]:
    """The profile's direct remote inputs (what they load in turn is found while locking).
    Cheap for a profile without any (every run calls it): nothing heavy is imported then."""
    data = profile.data
    out = [
        RemoteInput(suite.repo_id, "dataset", f"data.suites.{name}", "dataset", suite.revision or None)
        for name, suite in data.suites.items()
        if suite.kind == "hub" and not data.source
    ]
    for name, backbone in profile.backbones.items():
        variant = backbone.variant
        if "/" in variant and not Path(variant).exists():  # a hub id ("org/name"), not a local variant or folder
            out.append(RemoteInput(variant, "model", f"backbones.{name}", "checkpoint"))
    for name, encoder in profile.encoders.items():
        if encoder.pretrained and not encoder.weights_file and name != NATIVE:
            tag = encoder.pretrained_tag
            out.append(RemoteInput(timm_hub_id(name, tag), "model", f"encoders.{name} ({tag})", "timm"))
    return out


def timm_hub_id(name: str, pretrained_tag: str | None) -> str:
    """The hub repository of a pinned timm tag (`vit_base_patch16_siglip_224.webli` ->
    `timm/vit_base_patch16_siglip_224.webli`), from the profile's value alone."""
    import timm

    field = f"encoders.{name}.pretrained_tag"
    if not pretrained_tag or "." not in pretrained_tag:
        raise ConfigError(
            "profile",
            field,
            f"{pretrained_tag!r} is not timm's full <architecture>.<tag>",
            "pin it (freeze.yaml encoder_weights)",
        )
    try:
        cfg = timm.models.get_pretrained_cfg(pretrained_tag, allow_unregistered=False)
    except RuntimeError as exc:  # timm: "Invalid pretrained tag (...)"
        raise ConfigError(
            "profile", field, str(exc), f"one of timm's tags: {timm.list_pretrained(pretrained_tag.split('.')[0])}"
        ) from None
    if cfg is None or not cfg.hf_hub_id:
        raise ConfigError(
            "profile",
            field,
            f"timm names no hub repository for {pretrained_tag}",
            "give encoders.<name>.weights_file and weights_sha256 instead",
        )
    return cfg.hf_hub_id


def loaded_in_turn(entry: RemoteInput, files_dir: Path) -> list[RemoteInput]:
    """What a locked backbone checkpoint loads itself: SmolVLA its VLM, pi0.5 its tokenizer."""
    config = Path(files_dir) / "config.json"
    return _loaded_in_turn(entry, json.loads(config.read_text()) if config.is_file() else {})


def _loaded_in_turn(entry: RemoteInput, released: dict) -> list[RemoteInput]:
    """From a checkpoint's config.json as released (`released`)."""
    if released.get("type") == "smolvla" and released.get("vlm_model_name"):
        return [RemoteInput(released["vlm_model_name"], "model", f"{entry.role} (vlm_model_name)", "vlm")]
    if released.get("type") == "pi05":
        return [RemoteInput(PI05_TOKENIZER, "model", f"{entry.role} (tokenizer)", "tokenizer")]
    return []
