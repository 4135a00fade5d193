"""`graftbench inspect RUN`: one run as a Rerun recording (.rrd), written without a viewer.

Logs, on the `frame` timeline of the chosen validation episode: the camera frames (from the
frame cache), the predicted and true action chunk of each window as line strips per dimension,
the first step of each as scalars, and the training loss on a `step` timeline.
Open the file with `rerun <file>.rrd`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .data.frame_cache import FrameCache
from .recipe import mcap_log


def find_run(ws, run: str):
    """A run by cell id, node label or cache-key prefix -> (evaluate node, its manifest)."""
    for node in ws.nodes["evaluate"]:
        ref = ws.store.read_ref(ws.profile.name, "evaluate", node.cell_id)
        if ref is None:
            continue
        if run in (node.cell_id, node.label) or ref["key"].startswith(run):
            return node, ws.store.manifest(ref["key"])
    raise SystemExit(f"no evaluated run matches {run!r} in profile {ws.profile.name} "
                     f"(give a cell id such as 'backbone=smolvla,suite=spatial,encoder=siglip_base,seed=42,protocol=P1')")


def write_rrd(ws, run: str, episode: int | None, out: Path | None) -> Path:
    import rerun as rr
    node, manifest = find_run(ws, run)
    folder = ws.store.out_dir(manifest["key"])
    predictions = mcap_log.read(folder / "run.mcap", "/eval/prediction")
    losses = mcap_log.read(folder / "run.mcap", "/train/loss")
    episodes = sorted({p["episode_index"] for p in predictions})
    episode = episodes[0] if episode is None else episode
    if episode not in episodes:
        raise SystemExit(f"episode {episode} is not in this run's validation set {episodes}")
    frames_ref = ws.store.read_ref(ws.profile.name, "frames", None)
    images = FrameCache(ws.store.out_dir(frames_ref["key"]) / node.cell["suite"]).images
    out = out or ws.results_dir / "inspect" / f"{node.cell_id.replace(',', '_').replace('=', '-')}_ep{episode}.rrd"
    out.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("graftbench", recording_id=manifest["key"][:16])
    rec.save(str(out))
    for item in losses:
        rec.set_time("step", sequence=item["step"])
        rec.log("train/loss", rr.Scalars(item["loss"]))
    for p in (p for p in predictions if p["episode_index"] == episode):
        rec.set_time("frame", sequence=p["frame_index"])
        for cam, arr in images.items():
            rec.log(f"camera/{cam.split('.')[-1]}", rr.Image(np.asarray(arr[p["frame_index"]])))
        pred, gt = np.asarray(p["pred"]), np.asarray(p["gt"])
        steps = np.arange(len(pred))
        for d in range(pred.shape[1]):
            rec.log(f"chunk/a{d}/pred", rr.LineStrips2D([np.stack([steps, pred[:, d]], 1)]))
            rec.log(f"chunk/a{d}/true", rr.LineStrips2D([np.stack([steps, gt[:, d]], 1)]))
        rec.log("action/pred", rr.Scalars(pred[0]))
        rec.log("action/true", rr.Scalars(gt[0]))
    rec.flush()
    rec.disconnect()
    return out
