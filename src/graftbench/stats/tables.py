"""Statistics of the study from the results rows only (runs.jsonl); nothing is recomputed from models.

  cell_summary        per (backbone, suite, encoder, protocol): mean, sample std (ddof 1), n, delta vs best
  directional         SigLIP vs DINOv2 per (backbone, suite): seeds in each direction
  rank_correlation    cross-backbone Spearman rho / Kendall tau over the common encoders, with exact
                      permutation p-values over all N! orderings, one-sided (rho >= observed) and
                      two-sided (|rho| >= |observed|), labelled
  top1_transfer       the non-reliable-transfer event: a different top-1, or a top-1 that is not the
                      same at every seed of the large backbone
  effect_sizes        Cohen's d and the paired t over shared seeds -- descriptive only
"""
from __future__ import annotations

import itertools
import math
import statistics
from collections import defaultdict

from .released import kendall, spearman


def _key(r):
    return r["backbone"], r["suite"], r["encoder"], r["protocol"]


def cell_summary(rows: list[dict], metric: str = "val_mse") -> dict:
    groups = defaultdict(dict)
    for r in rows:
        groups[_key(r)][r["seed"]] = r[metric]
    out = {}
    for key, by_seed in groups.items():
        vals = [by_seed[s] for s in sorted(by_seed)]
        out[key] = {"mean": statistics.fmean(vals), "std": statistics.stdev(vals) if len(vals) > 1 else None,
                    "n": len(vals), "seeds": sorted(by_seed), "values": vals}
    best = defaultdict(lambda: math.inf)
    for (b, s, e, p), c in out.items():
        if p == "P1":
            best[(b, s)] = min(best[(b, s)], c["mean"])
    for (b, s, e, p), c in out.items():
        c["delta_vs_best"] = c["mean"] - best[(b, s)] if p == "P1" else None
    return out


def directional(rows: list[dict], a: str = "siglip_base", b: str = "dinov2_small", metric: str = "val_mse") -> dict:
    per = defaultdict(dict)
    for r in rows:
        if r["protocol"] == "P1" and r["encoder"] in (a, b):
            per[(r["backbone"], r["suite"])].setdefault(r["seed"], {})[r["encoder"]] = r[metric]
    out = {}
    for cell, seeds in sorted(per.items()):
        shared = sorted(s for s, v in seeds.items() if a in v and b in v)
        a_wins = [s for s in shared if seeds[s][a] < seeds[s][b]]
        out[cell] = {"seeds": shared, f"{a}_lower": len(a_wins), f"{b}_lower": len(shared) - len(a_wins)}
    return out


def permutation_p(x: list[float], y: list[float]) -> dict:
    """Exact permutation p-values of Spearman's rho over all len(y)! orderings of y."""
    observed = spearman(x, y)
    rhos = [spearman(x, list(p)) for p in itertools.permutations(y)]
    eps = 1e-12
    return {"rho": observed, "orderings": len(rhos),
            "p_one_sided_greater": sum(r >= observed - eps for r in rhos) / len(rhos),
            "p_two_sided": sum(abs(r) >= abs(observed) - eps for r in rhos) / len(rhos)}


def rank_correlation(summary: dict, suite: str, small: str = "smolvla", large: str = "pi05") -> dict | None:
    enc = sorted({e for (b, s, e, p) in summary if p == "P1" and s == suite and b == small} &
                 {e for (b, s, e, p) in summary if p == "P1" and s == suite and b == large})
    if len(enc) < 3:
        return None
    x = [summary[(small, suite, e, "P1")]["mean"] for e in enc]
    y = [summary[(large, suite, e, "P1")]["mean"] for e in enc]
    return {"encoders": enc, "kendall_tau": kendall(x, y), **permutation_p(x, y)}


def top1_transfer(rows: list[dict], summary: dict, suite: str, small: str = "smolvla", large: str = "pi05") -> dict | None:
    def top1(backbone):
        cands = {e: c["mean"] for (b, s, e, p), c in summary.items() if b == backbone and s == suite and p == "P1"}
        return min(cands, key=cands.get) if cands else None

    t_small, t_large = top1(small), top1(large)
    if t_small is None or t_large is None:
        return None
    seed_top1 = {}
    for r in rows:
        if r["backbone"] == large and r["suite"] == suite and r["protocol"] == "P1":
            cur = seed_top1.get(r["seed"])
            if cur is None or r["val_mse"] < cur[1]:
                seed_top1[r["seed"]] = (r["encoder"], r["val_mse"])
    stable = len({e for e, _ in seed_top1.values()}) == 1
    return {"top1_small": t_small, "top1_large": t_large,
            "seed_top1_large": {s: e for s, (e, _) in sorted(seed_top1.items())}, "large_top1_seed_stable": stable,
            "non_reliable_transfer": (t_small != t_large) or not stable}


def effect_sizes(summary: dict, a: tuple, b: tuple) -> dict:
    """Cohen's d (pooled sd) and the paired t over shared seeds: descriptive diagnostics only."""
    ca, cb = summary[a], summary[b]
    va, vb = dict(zip(ca["seeds"], ca["values"])), dict(zip(cb["seeds"], cb["values"]))
    sd = math.sqrt(((ca["n"] - 1) * (ca["std"] or 0) ** 2 + (cb["n"] - 1) * (cb["std"] or 0) ** 2) / (ca["n"] + cb["n"] - 2))
    d = (ca["mean"] - cb["mean"]) / sd if sd else math.inf
    shared = sorted(set(va) & set(vb))
    diffs = [va[s] - vb[s] for s in shared]
    t = (statistics.fmean(diffs) / (statistics.stdev(diffs) / math.sqrt(len(diffs)))
         if len(diffs) > 1 and statistics.stdev(diffs) > 0 else None)
    return {"cohen_d": d, "paired_t": t, "paired_df": len(diffs) - 1, "label": "descriptive, not a significance test"}
