"""backbone: the frozen base policy every cell of a (backbone, suite) grafts onto.

Paper profile: the released checkpoint (`lerobot/smolvla_base`, `lerobot/pi05_base`); nothing is
trained here, the stage records which one, and the cells load it. Smoke profile: the tiny
random-weight variants know nothing, and a frozen random backbone cannot use any image (measured:
zero-image, shuffled-image and SigLIP cells scored alike), so this stage first trains the tiny
policy natively -- its own tower, connector, language model and expert, all trainable -- on the
suite's training windows (`backbones.<name>.pretrain`), as the released policies were trained
before the study froze them. Output: base.json, and base.safetensors when trained here.
"""
from __future__ import annotations

import json
import time

import torch

from graftbench.backbones.base import GraftSpec
from graftbench.engine.context import StageContext
from graftbench.recipe.cell import build_cell, collate, device, features_of, load_data
from graftbench.recipe.train import batch_indices


def run(ctx: StageContext) -> None:
    torch.set_num_threads(ctx.p("train.threads", int))
    name, suite = ctx.cell["backbone"], ctx.cell["suite"]
    bcfg = ctx.p(f"backbones.{name}", dict)
    pretrain = bcfg.get("pretrain")
    if not pretrain:
        (ctx.out / "base.json").write_text(json.dumps({"backbone": name, "suite": suite, "base": bcfg["variant"],
                                                       "trained_here": False}, indent=1))
        ctx.log(f"base: {bcfg['variant']} as released")
        return
    data = load_data(ctx.inputs["split"], ctx.inputs["frames"], suite)
    features = features_of(ctx.p("data.features", dict), data.chunk, ctx.p("frames.size", int))
    cell = {"backbone": name, "suite": suite, "encoder": "native", "seed": pretrain["seed"], "protocol": "native"}
    dev = device()
    built = build_cell(cell, GraftSpec(protocol="native", grid=bcfg["pool_grid"]), bcfg, features, data.stats, dev)
    policy = built.policy
    policy.requires_grad_(True)
    opt = torch.optim.AdamW(policy.parameters(), lr=pretrain["lr"], weight_decay=pretrain.get("weight_decay", 0.0))
    windows = data.windows("train")
    policy.train()
    losses, t0 = [], time.perf_counter()
    for step in ctx.progress(range(pretrain["steps"]), "pretrain"):
        picks = batch_indices(pretrain["seed"], len(windows), step, pretrain["batch"])
        batch = built.preprocessor(collate([windows[int(i)] for i in picks]))
        loss, _ = policy.forward(batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(loss.item())
    from safetensors.torch import save_file
    # clones: safetensors refuses tensors that share storage (tied weights)
    save_file({k: v.detach().cpu().clone().contiguous() for k, v in policy.state_dict().items()},
              ctx.out / "base.safetensors")
    summary = {"backbone": name, "suite": suite, "base": f"{bcfg['variant']} trained here", "trained_here": True,
               "pretrain": pretrain, "losses": losses, "wall_s": round(time.perf_counter() - t0, 2)}
    (ctx.out / "base.json").write_text(json.dumps(summary, indent=1))
    ctx.log(f"pretrained {pretrain['steps']} steps: loss {losses[0]:.3f} -> {sum(losses[-20:]) / min(20, len(losses)):.3f}")
