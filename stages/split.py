"""split: episode-level train/validation split, window starts, and training-only statistics.

Outputs:
  split.json                  per suite: episode lists, their digest, window rule, window counts
  windows/<suite>_<part>.npy  global frame indices that start a window (train, val), in order
  stats/<suite>.json          action/state statistics of the training episodes only (no leakage)
"""
from __future__ import annotations

import json

import numpy as np

from graftbench.data import lerobot_io
from graftbench.data import split as sp
from graftbench.engine.context import StageContext
from graftbench.engine.errors import ConfigError


def run(ctx: StageContext) -> None:
    datasets = json.loads((ctx.inputs["fetch"] / "datasets.json").read_text())
    val_fraction = ctx.p("split.val_fraction", float)
    seed = ctx.p("split.seed", int)
    chunk = ctx.p("split.chunk", int)
    rule = ctx.p("split.window_rule", str)
    if rule not in sp.WINDOW_RULES:
        raise ConfigError(ctx.profile_path, "split.window_rule", f"{rule!r} unknown", f"one of {sp.WINDOW_RULES}")
    (ctx.out / "windows").mkdir()
    (ctx.out / "stats").mkdir()
    summary = {}
    for suite, info in sorted(datasets.items()):
        root = ctx.inputs["fetch"] / info["folder"]
        episodes = lerobot_io.episodes(root, info["repo_id"])
        by_index = {e["episode_index"]: e for e in episodes}
        parts = sp.split_episodes(list(by_index), val_fraction, seed)
        counts = {}
        for part, eps in parts.items():
            starts = sp.window_starts([by_index[e] for e in eps], chunk, rule)
            np.save(ctx.out / "windows" / f"{suite}_{part}.npy", starts)
            counts[part] = int(len(starts))
        cols = lerobot_io.read_columns(root, ("observation.state", "action", "episode_index", "index"))
        train_mask = np.isin(cols["episode_index"], parts["train"])
        suite_stats = {key: sp.stats(cols[key][train_mask], cols["episode_index"][train_mask])
                       for key in ("action", "observation.state")}
        suite_stats["rule"] = ("computed from training-split frames only; q01/q99 are true quantiles "
                               "(numpy linear); *_lerobot_rule are count-weighted per-episode averages")
        (ctx.out / "stats" / f"{suite}.json").write_text(json.dumps(suite_stats, indent=1, sort_keys=True))
        summary[suite] = {"train_episodes": parts["train"], "val_episodes": parts["val"],
                          "episodes_digest": sp.split_digest(parts), "window_rule": rule, "chunk": chunk,
                          "fps": info["fps"], "windows": counts, "val_fraction": val_fraction, "seed": seed}
        ctx.log(f"{suite}: {len(parts['train'])}/{len(parts['val'])} episodes, "
                f"{counts['train']}/{counts['val']} windows (train/val, rule {rule})")
    (ctx.out / "split.json").write_text(json.dumps(summary, indent=1, sort_keys=True))
