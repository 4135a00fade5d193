"""The calibration check: does the ranking machinery recover an encoder order planted by construction?

The calibration profile (profiles/calibration.yaml, docs/calibration.md) runs one architecture
behind image views that see less and less of the image (graftbench.graft.encoders: calib_*), and
declares the order their val_mse must take per suite as tiers, best first (`stats.calibration`):
encoders within a tier close together, each tier clearly better than the next. Per
(backbone, suite), from the results rows only:

  order     the seed-mean order against the planted tier ranks: Spearman's rho and Kendall's tau,
            each with its exact permutation p (one-sided: agreement at least this strong by chance),
            and the floor of that p, which ties in the planted order set
  apart     every pair across adjacent tiers: the better-tier encoder lower on every seed
            (directional consistency), and the 95% paired-bootstrap interval of the seed-mean
            difference (validation episodes resampled) below zero
  close     consecutive members of one tier: seed means within `close_fraction` of the suite's span
  top-1     the lowest seed mean, in the planted first tier or not; and per suite whether it is the
            same on both backbones (transfer), with the cross-backbone Spearman of the seed means

`recovered` holds when every apart and close pair holds. A pair that does not is named with why
(direction, seeds, interval) and, for an apart pair, the seeds per encoder its gap would need
(tables.seeds_for_gap: a planning rule, not a power analysis).
"""

from __future__ import annotations

from . import bootstrap, tables
from .ranks import exact_test, kendall, spearman


def pairs(tiers: list[list[str]]) -> list[tuple[str, str, str]]:
    """(a, b, kind): "apart" for a in tier t and b in tier t+1 (a planted lower), "close" for
    consecutive members of one tier."""
    out = [(a, b, "close") for tier in tiers for a, b in zip(tier, tier[1:], strict=False)]
    out += [(a, b, "apart") for upper, lower in zip(tiers, tiers[1:], strict=False) for a in upper for b in lower]
    return out


def planted_ranks(tiers: list[list[str]]) -> dict[str, float]:
    """1-based ranks of the planted order, a tier's members sharing their average rank."""
    ranks, start = {}, 1
    for tier in tiers:
        for e in tier:
            ranks[e] = start + (len(tier) - 1) / 2
        start += len(tier)
    return ranks


CLOSE_FRACTION = 0.25  # profile_schema.Calibration's default


def check(rows: list[dict], config: dict, boot_cfg: dict) -> dict:
    """`config`: the profile's `stats.calibration` ({planted, close_fraction}); `boot_cfg`: its
    `stats.bootstrap`. -> {"cells": {"backbone/suite": ...}, "transfer": {suite: ...},
    "recovered": n, "checked": n}."""
    planted, close_fraction = config["planted"], config.get("close_fraction", CLOSE_FRACTION)
    rows = [r for r in rows if r["protocol"] == "P1"]
    summary = tables.cell_summary(rows)
    every_pair = sorted({(a, b) for tiers in planted.values() for a, b, _ in pairs(tiers)})
    intervals = bootstrap.paired_cell_intervals(rows, boot_cfg["resamples"], boot_cfg["seed"], every_pair)
    cells = {}
    for backbone, suite in sorted({(r["backbone"], r["suite"]) for r in rows}):
        if suite not in planted:
            continue
        cells[f"{backbone}/{suite}"] = _cell(
            rows, summary, backbone, suite, planted[suite], close_fraction, intervals.get(f"{backbone}/{suite}", {})
        )
    transfer = {}
    for suite, tiers in sorted(planted.items()):
        tops = {b: c["top1"] for key, c in cells.items() for b, s in [key.split("/")] if s == suite}
        if len(tops) < 2:
            continue
        corr = tables.rank_correlation(summary, suite)
        transfer[suite] = {
            "top1": tops,
            "transfers": len(set(tops.values())) == 1,
            "planted_top1": tiers[0],
            "rank_correlation": corr,
            # a strict planted order (one encoder per tier) makes the planted cross-backbone rho +1
            "planted_rho": 1.0 if all(len(t) == 1 for t in tiers[:-1]) else None,
        }
    return {
        "planted": planted,
        "close_fraction": close_fraction,
        "cells": cells,
        "transfer": transfer,
        "checked": len(cells),
        "recovered": sum(c["recovered"] for c in cells.values()),
    }


def _cell(rows, summary, backbone, suite, tiers, close_fraction, boot) -> dict:
    encoders = [e for tier in tiers for e in tier]
    missing = [e for e in encoders if (backbone, suite, e, "P1") not in summary]
    if missing:
        return {"recovered": False, "why": [f"not run: {', '.join(missing)}"], "top1": None, "pairs": []}
    cell = {e: summary[(backbone, suite, e, "P1")] for e in encoders}
    means = {e: c["mean"] for e, c in cell.items()}
    span = max(means.values()) - min(means.values())
    ranks = planted_ranks(tiers)
    x, y = [ranks[e] for e in encoders], [means[e] for e in encoders]
    out_pairs, why = [], []
    for a, b, kind in pairs(tiers):
        gap = means[b] - means[a]  # planted apart: > 0
        entry = {"a": a, "b": b, "kind": kind, "gap": gap, "relative": gap / means[a] if means[a] else None}
        if kind == "close":
            entry["holds"] = abs(gap) <= close_fraction * span
            if not entry["holds"]:
                why.append(f"{a} and {b} not close: |gap| {abs(gap):.4f} > {close_fraction:g} x span {span:.4f}")
        else:
            d = tables.directional(rows, a, b)[(backbone, suite)]
            ci = boot.get("differences", {}).get(f"{a}-{b}")  # a - b: planted < 0
            entry.update(
                seeds=len(d["seeds"]),
                a_lower_seeds=d[f"{a}_lower"],
                interval=[ci["lo"], ci["hi"]] if ci else None,
            )
            consistent = d[f"{a}_lower"] == len(d["seeds"]) and d["seeds"]
            clear = ci is not None and ci["hi"] < 0
            entry["holds"] = bool(consistent and clear and gap > 0)
            if cell[a]["std"] is not None and cell[b]["std"] is not None:
                entry["pooled_std"], entry["seeds_needed"] = tables.seeds_for_gap(gap, cell[a]["std"], cell[b]["std"])
            if not entry["holds"]:
                reasons = []
                if gap <= 0:
                    reasons.append(f"{b} scores lower ({means[b]:.4f} vs {means[a]:.4f})")
                if not consistent:
                    reasons.append(f"{a} lower on {d[f'{a}_lower']} of {len(d['seeds'])} seeds")
                if not clear and ci:
                    reasons.append(f"bootstrap interval of {a} - {b} [{ci['lo']:+.4f}, {ci['hi']:+.4f}] reaches 0")
                needed = entry.get("seeds_needed")
                if needed:
                    reasons.append(f"about {needed} seeds per encoder would separate this gap")
                why.append(f"{a} < {b} not recovered: " + "; ".join(reasons))
        out_pairs.append(entry)
    top1 = min(means, key=means.get)
    return {
        "means": means,
        "seeds": {e: dict(zip(c["seeds"], c["values"], strict=True)) for e, c in cell.items()},
        "recovered_order": sorted(encoders, key=means.get),
        "span": span,
        "spearman": _exact(x, y, spearman),
        "kendall": _exact(x, y, kendall),
        # the smallest p any ordering can reach: an order that agrees with every tier; a tied tier
        # (object: three rungs) leaves several such orders, so p cannot fall below their share
        "p_floor": _exact(x, x, spearman)["p_one_sided"],
        "pairs": out_pairs,
        "top1": top1,
        "top1_planted": top1 in tiers[0],
        "recovered": not why,
        "why": why,
    }


def _exact(x: list[float], y: list[float], statistic) -> dict:
    test = exact_test(x, y, statistic)
    return {"value": test["statistic"], "p_one_sided": test["p_one_sided_greater"], "orderings": test["orderings"]}
