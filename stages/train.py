"""train: one cell of the study's matrix -- build the grafted policy, run the recipe, keep the
trained tensors (recipe.train). Cached cells read the features stage's encoder grids.

Output: trainable.safetensors, graft.json and train.json (the loss curve, steps, trainable
parameters, how the encoder ran: all determined by the inputs). Wall time, peak memory, the step a
run resumed from and the device go to the node's manifest (`ctx.note`).
"""

from __future__ import annotations

import dataclasses

import torch

from graftbench import remote
from graftbench.backbones.base import Built
from graftbench.backbones.loading import load_base_weights
from graftbench.engine.context import StageContext
from graftbench.engine.errors import ConfigError
from graftbench.recipe import grid_cache, precision
from graftbench.recipe.cell import CellData, build_cell, device, features_of, graft_spec, load_data, load_summary
from graftbench.recipe.train import Recipe, fit_node, save_result


@dataclasses.dataclass
class CellSetup:
    """What train and evaluate both need for a cell."""

    data: CellData
    built: Built
    grids: grid_cache.GridCache | grid_cache.ConstantGrid | None  # None: the encoder runs online
    device: str
    precision: str  # train.precision resolved for the device
    encoder_path: str  # how the encoder runs, as a sentence ("feature cache", "online encoder: ...")


def cell_setup(ctx: StageContext) -> CellSetup:
    """The cell's data, built policy, encoder-grid source, device and precision."""
    cfg, cell = ctx.cfg, ctx.cell
    torch.set_num_threads(cfg.train.threads)
    backbone, train = cfg.backbones[cell.backbone], cfg.train
    data = load_data(ctx.input("split"), ctx.input("frames"), cell.suite)
    features = features_of(cfg.data.features, data.chunk, cfg.frames.size)
    spec = graft_spec(cell, backbone, cfg.encoders[cell.encoder], train)
    dev = device()
    try:
        prec = precision.resolve(train.precision, dev)
    except ValueError as exc:
        raise ConfigError(ctx.profile_path, "train.precision", str(exc), "bf16, fp16 or fp32, per device") from None
    try:
        dtype = precision.compute_dtype(backbone.cuda_dtype, train.precision, dev)
    except ValueError as exc:
        raise ConfigError(
            ctx.profile_path, f"backbones.{cell.backbone}.cuda_dtype", str(exc), "bf16 with bf16 autocast, or fp32"
        ) from None
    with remote.pinned(ctx.root, ctx.profile):  # a released checkpoint, timm weights: at their locked commits
        built = build_cell(cell.backbone, spec, backbone, features, data.norm_stats, dev, dtype, prec)
    line, facts = load_summary(built, dev)  # the cast to the compute dtype happened at load
    ctx.log(line)
    ctx.note(**facts)
    base = ctx.input("backbone")
    if (base / "base.safetensors").is_file():  # a tiny base trained by the backbone stage
        from safetensors.torch import load_file

        load_base_weights(built.policy, load_file(base / "base.safetensors"))
    ok, why = grid_cache.cacheable(cell.protocol)
    grids = None
    if ok and built.vision.spec.image_control == "zero":
        grids = grid_cache.ConstantGrid(built, features.image_size, len(features.cameras))
    elif ok:
        grids = grid_cache.GridCache(ctx.input("features"))
    how = "feature cache" if grids is not None else f"online encoder: {why}"
    return CellSetup(data, built, grids, dev, prec, how)


def run(ctx: StageContext) -> None:
    setup = cell_setup(ctx)
    built, dev, prec = setup.built, setup.device, setup.precision
    trainable = sum(p.numel() for p in built.policy.parameters() if p.requires_grad)
    ctx.log(f"{trainable:,} trainable parameters; {setup.encoder_path}; {prec} on {dev}")
    recipe = Recipe.for_cell(ctx.cfg.train, ctx.cfg.backbones[ctx.cell.backbone].batch, ctx.cell, prec)
    fitted = fit_node(ctx, built, setup.data, recipe, dev, vision=built.vision, grids=setup.grids)
    save_result(
        built,
        ctx.out,
        {
            "losses": fitted.losses,
            "steps": recipe.steps,
            "trainable_params": trainable,
            "token_grid": built.token_grid(),
            "encoder_path": setup.encoder_path,
        },
    )
    ctx.log(f"loss {fitted.losses[0]:.4f} -> {fitted.losses[-1]:.4f} in {fitted.wall_s:.1f}s")
