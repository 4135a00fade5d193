"""evaluate: one cell's validation metrics, its results row (run.json) and its MCAP log.

run.json holds what the inputs determine: the cell's axes, the metrics (with per-episode sums),
the trainable parameter count, the step budget and which encoder weights (timm tag, hub id). The engine joins each row with its provenance
(cache key, commit, freeze digest, exploratory flag, profile, settings) and the nodes' notes
(wall time, memory, device) into results/<profile>/runs.jsonl.
"""

from __future__ import annotations

import json
import time

from graftbench.atomic import write_json_atomic
from graftbench.engine.context import StageContext
from graftbench.recipe import mcap_log
from graftbench.recipe.evaluate import evaluate
from graftbench.recipe.train import load_trained, peak_memory_mb
from graftbench.records import ResultRow, check
from stages.train import cell_setup


def encoder_weights(built) -> dict:
    """Which weights the cell's candidate encoder stands for: timm's pinned `<architecture>.<tag>`
    and its hub repository (with random weights: whose architecture and config), and whether they
    were loaded; None for the backbone's own tower."""
    encoder = built.vision.encoder if built.vision is not None else None
    if encoder is None:
        return {"pretrained_tag": None, "hf_hub_id": None, "encoder_pretrained": None}
    return {
        "pretrained_tag": encoder.pretrained_tag,
        "hf_hub_id": encoder.hf_hub_id,
        "encoder_pretrained": built.spec.pretrained,
    }


def run(ctx: StageContext) -> None:
    setup = cell_setup(ctx)
    built = setup.built
    train_dir = ctx.input("train")
    load_trained(built, train_dir)
    trained = json.loads((train_dir / "train.json").read_text())
    cfg = ctx.cfg.evaluate
    t0 = time.perf_counter()
    metrics, predictions = evaluate(
        built, setup.data, setup.grids, cfg.sampling_seed, cfg.control_seed, cfg.batch_size, progress=ctx.progress
    )
    ctx.note(wall_s=round(time.perf_counter() - t0, 3), device=setup.device, **peak_memory_mb(setup.device))
    row = {
        **ctx.cell.model_dump(),
        **metrics,
        "trainable_params": trained["trainable_params"],
        "token_grid": trained.get("token_grid"),  # tokens x width per camera, as the language model sees them
        "steps": trained["steps"],
        **encoder_weights(built),
        "compute_dtype": built.compute_dtype,  # the frozen weights' dtype on this run's device (recipe.precision)
        "backbone_settings": built.settings,  # compile, checkpointing, decoding steps, attention (backbones.loading)
    }
    write_json_atomic(ctx.out / "run.json", check(ResultRow, row, "run.json"), indent=None)
    mcap_log.write(ctx.out / "run.mcap", trained["losses"], predictions, ctx.cfg.data.features.fps)
    ctx.log(f"val_mse {metrics['val_mse']:.5f}  val_l1 {metrics['val_l1']:.5f}  ({metrics['n_windows']} windows)")
