"""One matrix cell, from profile values to a built policy and its data.

A cell is a `records.Cell` (backbone, suite, encoder, seed, protocol), its settings the profile
schema's models (`profile_schema.Backbone`, `Encoder`, `Train`): every default lives in the schema.
Its policy is the backbone variant of the profile with the cell's graft; its data are the suite's frame cache and window starts; its
normalisation statistics (`norm_stats`) are the split stage's, from the suite's training episodes.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..backbones import build
from ..backbones.base import Built, GraftSpec
from ..backbones.features import Features
from ..data.frame_cache import FrameCache, WindowDataset
from ..data.split import NORM_STATS_DIR

if TYPE_CHECKING:
    from ..profile_schema import Backbone, DataFeatures, Encoder, Train
    from ..records import Cell


@dataclasses.dataclass
class CellData:
    cache: FrameCache
    train: np.ndarray  # window start frames
    val: np.ndarray
    norm_stats: dict  # what the policy's normaliser reads ({feature key: {mean, std, q01, ...}})
    chunk: int

    def windows(self, part: str) -> WindowDataset:
        return WindowDataset(self.cache, getattr(self, part), self.chunk)


def load_data(split_dir: Path, frames_dir: Path, suite: str) -> CellData:
    split = json.loads((split_dir / "split.json").read_text())[suite]
    return CellData(
        cache=FrameCache(frames_dir / suite),
        train=np.load(split_dir / "windows" / f"{suite}_train.npy"),
        val=np.load(split_dir / "windows" / f"{suite}_val.npy"),
        norm_stats=json.loads((split_dir / NORM_STATS_DIR / f"{suite}.json").read_text()),
        chunk=split["chunk"],
    )


def features_of(data_features: DataFeatures, chunk: int, image_size: int) -> Features:
    return Features(tuple(data_features.cameras), data_features.state_dim, data_features.action_dim, chunk, image_size)


def graft_spec(cell: Cell, backbone: Backbone, encoder: Encoder, train: Train) -> GraftSpec:
    return GraftSpec(
        protocol=cell.protocol,
        encoder=cell.encoder,
        grid=backbone.pool_grid,
        pretrained=encoder.pretrained,
        pretrained_tag=encoder.pretrained_tag,
        weights_file=encoder.weights_file,
        weights_sha256=encoder.weights_sha256,
        normalisation=train.normalisation,
        lora_rank=train.lora_rank,
        seed=cell.seed,
        input_size=train.encoder_input,
    )


def build_cell(
    backbone_name: str,
    spec: GraftSpec,
    backbone: Backbone,
    features: Features,
    norm_stats: dict,
    device: str,
    compute_dtype: str = "fp32",
    precision: str | None = None,
) -> Built:
    """`compute_dtype`: the frozen weights' dtype on `device` (recipe.precision.compute_dtype);
    `precision`: the autocast of its forwards (train.precision resolved for `device`)."""
    return build(
        backbone_name,
        backbone.variant,
        spec,
        features,
        norm_stats,
        device,
        backbone.layers,
        compute_dtype=compute_dtype,
        precision=precision,
    )


def collate(items: list[dict]) -> dict:
    import torch

    out = {}
    for key, value in items[0].items():
        out[key] = [it[key] for it in items] if isinstance(value, str) else torch.stack([it[key] for it in items])
    return out


def device() -> str:
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


def load_summary(built: Built, device: str) -> tuple[str, dict]:
    """How a cell's backbone was loaded: a log line, and the facts for the node's notes (what the
    checkpoint stores, how the weights are held, the load's seconds and the peak memory so far)."""
    from ..backbones.loading import held_dtypes
    from ..engine.stamp import peak_rss_mb

    load = dict(built.load or {})
    held = load.pop("held", None) or held_dtypes(built.policy)
    load.pop("compute_dtype", None)
    counts = ", ".join(f"{n:,} {d}" for d, n in held.items())
    if built.load:
        stored = ", ".join(f"{n:,} {d}" for d, n in built.load["read"].items())
        source = f"checkpoint values read: {stored}; cast at load ({built.load['load_s']} s) to"
    else:
        source = "random weights (a local variant),"
    peak = peak_rss_mb()
    line = f"backbone {source} {built.compute_dtype} on {device}: held {counts}; peak RSS {peak / 1024:.1f} GB"
    facts = {"compute_dtype": built.compute_dtype, "backbone_load": {**load, "held": held, "peak_rss_mb": peak}}
    return line, facts
