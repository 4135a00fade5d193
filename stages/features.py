"""features: the frozen encoder's output grid for every window-start frame, once per
(encoder, suite) cell, shared by every backbone, seed, head and cacheable protocol
(recipe.grid_cache).

It runs where the cells run (recipe.cell.device: the GPU when there is one), under the autocast
the cells use there (train.precision for that device), so a cached grid is what a cell would
compute online; on the CPU in fp32 the grids are bit-identical to an encoder run in place.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from graftbench import remote
from graftbench.atomic import write_json_atomic
from graftbench.backbones.base import GraftSpec, frozen_encoder
from graftbench.engine.context import StageContext
from graftbench.engine.errors import ConfigError
from graftbench.graft.interface import GraftedVision, InterfaceSpec
from graftbench.recipe import grid_cache, precision
from graftbench.recipe.cell import device, load_data


def run(ctx: StageContext) -> None:
    cfg = ctx.cfg
    torch.set_num_threads(cfg.features.threads)
    cell = ctx.cell
    enc = cfg.encoders[cell.encoder]
    spec = GraftSpec(
        protocol="P1",
        encoder=cell.encoder,
        pretrained=enc.pretrained,
        pretrained_tag=enc.pretrained_tag,
        weights_file=enc.weights_file,
        weights_sha256=enc.weights_sha256,
        normalisation=cfg.train.normalisation,
        input_size=cfg.train.encoder_input,
    )
    data = load_data(ctx.input("split"), ctx.input("frames"), cell.suite)
    with remote.pinned(ctx.root, ctx.profile):  # pretrained timm weights at their locked commit
        encoder = frozen_encoder(spec)
    # the cells' own preprocessing (resize, normalisation); the 1x1 head is never called
    vision = GraftedVision(
        InterfaceSpec(encoder.channels, 1, 1, normalisation=spec.normalisation, input_size=spec.input_size), encoder
    )
    frames = np.unique(np.concatenate([data.train, data.val]))
    dev = device()
    try:
        prec = precision.resolve(cfg.train.precision, "cuda" if dev == "cuda" else "cpu")
    except ValueError as exc:
        raise ConfigError(ctx.profile_path, "train.precision", str(exc), "bf16, fp16 or fp32, per device") from None
    t0 = time.perf_counter()
    meta = grid_cache.compute(
        vision,
        data.cache,
        frames,
        ctx.out,
        cfg.features.batch_size,
        progress=ctx.progress,
        device=dev,
        autocast=lambda: precision.autocast(dev, prec),
    )
    wall = time.perf_counter() - t0
    images = meta["frames"] * len(meta["cameras"])
    ctx.note(device=dev, precision=prec, encode_s=round(wall, 3), images_per_s=round(images / max(wall, 1e-9), 1))
    write_json_atomic(
        ctx.out / "features.json",
        {
            **meta,
            "encoder": cell.encoder,
            "pretrained_tag": encoder.pretrained_tag,
            "hf_hub_id": encoder.hf_hub_id,
            "pretrained": spec.pretrained,
            "suite": cell.suite,
            "normalisation": spec.normalisation,
        },
    )
    ctx.log(f"{meta['frames']} frames x {len(meta['cameras'])} cameras, encoder grid {meta['grid_shape']}")
