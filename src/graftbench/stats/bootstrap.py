"""Paired bootstrap over validation episodes, in jax (jit + vmap), checked against numpy.

Every run scored on one validation set (a backbone-suite pair) stores per-episode sums (squared
error, count). One matrix of resampled episode indices per statistic is drawn from a fixed key
and applied to *every* run, so differences between encoders get intervals from the same
resamples. A resample's MSE is sum(sse[idx]) / sum(n[idx]). Paired resampling is the form that
is fast in jax (one index matrix, vmapped over runs); independent per-run resampling is not.
The intervals measure validation-set noise for a fixed model, not seed-level uncertainty.
"""

from __future__ import annotations

import numpy as np


def episode_arrays(rows: list[dict]) -> tuple[list[str], np.ndarray, np.ndarray]:
    """rows of one validation set -> (episode ids, sse (runs, E), n (runs, E)); episodes must agree."""
    episodes = sorted(rows[0]["per_episode"], key=int)
    for r in rows:
        if sorted(r["per_episode"], key=int) != episodes:
            raise ValueError("runs scored on different validation episodes cannot be paired")
    sse = np.array([[r["per_episode"][e]["sse"] for e in episodes] for r in rows], dtype=np.float64)
    n = np.array([[r["per_episode"][e]["n"] for e in episodes] for r in rows], dtype=np.float64)
    return episodes, sse, n


def indices_numpy(seed: int, resamples: int, episodes: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, episodes, size=(resamples, episodes))


def resampled_mse_numpy(sse: np.ndarray, n: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """(runs, B): the reference implementation."""
    return sse[:, idx].sum(-1) / n[:, idx].sum(-1)


def resampled_mse_jax(sse: np.ndarray, n: np.ndarray, idx: np.ndarray) -> np.ndarray:
    import jax
    import jax.numpy as jnp

    # jax's default precision (float32): toggling x64 globally would also change its random streams
    @jax.jit
    def all_runs(s, c, i):
        def one(s_run, c_run):
            return jnp.take(s_run, i).sum(-1) / jnp.take(c_run, i).sum(-1)

        return jax.vmap(one)(s, c)

    return np.asarray(all_runs(jnp.asarray(sse, jnp.float32), jnp.asarray(n, jnp.float32), jnp.asarray(idx, jnp.int32)))


def indices_jax(seed: int, resamples: int, episodes: int) -> np.ndarray:
    import jax

    key = jax.random.key(seed, impl="rbg")
    return np.asarray(jax.random.randint(key, (resamples, episodes), 0, episodes, dtype="int32"))


def intervals(values: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.percentile(values, [(1 - level) / 2 * 100, (1 + level) / 2 * 100], axis=-1)
    return lo, hi


def paired_cell_intervals(
    rows: list[dict], resamples: int, seed: int, pairs: list[tuple[str, str]], level: float = 0.95
) -> dict:
    """Per validation set (backbone, suite): 95% intervals of every P1 cell's seed-mean MSE and of
    the differences `a - b` for each encoder pair (a, b) of `pairs`, all from one shared episode
    resample (jax, key `seed`)."""
    out = {}
    for backbone, suite in sorted({(r["backbone"], r["suite"]) for r in rows}):
        group = [
            r
            for r in rows
            if (r["backbone"], r["suite"]) == (backbone, suite) and r["protocol"] == "P1" and r.get("per_episode")
        ]
        if not group:
            continue
        episodes, sse, n = episode_arrays(group)
        idx = indices_jax(seed, resamples, len(episodes))
        boot = resampled_mse_jax(sse, n, idx)  # (runs, B)
        by_encoder: dict[str, list[int]] = {}
        for i, r in enumerate(group):
            by_encoder.setdefault(r["encoder"], []).append(i)
        cell = {e: boot[ix].mean(0) for e, ix in by_encoder.items()}  # seed-mean per resample
        entry = {"episodes": len(episodes), "resamples": resamples, "key": seed, "cells": {}, "differences": {}}
        for e, values in sorted(cell.items()):
            lo, hi = intervals(values, level)
            entry["cells"][e] = {"lo": float(lo), "hi": float(hi)}
        for a, b in pairs:
            if a in cell and b in cell:
                diff = cell[a] - cell[b]
                lo, hi = intervals(diff, level)
                entry["differences"][f"{a}-{b}"] = {
                    "a": a,
                    "b": b,
                    "lo": float(lo),
                    "hi": float(hi),
                    "share_a_lower": float((diff < 0).mean()),
                }
        out[f"{backbone}/{suite}"] = entry
    return out
