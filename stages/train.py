"""train: one cell of the study's matrix -- build the grafted policy, run the recipe, keep the
trained tensors (recipe.train). Cached cells read the features stage's tokens.
"""
from __future__ import annotations


import torch

from graftbench.engine.context import StageContext
from graftbench.backbones.base import load_base_weights
from graftbench.recipe import token_cache
from graftbench.recipe.cell import build_cell, device, features_of, graft_spec, load_data
from graftbench.recipe.train import save_result, train


def cell_setup(ctx: StageContext):
    """What train and evaluate both need for a cell: its data, built policy and token source."""
    torch.set_num_threads(ctx.p("train.threads", int))
    cell = ctx.cell
    backbone_cfg = ctx.p(f"backbones.{cell['backbone']}", dict)
    data = load_data(ctx.inputs["split"], ctx.inputs["frames"], cell["suite"])
    features = features_of(ctx.p("data.features", dict), data.chunk, ctx.p("frames.size", int))
    spec = graft_spec(cell, backbone_cfg, ctx.p(f"encoders.{cell['encoder']}", dict), ctx.p("train", dict))
    dev = device()
    built = build_cell(cell, spec, backbone_cfg, features, data.stats, dev)
    base = next(iter(ctx.inputs["backbone"].values())) if isinstance(ctx.inputs["backbone"], dict) else ctx.inputs["backbone"]
    if (base / "base.safetensors").is_file():  # a tiny base trained by the backbone stage
        from safetensors.torch import load_file
        load_base_weights(built.policy, load_file(base / "base.safetensors"))
    ok, why = token_cache.cacheable(cell["protocol"])
    tokens = None
    if ok and cell["protocol"] == "zero_image":
        tokens = token_cache.ConstantTokens(built.vision, features.image_size, len(features.cameras))
    elif ok:
        folders = ctx.inputs.get("features") or {}
        if len(folders) != 1:
            raise RuntimeError(f"expected one features cell for {cell['encoder']}/{cell['suite']}, got {len(folders)}")
        tokens = token_cache.TokenCache(next(iter(folders.values())))
    return data, built, tokens, dev, ("feature cache" if tokens is not None else f"online encoder: {why}")


def run(ctx: StageContext) -> None:
    data, built, tokens, dev, how = cell_setup(ctx)
    trainable = sum(p.numel() for p in built.policy.parameters() if p.requires_grad)
    ctx.log(f"{trainable:,} trainable parameters; {how}")
    summary = train(built, data, tokens, ctx.p("train", dict), ctx.p(f"backbones.{ctx.cell['backbone']}.batch", dict),
                    int(ctx.cell["seed"]), ctx.scratch, dev, progress=ctx.progress, log=ctx.log)
    summary.update(trainable_params=trainable, encoder_path=how, device=dev)
    save_result(built, ctx.out, summary)
    ctx.log(f"loss {summary['losses'][0]:.4f} -> {summary['losses'][-1]:.4f} in {summary['train_wall_s']:.1f}s")
