"""Encoder grid cache: each frame's frozen-encoder output grid, computed once and reused.

The encoder is frozen and its preprocessing deterministic, so the encoder's output grid is a
function of the frame alone. The `features` stage computes it once per (encoder, normalisation,
input size, suite) for every window-start frame and camera, and every P1 / avgpool-ablation /
attnpool / perceiver / zero-image cell of any backbone and seed reads it: the trainable head
(average pool to the backbone's grid, attention pool or perceiver, then LayerNorm + Linear) runs
on the cached grid exactly as it runs on a fresh encoder output. Storing the unpooled grid, not
pooled tokens, serves every head and every backbone grid from one array, and at the paper's
sizes it is the smaller choice: SigLIP-B at 224 px gives 14x14 = 196 tokens per image, pooled
copies for both backbones 8x8 + 16x16 = 320.

Cannot use it, and say so: shuffled-image (a fresh permutation every step), P2 (the encoder
trains), native and native-through-interface (the tower belongs to the backbone checkpoint;
not cached).

Layout: grid.npy (frames, cameras, C, h, w) float32, frames.npy (frame indices), grid.json.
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
    if p.image_control == "shuffle":
        return False, "a fresh pixel permutation every step"
    return True, "zero image: one constant encoder grid" if p.image_control == "zero" else "cached"


def frame_batch(cache, frames: np.ndarray, camera: str) -> torch.Tensor:
    """uint8 cache rows -> the backbone's image tensor in [-1, 1] (B, 3, H, W)."""
    x = torch.from_numpy(np.asarray(cache.images[camera][frames])).permute(0, 3, 1, 2).float().div_(255)
    return x * 2 - 1


def compute(vision, cache, frames: np.ndarray, out: Path, batch: int = 16, progress=None) -> dict:
    """Write the encoder grid of `vision` (a GraftedVision; its head is not used) for `frames`."""
    cameras = list(cache.images)
    grids = None
    chunks = list(range(0, len(frames), batch))
    for start in progress(chunks, "encode") if progress else chunks:
        idx = frames[start : start + batch]
        for ci, cam in enumerate(cameras):
            grid = vision.grid_features(frame_batch(cache, idx, cam)).float().numpy()
            if grids is None:
                grids = np.lib.format.open_memmap(
                    out / "grid.npy", mode="w+", dtype=np.float32, shape=(len(frames), len(cameras), *grid.shape[1:])
                )
            grids[start : start + len(idx), ci] = grid
    grids.flush()
    np.save(out / "frames.npy", frames.astype(np.int64))
    meta = {"cameras": cameras, "grid_shape": list(grids.shape[2:]), "frames": int(len(frames))}
    (out / "grid.json").write_text(json.dumps(meta, indent=1))
    return meta


class GridCache:
    """Lookup of cached encoder grids by frame index, for one (encoder, suite)."""

    def __init__(self, folder: Path):
        self.meta = json.loads((folder / "grid.json").read_text())
        self.grids = np.load(folder / "grid.npy", mmap_mode="r")
        frames = np.load(folder / "frames.npy")
        self.row = {int(f): i for i, f in enumerate(frames)}

    def per_camera(self, frames) -> list[torch.Tensor]:
        """One (B, C, h, w) grid per camera, in the cameras' order."""
        rows = [self.row[int(f)] for f in frames]
        block = torch.from_numpy(np.array(self.grids[rows]))  # (B, cameras, C, h, w)
        return [block[:, c] for c in range(block.shape[1])]


class ConstantGrid:
    """Zero-image control: the encoder sees the same all-zero image every time, so its grid is one constant."""

    def __init__(self, vision, image_size: int, cameras: int):
        where = next(vision.parameters()).device
        self.grid = vision.grid_features(
            torch.zeros(1, 3, image_size, image_size, device=where)
        ).float()  # zeroed by the control
        self.cameras = cameras

    def per_camera(self, frames) -> list[torch.Tensor]:
        return [self.grid.expand(len(frames), -1, -1, -1) for _ in range(self.cameras)]
