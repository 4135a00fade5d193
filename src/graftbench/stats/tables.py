"""Statistics of the study from the cells' results rows only (run.json); nothing is recomputed from models.

cell_summary        per (backbone, suite, encoder, protocol): mean, sample std (ddof 1), n, delta vs best
directional         the headline pair (freeze.yaml study.headline_pair) per (backbone, suite): seeds in
                    each direction
rank_correlation    cross-backbone Spearman rho / Kendall tau over the common encoders, with exact
                    permutation p-values over all N! orderings (stats.ranks.permutation_p)
top1_transfer       the non-reliable-transfer event: a different top-1, or a top-1 that is not the
                    same at every seed of the large backbone
effect_sizes        Cohen's d and the paired t over shared seeds -- descriptive only
confounds           Spearman between each encoder's params / ImageNet top-1 / latency and its
                    grafting rank (rank 1 = lowest mean MSE)
native_anchor       native policy vs best grafted encoder per (backbone, suite)
protocol_pairs      P2 (LoRA) and pooling-head cells next to their P1 / average-pool partners, at one seed
seed_sufficiency    seeds per encoder for the top-1 gap to clear cross-seed noise
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict

from .ranks import average_ranks, kendall, permutation_p, spearman


def _key(r):
    return r["backbone"], r["suite"], r["encoder"], r["protocol"]


def cell_summary(rows: list[dict], metric: str = "val_mse") -> dict:
    groups = defaultdict(dict)
    for r in rows:
        groups[_key(r)][r["seed"]] = r[metric]
    out = {}
    for key, by_seed in groups.items():
        vals = [by_seed[s] for s in sorted(by_seed)]
        out[key] = {
            "mean": statistics.fmean(vals),
            "std": statistics.stdev(vals) if len(vals) > 1 else None,
            "n": len(vals),
            "seeds": sorted(by_seed),
            "values": vals,
        }
    best = defaultdict(lambda: math.inf)
    for (b, s, _e, p), c in out.items():
        if p == "P1":
            best[(b, s)] = min(best[(b, s)], c["mean"])
    for (b, s, _e, p), c in out.items():
        c["delta_vs_best"] = c["mean"] - best[(b, s)] if p == "P1" else None
    return out


def directional(rows: list[dict], a: str, b: str, metric: str = "val_mse") -> dict:
    """P1 encoders `a` vs `b` per (backbone, suite): over their shared seeds, how often each is lower."""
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


def rank_correlation(summary: dict, suite: str, small: str = "smolvla", large: str = "pi05") -> dict | None:
    enc = sorted(
        {e for (b, s, e, p) in summary if p == "P1" and s == suite and b == small}
        & {e for (b, s, e, p) in summary if p == "P1" and s == suite and b == large}
    )
    if len(enc) < 3:
        return None
    x = [summary[(small, suite, e, "P1")]["mean"] for e in enc]
    y = [summary[(large, suite, e, "P1")]["mean"] for e in enc]
    return {"encoders": enc, "kendall_tau": kendall(x, y), **permutation_p(x, y)}


def top1_transfer(
    rows: list[dict], summary: dict, suite: str, small: str = "smolvla", large: str = "pi05"
) -> dict | None:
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
    return {
        "top1_small": t_small,
        "top1_large": t_large,
        "seed_top1_large": {s: e for s, (e, _) in sorted(seed_top1.items())},
        "large_top1_seed_stable": stable,
        "non_reliable_transfer": (t_small != t_large) or not stable,
    }


def effect_sizes(summary: dict, a: tuple, b: tuple) -> dict:
    """Cohen's d (pooled sd) and the paired t over shared seeds: descriptive diagnostics only."""
    ca, cb = summary[a], summary[b]
    va, vb = dict(zip(ca["seeds"], ca["values"], strict=False)), dict(zip(cb["seeds"], cb["values"], strict=False))
    sd = math.sqrt(
        ((ca["n"] - 1) * (ca["std"] or 0) ** 2 + (cb["n"] - 1) * (cb["std"] or 0) ** 2) / (ca["n"] + cb["n"] - 2)
    )
    d = (ca["mean"] - cb["mean"]) / sd if sd else math.inf
    shared = sorted(set(va) & set(vb))
    diffs = [va[s] - vb[s] for s in shared]
    t = (
        statistics.fmean(diffs) / (statistics.stdev(diffs) / math.sqrt(len(diffs)))
        if len(diffs) > 1 and statistics.stdev(diffs) > 0
        else None
    )
    return {"cohen_d": d, "paired_t": t, "paired_df": len(diffs) - 1, "label": "descriptive, not a significance test"}


def p1_means(summary: dict, backbone: str, suite: str) -> dict[str, float]:
    return {e: c["mean"] for (b, s, e, p), c in summary.items() if (b, s, p) == (backbone, suite, "P1")}


def grafting_ranks(means: dict[str, float]) -> dict[str, float]:
    """Rank 1 = lowest MSE (ties share the average rank)."""
    names = sorted(means)
    return dict(zip(names, average_ranks([means[n] for n in names]), strict=False))


def confounds(summary: dict, meta: dict[str, dict]) -> dict:
    """meta: {encoder: {params_m, imagenet_top1, latency_ms}} -> per (backbone, suite): rho per confound."""
    out = {}
    for backbone, suite in sorted({(b, s) for (b, s, e, p) in summary if p == "P1"}):
        ranks = grafting_ranks({e: m for e, m in p1_means(summary, backbone, suite).items() if e in meta})
        if len(ranks) < 3:
            continue
        enc = sorted(ranks)
        out[f"{backbone}/{suite}"] = {
            "encoders": enc,
            "rank": [ranks[e] for e in enc],
            **{
                f: spearman([meta[e][f] for e in enc], [ranks[e] for e in enc])
                for f in ("params_m", "imagenet_top1", "latency_ms")
                # a property unknown for one encoder, or the same for all (one architecture behind
                # several views: the calibration ladder), has no rank correlation
                if all(meta[e].get(f) is not None for e in enc) and len({meta[e][f] for e in enc}) > 1
            },
        }
    return out


def native_anchor(summary: dict) -> dict:
    out = {}
    for (b, s, _e, p), c in sorted(summary.items()):
        if p != "native":
            continue
        grafted = p1_means(summary, b, s)
        best = min(grafted, key=grafted.get) if grafted else None
        out[f"{b}/{s}"] = {
            "native_mean": c["mean"],
            "native_std": c["std"],
            "native_n": c["n"],
            "best_encoder": best,
            "best_grafted_mean": grafted.get(best),
            "grafted_minus_native": grafted[best] - c["mean"] if best else None,
        }
    return out


def protocol_pairs(rows: list[dict], protocol: str, partner: str, seed: int) -> dict:
    """Seed-`seed` cells of `protocol` next to the same cell under `partner` (e.g. P2 vs P1)."""
    index = {(r["backbone"], r["suite"], r["encoder"], r["protocol"], r["seed"]): r for r in rows}
    out = {}
    for (b, s, e, p, sd), r in sorted(index.items()):
        if p != protocol or sd != seed:
            continue
        other = index.get((b, s, e, partner, seed))
        out[f"{b}/{s}/{e}"] = {
            protocol: r["val_mse"],
            partner: other["val_mse"] if other else None,
            f"{protocol}_trainable": r.get("trainable_params"),
            f"{partner}_trainable": other.get("trainable_params") if other else None,
            f"{protocol}_steps": r.get("steps"),
            f"{partner}_steps": other.get("steps") if other else None,
        }
    return out


def seed_sufficiency(summary: dict, z: float = 2.0) -> dict:
    """Seeds per encoder for the top-1 vs runner-up gap to exceed z standard errors.

    With n seeds each, the difference of the two means has standard error s*sqrt(2/n), s the
    pooled cross-seed std; the gap delta clears z of them once n >= 2 (z s / delta)^2. A rule of
    thumb for planning seeds on near-tie suites, not a power analysis.
    """
    out = {}
    for backbone, suite in sorted({(b, s) for (b, s, e, p) in summary if p == "P1"}):
        means = p1_means(summary, backbone, suite)
        if len(means) < 2:
            continue
        first, second = sorted(means, key=means.get)[:2]
        ca, cb = summary[(backbone, suite, first, "P1")], summary[(backbone, suite, second, "P1")]
        if ca["std"] is None or cb["std"] is None:
            out[f"{backbone}/{suite}"] = {
                "top1": first,
                "runner_up": second,
                "gap": means[second] - means[first],
                "seeds_needed": None,
                "why": "one seed only: no cross-seed noise estimate",
            }
            continue
        gap = means[second] - means[first]
        pooled, needed = seeds_for_gap(gap, ca["std"], cb["std"], z)
        out[f"{backbone}/{suite}"] = {
            "top1": first,
            "runner_up": second,
            "gap": gap,
            "pooled_std": pooled,
            "seeds_now": min(ca["n"], cb["n"]),
            "z": z,
            "seeds_needed": needed,
        }
    return out


def seeds_for_gap(gap: float, std_a: float, std_b: float, z: float = 2.0) -> tuple[float, int | None]:
    """(pooled cross-seed std, seeds per encoder for a gap of `gap` to clear z standard errors;
    None for a gap <= 0). See seed_sufficiency."""
    pooled = math.sqrt((std_a**2 + std_b**2) / 2)
    needed = math.ceil(2 * (z * pooled / gap) ** 2) if gap > 0 else None
    return pooled, max(2, needed) if needed else None
