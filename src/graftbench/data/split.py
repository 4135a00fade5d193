"""Episode-level split, action-chunk windows and normalisation statistics (training episodes only).

Window rules (a window is the frame an observation is taken at, plus the T actions from it):
  full_chunk  t may start a window only if all T actions lie inside the episode: L - T + 1 windows
              per episode of length L (none if L < T). No padding ever reaches the loss.
  padded      every frame starts a window; actions past the episode end repeat the last action
              and are flagged in `action_is_pad` (lerobot's delta_timestamps behaviour): L windows.
The profile picks the rule; the split stage records the counts per suite and partition so the
paper profile can be compared with the paper's 24,913 / 6,457.
"""

from __future__ import annotations

import numpy as np

from ..engine.hashing import sha256_json

WINDOW_RULES = ("full_chunk", "padded")
NORM_STATS_DIR = "norm_stats"  # the split stage's folder of <suite>.json normalisation statistics


def split_episodes(episode_indices: list[int], val_fraction: float, seed: int) -> dict[str, list[int]]:
    """Seeded permutation of the episodes; the first round(f*n) are validation. Disjoint by construction."""
    if not 0 < val_fraction < 1:
        raise ValueError(f"val_fraction must be in (0, 1), got {val_fraction}")
    eps = np.array(sorted(episode_indices))
    perm = np.random.default_rng(seed).permutation(eps)
    n_val = max(1, int(round(val_fraction * len(eps))))
    if n_val >= len(eps):
        raise ValueError(f"{len(eps)} episodes are too few for a validation fraction of {val_fraction}")
    return {"train": sorted(int(e) for e in perm[n_val:]), "val": sorted(int(e) for e in perm[:n_val])}


def window_starts(episodes: list[dict], chunk: int, rule: str) -> np.ndarray:
    """Global frame indices that start a window, for the given episodes ({from, length}), in order."""
    if rule not in WINDOW_RULES:
        raise ValueError(f"unknown window rule {rule!r}; use one of {WINDOW_RULES}")
    starts = []
    for ep in episodes:
        n = ep["length"] - chunk + 1 if rule == "full_chunk" else ep["length"]
        starts.append(ep["from"] + np.arange(max(n, 0)))
    return np.concatenate(starts).astype(np.int64) if starts else np.zeros(0, np.int64)


def chunk_indices(start: int, episode_end: int, chunk: int) -> tuple[np.ndarray, np.ndarray]:
    """Frame indices of the T actions from `start`, clamped to the episode, and the padding mask."""
    idx = start + np.arange(chunk)
    pad = idx >= episode_end
    return np.minimum(idx, episode_end - 1), pad


def norm_stats(values: np.ndarray, episode_of_frame: np.ndarray) -> dict:
    """Per-dimension normalisation statistics of training frames (what the policy's normaliser reads).

    q01/q99 are true quantiles of all training frames (numpy 'linear'). lerobot's stored global
    quantiles are count-weighted averages of per-episode quantiles, which is not a quantile of
    anything; that value is kept alongside as `q01_lerobot_rule`/`q99_lerobot_rule` for comparison.
    """
    v = values.astype(np.float64)
    out = {
        "mean": v.mean(0),
        "std": v.std(0),
        "min": v.min(0),
        "max": v.max(0),
        "q01": np.quantile(v, 0.01, axis=0),
        "q99": np.quantile(v, 0.99, axis=0),
        "count": [len(v)],
    }
    eps, counts = np.unique(episode_of_frame, return_counts=True)
    per_ep = {q: np.stack([np.quantile(v[episode_of_frame == e], q, axis=0) for e in eps]) for q in (0.01, 0.99)}
    w = counts[:, None] / counts.sum()
    out["q01_lerobot_rule"] = (per_ep[0.01] * w).sum(0)
    out["q99_lerobot_rule"] = (per_ep[0.99] * w).sum(0)
    return {k: np.asarray(x).tolist() for k, x in out.items()}


def split_digest(split: dict[str, list[int]]) -> str:
    return sha256_json({"train": split["train"], "val": split["val"]})
