"""evaluate: one cell's validation metrics, its results row (run.json) and its MCAP log.

Every row carries the cell, the metrics, wall time, peak memory, trainable parameters, cache key,
commit, freeze digest and the exploratory flag; the engine concatenates the rows of all cells
into results/<profile>/runs.jsonl.
"""
from __future__ import annotations

import json

from graftbench.engine.context import StageContext
from graftbench.recipe import mcap_log
from graftbench.recipe.evaluate import evaluate
from graftbench.recipe.train import load_trained
from stages.train import cell_setup


def run(ctx: StageContext) -> None:
    data, built, tokens, dev, how = cell_setup(ctx)
    train_dir = ctx.inputs["train"]
    load_trained(built, train_dir)
    trained = json.loads((train_dir / "train.json").read_text())
    cfg = ctx.p("evaluate", dict)
    metrics, predictions = evaluate(built, data, tokens, cfg["sampling_seed"], cfg["control_seed"], cfg["batch_size"],
                                    dev, progress=ctx.progress)
    git = ctx.stamp["git"]
    row = {**ctx.cell, **{k: v for k, v in metrics.items()},
           "wall_time_s": trained["train_wall_s"], "peak_memory": {k: v for k, v in trained.items() if "peak" in k},
           "trainable_params": trained["trainable_params"], "steps": trained["steps"], "device": dev,
           "cache_key": ctx.stamp["key"], "commit": git["commit"], "describe": git["describe"], "dirty": git["dirty"],
           "freeze_digest": ctx.stamp["freeze_digest"], "exploratory": ctx.exploratory, "profile": ctx.profile}
    (ctx.out / "run.json").write_text(json.dumps(row, sort_keys=True) + "\n")
    fps = ctx.p("data.features.fps", int)
    mcap_log.write(ctx.out / "run.mcap", trained["losses"], predictions, fps)
    ctx.log(f"val_mse {metrics['val_mse']:.5f}  val_l1 {metrics['val_l1']:.5f}  ({metrics['n_windows']} windows)")
