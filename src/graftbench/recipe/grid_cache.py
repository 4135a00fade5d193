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

import contextlib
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


def frame_batch(cache, frames: np.ndarray, camera: str, device: str = "cpu") -> torch.Tensor:
    """uint8 cache rows -> the backbone's image tensor in [-1, 1] (B, 3, H, W) on `device`. The rows
    travel as uint8 (a quarter of the float bytes), through pinned memory to a GPU, and become
    floats there: the same operations in the same order as on the CPU."""
    rows = torch.from_numpy(np.asarray(cache.images[camera][frames]))
    if torch.device(device).type == "cuda":
        rows = rows.pin_memory()
    x = rows.to(device, non_blocking=True).permute(0, 3, 1, 2).float().div_(255)
    return x * 2 - 1


def to_host(grids: torch.Tensor, buffer: torch.Tensor | None):
    """Start the one copy of a batch's grids (B, cameras, C, h, w) back to the host, into `buffer`
    (pinned; reused every other batch) -> (host tensor, wait): `wait()` returns once the copy
    has landed (at once on the CPU, where there is nothing to copy)."""
    if grids.device.type != "cuda":
        return grids.to("cpu"), lambda: None
    if buffer is None or buffer.shape != grids.shape:
        buffer = torch.empty(grids.shape, dtype=grids.dtype, pin_memory=True)
    buffer.copy_(grids, non_blocking=True)
    landed = torch.cuda.Event()
    landed.record()
    return buffer, landed.synchronize


def compute(
    vision,
    cache,
    frames: np.ndarray,
    out: Path,
    batch: int = 16,
    progress=None,
    device: str = "cpu",
    autocast=contextlib.nullcontext,
) -> dict:
    """Write the encoder grid of `vision` (a GraftedVision; its head is not used) for `frames`, run
    on `device` under `autocast()` (the cells' precision there: the grids a cell reads are what it
    would compute online). Each batch is encoded per camera on the device and copied back once;
    the host writes batch k while the device encodes batch k+1 (two pinned buffers in turn)."""
    vision.to(device)
    cameras = list(cache.images)
    grids = None
    buffers: list[torch.Tensor | None] = [None, None]
    pending = None  # (first row, host tensor, wait) of the batch whose copy may be in flight
    chunks = list(range(0, len(frames), batch))
    for k, start in enumerate(progress(chunks, "encode") if progress else chunks):
        idx = frames[start : start + batch]
        with torch.no_grad(), autocast():
            per_camera = [vision.grid_features(frame_batch(cache, idx, cam, device)).float() for cam in cameras]
        host, wait = to_host(torch.stack(per_camera, dim=1), buffers[k % 2])
        buffers[k % 2] = host
        if pending is not None:
            grids = _write(grids, out, len(frames), *pending)
        pending = (start, host, wait)
    if pending is not None:
        grids = _write(grids, out, len(frames), *pending)
    grids.flush()
    np.save(out / "frames.npy", frames.astype(np.int64))
    meta = {"cameras": cameras, "grid_shape": list(grids.shape[2:]), "frames": int(len(frames))}
    (out / "grid.json").write_text(json.dumps(meta, indent=1))
    return meta


def _write(grids, out: Path, n_frames: int, start: int, host: torch.Tensor, wait):
    """Write one batch's grids at row `start` of grid.npy (created at the first batch)."""
    wait()
    block = host.numpy()
    if grids is None:
        grids = np.lib.format.open_memmap(
            out / "grid.npy", mode="w+", dtype=np.float32, shape=(n_frames, *block.shape[1:])
        )
    grids[start : start + len(block)] = block
    return grids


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

    def __init__(self, built, image_size: int, cameras: int):
        """`built`: the cell (backbones.base.Built); its encoder runs under the cell's autocast, as
        it would online."""
        with torch.no_grad(), built.autocast():
            zeros = torch.zeros(1, 3, image_size, image_size, device=built.device)  # zeroed by the control anyway
            self.grid = built.vision.grid_features(zeros).float()
        self.cameras = cameras

    def per_camera(self, frames) -> list[torch.Tensor]:
        return [self.grid.expand(len(frames), -1, -1, -1) for _ in range(self.cameras)]
