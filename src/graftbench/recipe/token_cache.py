"""Encoder feature cache: each frame's frozen-encoder tokens, computed once and reused.

The encoder is frozen and the preprocessing deterministic, so for the average-pool head the
frozen part of the graft -- encoder forward, then AdaptiveAvgPool to the backbone's grid -- is a
function of the frame alone. The `features` stage computes it once per (encoder, normalisation,
suite) for every window-start frame and camera, at every pool grid the profile's backbones use,
and every P1 / avgpool-ablation / zero-image cell of any backbone and seed reads it.

Cannot use it, and say so: shuffled-image (a fresh permutation every step), P2 (the encoder
trains), attnpool / perceiver (they read the full grid, not the pooled tokens), native and
native-through-interface (the tower belongs to the backbone checkpoint; not cached yet).

Layout: tokens_g<grid>.npy (frames, cameras, grid^2, C) float32, frames.npy (frame indices).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from ..graft.protocols import protocol as get_protocol


def cacheable(protocol_name: str) -> tuple[bool, str]:
    p = get_protocol(protocol_name)
    if p.vision != "encoder":
        return False, "the native tower belongs to the backbone checkpoint (not cached)"
    if p.lora:
        return False, "the encoder trains (LoRA)"
    if p.pool != "avg":
        return False, f"the {p.pool} head reads the full encoder grid"
    if p.image_control == "shuffle":
        return False, "a fresh pixel permutation every step"
    return True, "zero image: one constant token set" if p.image_control == "zero" else "cached"


def frame_batch(cache, frames: np.ndarray, camera: str) -> torch.Tensor:
    """uint8 cache rows -> the backbone's image tensor in [-1, 1] (B, 3, H, W)."""
    x = torch.from_numpy(np.asarray(cache.images[camera][frames])).permute(0, 3, 1, 2).float().div_(255)
    return x * 2 - 1


def compute(vision_by_grid: dict, cache, frames: np.ndarray, out: Path, batch: int = 16, progress=None) -> dict:
    """vision_by_grid: {grid: GraftedVision sharing one encoder}; writes tokens_g<grid>.npy."""
    cameras = list(cache.images)
    arrays = {}
    chunks = list(range(0, len(frames), batch))
    for start in (progress(chunks, "encode") if progress else chunks):
        idx = frames[start:start + batch]
        for ci, cam in enumerate(cameras):
            image = frame_batch(cache, idx, cam)
            grid = next(iter(vision_by_grid.values())).grid_features(image).float()  # one encoder pass
            for g, vision in vision_by_grid.items():
                pooled = vision.head.pooled(grid).numpy()
                if g not in arrays:
                    arrays[g] = np.lib.format.open_memmap(out / f"tokens_g{g}.npy", mode="w+", dtype=np.float32,
                                                          shape=(len(frames), len(cameras), *pooled.shape[1:]))
                arrays[g][start:start + len(idx), ci] = pooled
    for a in arrays.values():
        a.flush()
    np.save(out / "frames.npy", frames.astype(np.int64))
    meta = {"cameras": cameras, "grids": sorted(arrays), "frames": int(len(frames))}
    (out / "tokens.json").write_text(json.dumps(meta, indent=1))
    return meta


class TokenCache:
    """Lookup of cached pooled tokens by frame index, for one (encoder, suite) and one grid."""

    def __init__(self, folder: Path, grid: int):
        self.meta = json.loads((folder / "tokens.json").read_text())
        if grid not in self.meta["grids"]:
            raise ValueError(f"{folder}: no cached tokens for pool grid {grid} (cached: {self.meta['grids']}); "
                             f"add it to the profile's features.grids")
        self.tokens = np.load(folder / f"tokens_g{grid}.npy", mmap_mode="r")
        frames = np.load(folder / "frames.npy")
        self.row = {int(f): i for i, f in enumerate(frames)}

    def per_camera(self, frames) -> list[torch.Tensor]:
        rows = [self.row[int(f)] for f in frames]
        block = torch.from_numpy(np.array(self.tokens[rows]))  # (B, cameras, tokens, C)
        return [block[:, c] for c in range(block.shape[1])]


class ConstantTokens:
    """Zero-image control: the encoder sees the same all-zero image every time."""

    def __init__(self, vision, image_size: int, cameras: int):
        with torch.no_grad():
            self.tokens = vision.pooled_features(torch.zeros(1, 3, image_size, image_size))  # zeroed by the control
        self.cameras = cameras

    def per_camera(self, frames) -> list[torch.Tensor]:
        return [self.tokens.expand(len(frames), -1, -1) for _ in range(self.cameras)]
