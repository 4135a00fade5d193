"""Offline evaluation of one cell: action MSE / L1 on the validation windows.

The windows are taken in a fixed order and fixed batches; before each batch the global torch
RNG is seeded with (sampling_seed + batch number), so the flow-matching noise of every window is
identical across encoders within a backbone. The shuffled-image control's permutations come from
its own generator, reset to `control_seed` at the start. Errors are computed over the dataset's
true action dims and real (unpadded) steps, in raw action units (after the policy's
post-processor: the primary val_mse / val_l1) and in the normalised units the policy predicts.
Per-episode sums are kept for the paired bootstrap of the stats stage. The forward runs under the
cell's autocast (`Built.autocast`: train.precision for its device), as in training.
"""

from __future__ import annotations

import contextlib

import numpy as np
import torch

from ..data import keys
from .cell import CellData, collate


def evaluate(
    built,
    data: CellData,
    grids,
    sampling_seed: int,
    control_seed: int,
    batch_size: int,
    progress=lambda it, desc: it,
) -> tuple[dict, list[dict]]:
    """-> (metrics, one prediction record per window); `grids` as in recipe.train.fit."""
    built.policy.eval()
    vision = built.vision
    if vision is not None:
        vision.reset_control_rng(control_seed)
    windows = data.windows("val")
    per_episode: dict[int, list[float]] = {}
    predictions: list[dict] = []
    sums = np.zeros(4)  # squared, absolute (raw); squared, absolute (normalised)
    count = 0
    starts = list(range(0, len(windows), batch_size))
    for b, start in enumerate(progress(starts, "evaluate")):
        idx = list(range(start, min(start + batch_size, len(windows))))
        items = [windows[i] for i in idx]
        frames = [int(windows.starts[i]) for i in idx]
        pred, gt, err, real, is_pad = _predict(built, vision, items, frames, grids, sampling_seed + b)
        for k, e in enumerate(err):
            sums[k] += e.sum().item()
        count += real.sum().item()
        for j, i in enumerate(idx):
            ep = int(items[j][keys.EPISODE_INDEX])
            acc = per_episode.setdefault(ep, [0.0, 0.0, 0.0])
            acc[0] += err[0][j].sum().item()
            acc[1] += err[1][j].sum().item()
            acc[2] += real[j].sum().item()
            predictions.append(_prediction(i, ep, frames[j], pred[j], gt[j], is_pad[j]))
    return _metrics(sums, count, len(windows), per_episode), predictions


def _predict(built, vision, items: list[dict], frames: list[int], grids, seed: int):
    """One batch of windows through the policy under the torch RNG seeded with `seed` ->
    (prediction and ground truth in raw units, the four error tensors masked to the real steps,
    that mask, the padding flags); over the dataset's true action dims."""
    raw = collate(items)
    batch = built.preprocessor(dict(raw))  # a copy: the processors may replace entries, and raw units are needed below
    obs = {k: v for k, v in batch.items() if k != keys.ACTION}
    cached = vision.precomputed(grids.per_camera(frames)) if grids is not None else contextlib.nullcontext()
    built.policy.reset()
    torch.manual_seed(seed)
    with torch.no_grad(), cached, built.autocast():
        pred_norm = built.policy.predict_action_chunk(obs).float()
    dim = raw[keys.ACTION].shape[-1]
    pred_norm = pred_norm[..., :dim].cpu()
    pred = built.postprocessor(pred_norm.clone()).float().cpu()[..., :dim]
    gt, gt_norm = raw[keys.ACTION].float(), batch[keys.ACTION].float().cpu()[..., :dim]
    real = (~raw[keys.ACTION_IS_PAD]).float()[..., None].expand_as(gt)
    err = [
        ((pred - gt) ** 2) * real,
        (pred - gt).abs() * real,
        ((pred_norm - gt_norm) ** 2) * real,
        (pred_norm - gt_norm).abs() * real,
    ]
    return pred, gt, err, real, raw[keys.ACTION_IS_PAD]


def _prediction(window: int, episode: int, frame: int, pred, gt, is_pad) -> dict:
    """The record of one window's prediction (the evaluate stage logs them in run.mcap)."""
    return {
        "window": window,
        keys.EPISODE_INDEX: episode,
        keys.FRAME_INDEX: int(frame),
        "pred": pred.tolist(),
        "gt": gt.tolist(),
        "is_pad": is_pad.tolist(),
    }


def _metrics(sums, count: float, n_windows: int, per_episode: dict[int, list[float]]) -> dict:
    """The cell's metrics from the error sums, and the per-episode sums the paired bootstrap reads."""
    return {
        "val_mse": sums[0] / count,
        "val_l1": sums[1] / count,
        "val_mse_norm": sums[2] / count,
        "val_l1_norm": sums[3] / count,
        "n_windows": n_windows,
        "n_values": int(count),
        "per_episode": {str(k): {"sse": v[0], "sae": v[1], "n": v[2]} for k, v in sorted(per_episode.items())},
    }
