"""Training-loader throughput: the frame cache vs LeRobotDataset with a 50-step action chunk.

Both serve the same training windows of the smoke `spatial` suite (observation images, state, the
T-step action chunk with its padding mask) through a torch DataLoader (batch 8, no workers, one
thread), measured side by side in this run. LeRobotDataset decodes every image of every row a
chunk touches; the cache reads pre-resized uint8 frames from a memory map.
Ends with `RESULT cache_fps=.. lerobot_fps=.. speedup=..`.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from graftbench.engine import schedule

os.environ.setdefault("HF_HUB_OFFLINE", "1")
from graftbench.data import keys  # noqa: E402  (light: no torch)

ROOT = Path(__file__).resolve().parents[1]


def throughput(dataset, n_batches: int) -> float:
    import torch

    loader = torch.utils.data.DataLoader(dataset, batch_size=8, shuffle=False, num_workers=0)
    frames, t0 = 0, time.perf_counter()
    for i, batch in enumerate(loader):
        frames += batch[keys.ACTION].shape[0]
        if i + 1 >= n_batches:
            break
    return frames / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, default=12)
    ap.add_argument("--store", help="artifact store (default: the repository's)")
    a = ap.parse_args()
    import logging

    logging.disable(logging.WARNING)
    import numpy as np
    import torch

    torch.set_num_threads(1)
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from graftbench.data.frame_cache import FrameCache, WindowDataset
    from graftbench.engine.workspace import Workspace

    ws = Workspace(ROOT, "smoke", Path(a.store) if a.store else None)
    report = schedule.run(ws, ["split", "frames"])
    if report.failed:
        raise SystemExit(f"could not build the smoke data: {report.failed}")

    def out(stage):
        return ws.store.out_dir(ws.store.read_ref("smoke", stage, None)["key"])

    info = json.loads((out("fetch") / "datasets.json").read_text())["spatial"]
    chunk = ws.profile.get("split.chunk")
    starts = np.load(out("split") / "windows" / "spatial_train.npy")

    cached = WindowDataset(FrameCache(out("frames") / "spatial"), starts, chunk)
    lerobot = torch.utils.data.Subset(
        LeRobotDataset(
            info["repo_id"],
            root=out("fetch") / info["folder"],
            delta_timestamps={keys.ACTION: [i / info["fps"] for i in range(chunk)]},
        ),
        starts.tolist(),
    )
    throughput(cached, 1), throughput(lerobot, 1)  # warm-up: page cache, lazy imports
    cache_fps = throughput(cached, a.batches)
    lerobot_fps = throughput(lerobot, a.batches)
    print(f"frame cache     : {cache_fps:8.1f} frames/s")
    print(f"LeRobotDataset  : {lerobot_fps:8.1f} frames/s  (delta_timestamps, {chunk}-step chunk)")
    print(
        f"RESULT cache_fps={cache_fps:.1f} lerobot_fps={lerobot_fps:.1f} speedup={cache_fps / lerobot_fps:.1f} "
        f"batches={a.batches} batch_size=8 threads=1"
    )


if __name__ == "__main__":
    main()
