"""Pre-decoded frame cache: every frame of a suite at the unified 224x224 bilinear resize, as uint8.

Layout of one suite's cache folder (all .npy, memory-mappable with np.load(mmap_mode="r")):
    <camera>.npy        (N, 224, 224, 3) uint8, one per camera key
    action.npy          (N, action_dim) float32
    state.npy           (N, state_dim) float32
    episode_index.npy, frame_index.npy, task_index.npy   (N,) int64
    episodes.json       [{episode_index, from, to, length}]
    meta.json           cameras, size, resize rule, task strings
Frames are in the dataset's global `index` order, so a window start is a row number.

`WindowDataset` serves (observation at t, T-step action chunk from t) in the same dict format
as LeRobotDataset with delta_timestamps, so lerobot's policy processors take it unchanged.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import keys, lerobot_io
from .split import chunk_indices

RESIZE_RULE = "torch.nn.functional.interpolate(mode='bilinear', align_corners=False, antialias=False), rounded to uint8"


def resize_uint8(images: np.ndarray, size: int) -> np.ndarray:
    """(B, H, W, 3) uint8 -> (B, size, size, 3) uint8 with the unified bilinear rule."""
    import torch
    import torch.nn.functional as F

    x = torch.from_numpy(images).permute(0, 3, 1, 2).float()
    if x.shape[-2:] != (size, size):
        # one thread: torch's CPU bilinear kernel gives some pixels one grey level apart at another
        # thread count (measured: 1,167 of 9.6M values for 1 vs 2 threads), and the cache's bytes
        # must not depend on the machine's cores or on what the worker process ran before
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            x = F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False, antialias=False)
        finally:
            torch.set_num_threads(threads)
    return x.round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1).numpy()


def build(dataset_root: Path, repo_id: str, cameras: list[str], size: int, out: Path, progress=None) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    cols = lerobot_io.read_columns(dataset_root)
    n = len(cols[keys.INDEX])
    if not np.array_equal(cols[keys.INDEX], np.arange(n)):
        raise lerobot_io.DatasetFormatError(f"{dataset_root}: frame index is not 0..{n - 1}; cannot cache by row")
    np.save(out / "action.npy", cols[keys.ACTION].astype(np.float32))
    np.save(out / "state.npy", cols[keys.OBS_STATE].astype(np.float32))
    for c in (keys.EPISODE_INDEX, keys.FRAME_INDEX, keys.TASK_INDEX):
        np.save(out / f"{c}.npy", cols[c].astype(np.int64))
    for cam in cameras:
        arr = np.lib.format.open_memmap(out / f"{cam}.npy", mode="w+", dtype=np.uint8, shape=(n, size, size, 3))
        batches = lerobot_io.iter_images(dataset_root, cam)
        for idx, imgs in progress(batches, f"decode {cam}") if progress else batches:
            arr[idx] = resize_uint8(imgs, size)
        arr.flush()
        del arr
    eps = lerobot_io.episodes(dataset_root, repo_id)
    (out / "episodes.json").write_text(json.dumps(eps))
    meta = {
        "frames": n,
        "cameras": list(cameras),
        "size": size,
        "resize": RESIZE_RULE,
        "tasks": {str(k): v for k, v in lerobot_io.tasks(dataset_root).items()},
    }
    (out / "meta.json").write_text(json.dumps(meta, indent=1, sort_keys=True))
    return meta


class FrameCache:
    """Read-only view of a cache folder; arrays are memory-mapped, nothing is decoded."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.meta = json.loads((self.folder / "meta.json").read_text())
        self.images = {c: np.load(self.folder / f"{c}.npy", mmap_mode="r") for c in self.meta["cameras"]}
        self.action = np.load(self.folder / "action.npy")
        self.state = np.load(self.folder / "state.npy")
        self.episode_index = np.load(self.folder / "episode_index.npy")
        self.task_index = np.load(self.folder / "task_index.npy")
        self.episodes = {e[keys.EPISODE_INDEX]: e for e in json.loads((self.folder / "episodes.json").read_text())}
        self.tasks = {int(k): v for k, v in self.meta["tasks"].items()}


class WindowDataset:
    """torch-style dataset over window starts of one partition, served from a FrameCache."""

    def __init__(self, cache: FrameCache, starts: np.ndarray, chunk: int):
        self.cache, self.starts, self.chunk = cache, np.asarray(starts), chunk

    def __len__(self) -> int:
        return len(self.starts)

    def __getitem__(self, i: int) -> dict:
        import torch

        c = self.cache
        t = int(self.starts[i])
        ep = c.episodes[int(c.episode_index[t])]
        idx, pad = chunk_indices(t, ep["to"], self.chunk)
        item = {
            cam: torch.from_numpy(np.array(arr[t])).permute(2, 0, 1).float().div_(255) for cam, arr in c.images.items()
        }
        item.update(
            {
                keys.OBS_STATE: torch.from_numpy(c.state[t].copy()),
                keys.ACTION: torch.from_numpy(c.action[idx]),
                keys.ACTION_IS_PAD: torch.from_numpy(pad),
                keys.EPISODE_INDEX: torch.tensor(ep[keys.EPISODE_INDEX]),
                keys.INDEX: torch.tensor(t),
                keys.TASK: c.tasks[int(c.task_index[t])],
            }
        )
        return item
