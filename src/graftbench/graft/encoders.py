"""The candidate encoders: a registry of timm models with one uniform API.

Every entry maps a study name to a timm id, how to build it, where to read its feature map
(the *tap*), and where LoRA goes under protocol P2. `build_encoder(name)` returns an
`Encoder` whose `features(x)` is always a (B, C, H, W) grid, whatever the architecture.

Taps, chosen so that the projector (LayerNorm + Linear C -> backbone width) lands in the study's
0.37M-1.58M range:
  siglip_base   final normed tokens, no prefix token            C=768, 14x14 (dynamic_img_size:
                any input side; at 224 the position table is used as trained)
  dinov2_small  final normed tokens minus the class token       C=384, 16x16 (dynamic_img_size
                keeps the 518-px position table, so the loaded count is the paper's 22.06M)
  fastvit_sa12  last stage, before the 512->1024 `final_conv`   C=512, 7x7 (final_conv stays
                loaded, frozen and unused, so the loaded count is the paper's 10.56M)
  repvit_m1     final features                                  C=384, 7x7
Loaded parameter counts (classifier heads removed): 92.88M, 22.06M, 10.56M, 4.71M.

Each entry also carries the study's vocabulary for it: the name tables print (`display`) and the
colour figures draw it in (`colour`). `NATIVE` is the entry of the backbone's own tower (protocols
native / native_through_interface): it has a name and a colour but is built by the backbone, not
here; `spec()`, `display_name()` and `colour()` know it, `ENCODERS` (the buildable candidates) does
not.

Adding an encoder: add an `EncoderSpec` to `ENCODERS` (and to freeze.yaml's `axes.encoder` if it is
part of the pre-registered study); nothing else changes.

The calibration ladder (`calib_*`, docs/calibration.md) is one architecture behind four fixed
image views (`VIEWS`), so that the order of their scores is known by construction. Those entries
carry `exploratory`: they are outside freeze.yaml's pool, and every cell that uses them is run
and labelled exploratory.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn


@dataclasses.dataclass(frozen=True)
class EncoderSpec:
    name: str
    timm_id: str
    tap: str  # "tokens" (ViT: drop prefix, reshape) or "last_stage" / "features" (CNN grid)
    create_kwargs: dict = dataclasses.field(default_factory=dict)
    lora_targets: Callable[[str, nn.Module], bool] = lambda name, m: False
    # metadata for the confound analysis (paper table; ImageNet protocols differ per encoder)
    imagenet_top1: float | None = None
    imagenet_protocol: str = ""
    pretrain: str = ""
    # how the report names and draws it
    display: str = ""
    colour: str | None = None
    # what the encoder sees of its input (VIEWS): the calibration ladder's knob; "full" otherwise
    view: str = "full"
    view_params: dict = dataclasses.field(default_factory=dict)
    exploratory: str = ""  # why the entry is outside the pre-registered pool ("" : a study candidate)


def _vit_attention(name: str, module: nn.Module) -> bool:
    return isinstance(module, nn.Linear) and name.endswith(("attn.qkv", "attn.proj"))


def _pointwise(name: str, module: nn.Module) -> bool:
    """Channel mixers of conv nets (1x1, ungrouped) and the attention projections of hybrids."""
    if isinstance(module, nn.Conv2d):
        return module.kernel_size == (1, 1) and module.groups == 1
    return isinstance(module, nn.Linear) and name.endswith(("qkv", "proj"))


def _lowpass(x: torch.Tensor, grid: int) -> torch.Tensor:
    """Block means on a grid x grid partition, spread back bilinearly: where things are survives
    only coarsely (which block, and for an object across a block edge, the share in each)."""
    coarse = nn.functional.adaptive_avg_pool2d(x, grid)
    return nn.functional.interpolate(coarse, size=x.shape[-2:], mode="bilinear", align_corners=False)


def _colour(x: torch.Tensor) -> torch.Tensor:
    """Every pixel replaced by the image's saturation-weighted mean colour: the colours present,
    with no layout. Weighting by saturation (max - min over RGB) keeps a coloured object's tint
    from being drowned by a large grey background, which a plain mean would do."""
    sat = x.amax(1, keepdim=True) - x.amin(1, keepdim=True)
    weights = sat / sat.sum((2, 3), keepdim=True).clamp_min(1e-6)
    mean = (x * weights).sum((2, 3), keepdim=True)
    return mean.expand_as(x)


# view name -> fn(normalised pixels (B, 3, H, W), **view_params) -> what the encoder sees
VIEWS: dict[str, Callable[..., torch.Tensor]] = {
    "full": lambda x: x,
    "lowpass": _lowpass,
    "colour": _colour,
    "blind": torch.zeros_like,  # a constant image: the normalisation's mean colour everywhere
}

# The calibration ladder's architecture (random weights): of the four candidates with random
# weights on the smoke matrix, DINOv2-S's cells gained most from the image on both suites
# (RepViT-M1's lost most of the object suite's colour; docs/calibration.md)
CALIBRATION_TIMM_ID = "vit_small_patch14_dinov2"
CALIBRATION = "calibration ladder (docs/calibration.md): a planted order, not a candidate of the study"


def _calibration(view: str, display: str, colour: str, **params) -> EncoderSpec:
    return EncoderSpec(
        f"calib_{view}",
        CALIBRATION_TIMM_ID,
        "tokens",
        {"dynamic_img_size": True},
        display=display,
        colour=colour,
        view=view,
        view_params=params,
        exploratory=CALIBRATION,
    )


ENCODERS: dict[str, EncoderSpec] = {
    s.name: s
    for s in [
        EncoderSpec(
            "siglip_base",
            "vit_base_patch16_siglip_224",
            "tokens",
            {"dynamic_img_size": True},
            _vit_attention,
            76.04,
            "zero-shot",
            "image-text contrastive (sigmoid)",
            display="SigLIP-B/16",
            colour="#1f77b4",
        ),
        EncoderSpec(
            "dinov2_small",
            "vit_small_patch14_dinov2",
            "tokens",
            {"dynamic_img_size": True},
            _vit_attention,
            81.10,
            "linear probe",
            "self-supervised (DINOv2)",
            display="DINOv2-S",
            colour="#ff7f0e",
        ),
        EncoderSpec(
            "fastvit_sa12",
            "fastvit_sa12",
            "last_stage",
            {},
            _pointwise,
            80.85,
            "end-to-end",
            "supervised ImageNet-1k",
            display="FastViT-SA12",
            colour="#2ca02c",
        ),
        EncoderSpec(
            "repvit_m1",
            "repvit_m1",
            "features",
            {},
            _pointwise,
            78.54,
            "end-to-end",
            "supervised ImageNet-1k",
            display="RepViT-M1",
            colour="#d62728",
        ),
        _calibration("full", "calib: full image", "#08306b"),
        _calibration("lowpass", "calib: low-passed", "#2171b5", grid=2),
        _calibration("colour", "calib: colour only", "#6baed6"),
        _calibration("blind", "calib: blind", "#c6dbef"),
    ]
}

# The backbone's own tower: named and coloured like a candidate, built by the backbone (no timm id).
NATIVE = EncoderSpec("native", timm_id="", tap="native", display="native", colour="#7f7f7f")


def spec(name: str) -> EncoderSpec | None:
    """The registry entry of a candidate encoder or of the native tower; None if unknown."""
    return NATIVE if name == NATIVE.name else ENCODERS.get(name)


def display_name(name: str | None) -> str:
    """What tables and legends print for an encoder (its study name if it is not registered)."""
    s = spec(name) if name else None
    return s.display if s and s.display else (name or "--")


def colour(name: str) -> str | None:
    s = spec(name)
    return s.colour if s else None


class Encoder(nn.Module):
    """A frozen timm model that returns its feature grid (B, C, H, W). Always in eval mode."""

    def __init__(self, spec: EncoderSpec, model: nn.Module):
        super().__init__()
        self.spec = spec
        self.model = model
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
        if self.spec.view != "full":
            x = VIEWS[self.spec.view](x, **self.spec.view_params)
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
    name: str, pretrained: bool = False, weights_file: str | Path | None = None, weights_sha256: str | None = None
) -> Encoder:
    """timm model by study name; `pretrained` from the hub, or from a local file checked by sha256."""
    import timm

    if name not in ENCODERS:
        raise KeyError(f"unknown encoder '{name}'; registered: {sorted(ENCODERS)}")
    spec = ENCODERS[name]
    kwargs = dict(spec.create_kwargs, num_classes=0)
    if weights_file:
        path = Path(weights_file)
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if weights_sha256 and digest != weights_sha256:
            raise ValueError(f"{path}: sha256 {digest} != expected {weights_sha256}")
        model = timm.create_model(spec.timm_id, pretrained=True, pretrained_cfg_overlay={"file": str(path)}, **kwargs)
    else:
        overlay = locked_weights(spec.timm_id) if pretrained else None
        if overlay:
            kwargs["pretrained_cfg_overlay"] = overlay
        model = timm.create_model(spec.timm_id, pretrained=pretrained, **kwargs)
    enc = Encoder(spec, model)
    enc.requires_grad_(False)
    return enc.eval()


def locked_weights(timm_id: str) -> dict | None:
    """While a lock is pinned (graftbench.remote): timm's weights repository at its locked commit,
    its files checked (`hf_hub_id@<commit>`, which timm resolves through huggingface_hub); a
    repository the lock does not name is refused. None otherwise (timm resolves as usual)."""
    import timm

    from .. import remote

    if not remote.active():
        return None
    hub_id = timm.models.get_pretrained_cfg(timm_id).hf_hub_id
    remote.folder(hub_id)
    return {"hf_hub_id": f"{hub_id}@{remote.revision(hub_id)}"}


def add_lora(encoder: Encoder, rank: int, alpha: int | None = None) -> list[str]:
    """Rank-r LoRA (peft) on the encoder's registry-chosen layers; returns the adapted module names."""
    from peft import LoraConfig, inject_adapter_in_model

    targets = [n for n, m in encoder.model.named_modules() if n and encoder.spec.lora_targets(n, m)]
    if not targets:
        raise ValueError(f"{encoder.spec.name}: no LoRA target modules")
    config = LoraConfig(r=rank, lora_alpha=alpha or 2 * rank, lora_dropout=0.0, target_modules=targets)
    inject_adapter_in_model(config, encoder.model)
    for n, p in encoder.named_parameters():
        p.requires_grad_("lora_" in n)
    return targets


def parameter_count(module: nn.Module, trainable_only: bool = False) -> int:
    return sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)
