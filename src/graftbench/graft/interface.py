"""The fixed grafting interface: image -> frozen encoder grid -> pool -> LayerNorm -> Linear.

`GraftedVision` is what a backbone's visual entry point calls instead of its own tower. Its input
is the backbone's image tensor (B, 3, 224, 224) in [-1, 1] (both SmolVLA and pi0.5 scale to that
range); it returns (B, tokens, width), exactly the shape of the native image embedding.

Preprocessing (`normalisation`):
  unified   the backbone's own path, [-1, 1], fed to every encoder (the study's protocol)
  official  each encoder's pretrained mean/std (the follow-up the study names)
Image controls (`image_control`), applied in pixel space [0, 1] before normalisation, at train
and at evaluation alike:
  zero      an all-zero image
  shuffle   a uniform permutation of pixel positions per image, tied across RGB channels (each
            pixel's colour triple moves as one); in eval mode drawn from a generator re-seeded by
            `reset_control_rng(seed)`, so every run sees the same permutations in the same order
Pooling (`pool`), from the encoder grid (B, C, H, W) to grid x grid tokens:
  avg        AdaptiveAvgPool2d -> LayerNorm(C) -> Linear(C, width)          (the study's protocol)
  attn       single-head cross-attention: grid^2 learned queries (width); keys Linear(C, width);
             values are the LayerNorm+Linear projected tokens
  perceiver  LayerNorm+Linear projection, then grid^2 latents and two blocks of
             (cross-attention to the tokens, self-attention, MLP x4), 8 heads
Trainable: the pooling head and the projector. The encoder is frozen (LoRA adapters inside it
train under P2).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math

import torch
from torch import nn
from torch.nn import functional as F

from .encoders import Encoder

CONTROLS = ("none", "zero", "shuffle")
POOLS = ("avg", "attn", "perceiver")
NORMALISATIONS = ("unified", "official")


@dataclasses.dataclass(frozen=True)
class InterfaceSpec:
    channels: int  # encoder grid channels C
    width: int  # backbone hidden size
    grid: int  # output tokens = grid * grid
    pool: str = "avg"
    normalisation: str = "unified"
    image_control: str = "none"
    input_size: int | None = None  # side the encoder sees (bilinear resize first); None: as served

    def __post_init__(self):
        for value, allowed in (
            (self.pool, POOLS),
            (self.normalisation, NORMALISATIONS),
            (self.image_control, CONTROLS),
        ):
            if value not in allowed:
                raise ValueError(f"{value!r} not in {allowed}")


class Projector(nn.Module):
    """Token-wise LayerNorm then one Linear: (B, N, C) -> (B, N, width)."""

    def __init__(self, channels: int, width: int):
        super().__init__()
        self.norm = nn.LayerNorm(channels)
        self.proj = nn.Linear(channels, width)

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        return self.proj(self.norm(tokens))


class AvgPoolHead(nn.Module):
    def __init__(self, s: InterfaceSpec):
        super().__init__()
        self.pool = nn.AdaptiveAvgPool2d(s.grid)
        self.projector = Projector(s.channels, s.width)

    def pooled(self, grid: torch.Tensor) -> torch.Tensor:
        """The frozen part: (B, C, H, W) -> (B, grid^2, C)."""
        return self.pool(grid).flatten(2).transpose(1, 2)

    def forward(self, grid: torch.Tensor) -> torch.Tensor:
        return self.projector(self.pooled(grid))


class AttnPoolHead(nn.Module):
    def __init__(self, s: InterfaceSpec):
        super().__init__()
        self.queries = nn.Parameter(torch.randn(s.grid * s.grid, s.width) * s.width**-0.5)
        self.keys = nn.Linear(s.channels, s.width)
        self.projector = Projector(s.channels, s.width)

    def forward(self, grid: torch.Tensor) -> torch.Tensor:
        tokens = grid.flatten(2).transpose(1, 2)
        k, v = self.keys(tokens), self.projector(tokens)
        attn = torch.softmax(self.queries @ k.transpose(1, 2) / math.sqrt(k.shape[-1]), dim=-1)
        return attn @ v


class _PerceiverBlock(nn.Module):
    def __init__(self, width: int, heads: int = 8):
        super().__init__()
        self.norm_latents, self.norm_tokens = nn.LayerNorm(width), nn.LayerNorm(width)
        self.cross = nn.MultiheadAttention(width, heads, batch_first=True)
        self.norm_self = nn.LayerNorm(width)
        self.self_attn = nn.MultiheadAttention(width, heads, batch_first=True)
        self.norm_mlp = nn.LayerNorm(width)
        self.mlp = nn.Sequential(nn.Linear(width, 4 * width), nn.GELU(), nn.Linear(4 * width, width))

    def forward(self, latents: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        t = self.norm_tokens(tokens)
        latents = latents + self.cross(self.norm_latents(latents), t, t, need_weights=False)[0]
        x = self.norm_self(latents)
        latents = latents + self.self_attn(x, x, x, need_weights=False)[0]
        return latents + self.mlp(self.norm_mlp(latents))


class PerceiverHead(nn.Module):
    def __init__(self, s: InterfaceSpec, blocks: int = 2):
        super().__init__()
        self.projector = Projector(s.channels, s.width)
        self.latents = nn.Parameter(torch.randn(s.grid * s.grid, s.width) * 0.02)
        self.blocks = nn.ModuleList(_PerceiverBlock(s.width) for _ in range(blocks))

    def forward(self, grid: torch.Tensor) -> torch.Tensor:
        tokens = self.projector(grid.flatten(2).transpose(1, 2))
        latents = self.latents.expand(tokens.shape[0], -1, -1)
        for block in self.blocks:
            latents = block(latents, tokens)
        return latents


HEADS = {"avg": AvgPoolHead, "attn": AttnPoolHead, "perceiver": PerceiverHead}


def shuffle_pixels(pixels: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """Permute pixel positions of each image independently; the permutation is shared by R, G, B."""
    b, c, h, w = pixels.shape
    flat = pixels.reshape(b, c, h * w)
    perms = torch.stack([torch.randperm(h * w, generator=generator, device="cpu") for _ in range(b)]).to(pixels.device)
    return torch.gather(flat, 2, perms[:, None, :].expand(b, c, h * w)).reshape(b, c, h, w)


class GraftedVision(nn.Module):
    """Encoder (or, for native-through-interface, the backbone's own tower) + interface head.

    With `encoder=None`, `tower_fn` (image -> (B, N, C) tokens of the backbone's own tower) feeds
    the head; the module then owns only the head, so the tower's weights are not duplicated in
    the state dict.
    """

    def __init__(self, spec: InterfaceSpec, encoder: Encoder | None, tower_fn=None):
        super().__init__()
        if (encoder is None) == (tower_fn is None):
            raise ValueError("give exactly one of encoder and tower_fn")
        self.spec = spec
        self.encoder = encoder
        self.tower_fn = tower_fn
        self.head = HEADS[spec.pool](spec)
        if encoder is not None and spec.normalisation == "official":
            self.register_buffer("mean", torch.tensor(encoder.mean).view(1, 3, 1, 1), persistent=False)
            self.register_buffer("std", torch.tensor(encoder.std).view(1, 3, 1, 1), persistent=False)
        self._eval_rng = torch.Generator().manual_seed(0)
        self.last_pixels: torch.Tensor | None = None  # the encoder's input in pixel space, for inspection
        self._precomputed: list[torch.Tensor] | None = None

    @contextlib.contextmanager
    def precomputed(self, grids_per_camera: list[torch.Tensor]):
        """Serve cached encoder grids (B, C, h, w), one per embed_image call in camera order,
        instead of running the encoder: valid while the encoder is frozen and its input
        deterministic (not under P2 or the shuffle). Every head runs on them as on a fresh grid.
        All must be consumed."""
        if self.encoder is None or self.spec.image_control == "shuffle" or self.encoder_trains():
            raise ValueError("cached encoder grids need a frozen candidate encoder and a deterministic input")
        self._precomputed = list(grids_per_camera)
        try:
            yield
            if self._precomputed:
                raise RuntimeError(f"{len(self._precomputed)} precomputed encoder grids were not used")
        finally:
            self._precomputed = None

    def reset_control_rng(self, seed: int) -> None:
        self._eval_rng = torch.Generator().manual_seed(seed)

    def control(self, image: torch.Tensor) -> torch.Tensor:
        """Backbone image in [-1, 1] -> pixels in [0, 1] with the image control applied."""
        pixels = (image + 1) / 2
        if self.spec.image_control == "zero":
            pixels = torch.zeros_like(pixels)
        elif self.spec.image_control == "shuffle":
            pixels = shuffle_pixels(pixels, None if self.training else self._eval_rng)
        return pixels

    def normalise(self, pixels: torch.Tensor) -> torch.Tensor:
        if self.spec.normalisation == "official":
            return (pixels - self.mean) / self.std
        return pixels * 2 - 1

    def encoder_input(self, image: torch.Tensor) -> torch.Tensor:
        image = image.float()
        size = self.spec.input_size
        if size and image.shape[-1] != size:
            # resize before the control, so a shuffle permutes exactly the pixels the encoder sees
            image = F.interpolate(image, size=(size, size), mode="bilinear", antialias=True, align_corners=False)
        pixels = self.control(image)
        self.last_pixels = pixels.detach()
        return self.normalise(pixels)

    def encoder_trains(self) -> bool:
        """True under P2, where LoRA adapters inside the encoder train."""
        return any(p.requires_grad for p in self.encoder.parameters())

    def grid_features(self, image: torch.Tensor) -> torch.Tensor:
        """The frozen part: (B, 3, H, W) backbone image -> (B, C, h, w) encoder grid."""
        x = self.encoder_input(image)
        if self.encoder_trains():
            return self.encoder(x)
        with torch.no_grad():
            return self.encoder(x)

    def head_forward(self, grid: torch.Tensor) -> torch.Tensor:
        return self.head(grid.float())

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        if self._precomputed is not None:
            grid = self._precomputed.pop(0).to(image.device)
        elif self.encoder is None:
            with torch.no_grad():
                grid = tokens_to_grid(self.tower_fn(image.float()))
        else:
            grid = self.grid_features(image)
        return self.head_forward(grid).to(image.dtype)


def tokens_to_grid(tokens: torch.Tensor) -> torch.Tensor:
    """(B, N, C) square token sequence -> (B, C, sqrt N, sqrt N)."""
    b, n, c = tokens.shape
    side = int(round(n**0.5))
    if side * side != n:
        raise ValueError(f"{n} tokens do not form a square grid")
    return tokens.transpose(1, 2).reshape(b, c, side, side)
