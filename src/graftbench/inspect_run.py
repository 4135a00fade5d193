"""`graftbench inspect RUN`: one run as a Rerun recording (.rrd), written without a viewer.

Logs, on the `frame` timeline of the chosen validation episode: the camera frames (from the
frame cache), the predicted and true action chunk of each window as line strips per dimension,
the first step of each as scalars, and the training loss on a `step` timeline.
Open the file with `rerun <file>.rrd`.

The run's stage and the frame cache are found by what they hold (pipeline.yaml): the stage that
writes `MCAP_LOG`, and the one that writes `FRAMES`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .data.frame_cache import FrameCache
from .engine.errors import ConfigError, GraftbenchError, StoreError
from .recipe import mcap_log

EXAMPLE = "backbone=smolvla,suite=spatial,encoder=siglip_base,seed=42,protocol=P1"
MCAP_LOG = "run.mcap"  # an evaluated run's log: predictions per validation window, training loss
FRAMES = "frames.json"  # the frame cache's index; one folder per suite beside it


def _as_cell(run: str) -> dict[str, str] | None:
    """'a=1,b=2' -> {"a": "1", "b": "2"} (any order), else None."""
    parts = [p.partition("=") for p in run.split(",")]
    return {k.strip(): v.strip() for k, eq, v in parts} if parts and all(eq and k for k, eq, _ in parts) else None


def find_run(ws, run: str):
    """A run by cell id (axes in any order), node label or cache-key prefix -> (its node, its manifest)."""
    stage = ws.stage_writing(MCAP_LOG).name
    label = run[len(stage) + 1 : -1] if run.startswith(f"{stage}[") and run.endswith("]") else run
    wanted = _as_cell(label)
    rerun = f"graftbench run {stage} --only {label} --profile {ws.profile.name}"
    for node in ws.nodes[stage]:
        named = node.cell_id == label or (wanted is not None and wanted == {k: str(v) for k, v in node.axes.items()})
        ref = ws.store.read_ref(ws.profile.name, stage, node.cell_id)
        if ref is None:
            if named:
                raise GraftbenchError(
                    f"run {node.cell_id} of profile {ws.profile.name} has not been evaluated yet; "
                    f"`{rerun}` evaluates it"
                )
            continue
        if named or (len(run) >= 6 and ref["key"].startswith(run)):
            manifest = ws.store.manifest(ref["key"])
            if manifest is None:
                raise StoreError(
                    str(ws.store.object_dir(ref["key"])),
                    f"the artifact of run {node.cell_id} is gone",
                    f"`{rerun}` recomputes it",
                )
            return node, manifest
    axes = sorted({k for n in ws.nodes[stage] for k in (n.axes or {})})
    raise ConfigError(
        "RUN",
        "",
        f"no evaluated run matches '{run}' in profile {ws.profile.name}",
        f"give a cell id such as '{EXAMPLE}' (axes {', '.join(axes)}), a node label, or a cache-key "
        f"prefix; `graftbench status {stage} --profile {ws.profile.name}` lists them",
    )


def read_log(path: Path, topic: str, cell_id: str, rerun: str = "") -> list[dict]:
    """One channel of a run's MCAP log; a missing, truncated or corrupt file is one StoreError line."""
    fix = f"`{rerun}` recomputes it" if rerun else "re-run the evaluation of that cell"
    if not path.is_file():
        raise StoreError(str(path), f"the MCAP log of run {cell_id} is missing", fix)
    try:
        return mcap_log.read(path, topic)
    except Exception as exc:  # noqa: BLE001 -- mcap raises struct/EOF/record errors of many kinds
        detail = f"{type(exc).__name__}: {exc}".strip().rstrip(":")
        raise StoreError(str(path), f"the MCAP log of run {cell_id} is truncated or corrupt ({detail})", fix) from None


def _episode(predictions: list[dict], episode: int | None, cell_id: str, log: Path, rerun: str) -> int:
    """The validation episode to show: the one asked for, else the first; one line if there is none."""
    episodes = sorted({p["episode_index"] for p in predictions})
    if not episodes:
        raise StoreError(str(log), f"run {cell_id} logged no validation predictions", f"`{rerun}` recomputes it")
    episode = episodes[0] if episode is None else episode
    if episode not in episodes:
        shown = ", ".join(map(str, episodes[:20])) + (", ..." if len(episodes) > 20 else "")
        raise ConfigError(
            "--episode",
            str(episode),
            f"not a validation episode of run {cell_id}",
            f"give one of {shown} (the episode_index of the dataset)",
        )
    return episode


def _frames(ws, suite: str) -> Path:
    """The frame cache of one suite, from the stage that writes `FRAMES`."""
    stage = ws.stage_writing(FRAMES).name
    folder = ws.artifact_dir(stage)
    frames = folder / suite if folder is not None else None
    if frames is None or not (frames / "meta.json").is_file():
        raise GraftbenchError(
            f"no frame cache of suite {suite} in profile {ws.profile.name}; "
            f"`graftbench run {stage} --profile {ws.profile.name}` builds it"
        )
    return frames


def write_rrd(ws, run: str, episode: int | None, out: Path | None) -> Path:
    node, manifest = find_run(ws, run)
    key = manifest.key
    rerun = f"graftbench run {node.stage.name} --only {node.cell_id} --profile {ws.profile.name}"
    folder = ws.store.out_dir(key)
    ok, detail = ws.store.verify(key)
    if not ok:
        raise StoreError(
            str(folder), f"the artifact of run {node.cell_id} fails verification: {detail}", f"`{rerun}` recomputes it"
        )
    predictions = read_log(folder / MCAP_LOG, "/eval/prediction", node.cell_id, rerun)
    losses = read_log(folder / MCAP_LOG, "/train/loss", node.cell_id, rerun)
    episode = _episode(predictions, episode, node.cell_id, folder / MCAP_LOG, rerun)
    frames = _frames(ws, node.cell.suite)
    images = FrameCache(frames).images
    import rerun as rr

    out = out or ws.results_dir / "inspect" / f"{node.cell_id.replace(',', '_').replace('=', '-')}_ep{episode}.rrd"
    out.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("graftbench", recording_id=key[:16])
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
