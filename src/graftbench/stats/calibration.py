"""The calibration check: does the ranking machinery recover an encoder order planted by construction?

The calibration profile (profiles/calibration.yaml, docs/calibration.md) runs planted-information
rungs (graftbench.graft.rungs: fixed encoders that read the quantity a synthetic suite's action
depends on, degraded by a planted amount) and declares the order their val_mse must take per suite
as tiers, best first (`stats.calibration`): encoders within a tier close together, each tier
clearly better than the next. Per (backbone, suite), from the results rows only:

  order     the seed-mean order against the planted tier ranks: Spearman's rho and Kendall's tau,
            each with its exact permutation p (one-sided: agreement at least this strong by chance),
            and the floor of that p, which ties in the planted order set; the same per seed (is the
            order there at every seed, not only on average?)
  apart     every pair across adjacent tiers: the better-tier encoder lower on every seed
            (directional consistency), and the 95% paired-bootstrap interval of the seed-mean
            difference (validation episodes resampled) below zero
  close     consecutive members of one tier: seed means within `close_fraction` of the suite's span
  top-1     the lowest seed mean, in the planted first tier or not; and per suite whether it is the
            same on both backbones (transfer), with the cross-backbone Spearman of the seed means

`recovered` holds when every apart and close pair holds. A pair that does not is named with why
(direction, seeds, interval) and, for an apart pair, the power the pair test has at its measured
gap and seed spread with the profile's seeds, and the seeds per encoder that would give it 80%
(stats.power: normal approximation). `verify_rows` turns the check into `graftbench verify`'s rows.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from . import bootstrap, power, tables
from .ranks import exact_test, kendall, spearman

if TYPE_CHECKING:
    from ..profile_schema import Bootstrap, Calibration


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


def check(rows: list[dict], config: Calibration, boot: Bootstrap) -> dict:
    """`config`: the profile's `stats.calibration`; `boot`: its `stats.bootstrap`.
    -> {"cells": {"backbone/suite": ...}, "transfer": {suite: ...}, "recovered": n, "checked": n}."""
    planted, close_fraction = config.planted, config.close_fraction
    rows = [r for r in rows if r["protocol"] == "P1"]
    summary = tables.cell_summary(rows)
    every_pair = sorted({(a, b) for tiers in planted.values() for a, b, _ in pairs(tiers)})
    intervals = bootstrap.paired_cell_intervals(rows, boot.resamples, boot.seed, every_pair)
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
        if kind == "close":
            entry, failed = _close_pair(a, b, means, span, close_fraction)
        else:
            entry, failed = _apart_pair(a, b, cell, tables.directional(rows, a, b)[(backbone, suite)], boot)
        why += [failed] * bool(failed)
        out_pairs.append(entry)
    top1 = min(means, key=means.get)
    return {
        "means": means,
        "seeds": {e: dict(zip(c["seeds"], c["values"], strict=True)) for e, c in cell.items()},
        "recovered_order": sorted(encoders, key=means.get),
        "span": span,
        "spearman": _exact(x, y, spearman),
        "kendall": _exact(x, y, kendall),
        # the smallest p any ordering can reach: an order that agrees with every tier; a tier of
        # several encoders leaves several such orders, so p cannot fall below their share
        "p_floor": _exact(x, x, spearman)["p_one_sided"],
        "per_seed": _per_seed(cell, encoders, ranks, tiers),
        "intervals": boot.get("cells", {}),
        "pairs": out_pairs,
        "top1": top1,
        "top1_planted": top1 in tiers[0],
        "recovered": not why,
        "why": why,
    }


def _pair_entry(a: str, b: str, kind: str, means: dict) -> dict:
    gap = means[b] - means[a]  # planted apart: > 0
    return {"a": a, "b": b, "kind": kind, "gap": gap, "relative": gap / means[a] if means[a] else None}


def _close_pair(a: str, b: str, means: dict, span: float, close_fraction: float) -> tuple[dict, str]:
    """Two members of one tier: close when their seed means lie within `close_fraction` of the
    cell's span -> (the pair's entry, why it fails or "")."""
    entry = _pair_entry(a, b, "close", means)
    gap = entry["gap"]
    entry["holds"] = abs(gap) <= close_fraction * span
    if entry["holds"]:
        return entry, ""
    return entry, f"{a} and {b} not close: |gap| {abs(gap):.4f} > {close_fraction:g} x span {span:.4f}"


def _apart_pair(a: str, b: str, cell: dict, d: dict, boot: dict) -> tuple[dict, str]:
    """`a` planted a tier above `b`: lower on every seed (`d`: tables.directional of the cell) and
    the bootstrap interval of a - b below zero -> (the pair's entry with its power, why it fails or "")."""
    means = {e: c["mean"] for e, c in cell.items()}
    entry = _pair_entry(a, b, "apart", means)
    gap = entry["gap"]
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
        entry.update(_pair_power(entry, cell[a], cell[b]))
    if entry["holds"]:
        return entry, ""
    reasons = _apart_reasons(entry, means, d, ci, bool(consistent), clear, boot)
    return entry, f"{a} < {b} not recovered: " + "; ".join(reasons)


def _apart_reasons(entry: dict, means: dict, d: dict, ci: dict | None, consistent: bool, clear: bool, boot: dict):
    """Why an apart pair does not hold, in numbers: direction, seeds, interval, and what would separate it."""
    a, b, gap = entry["a"], entry["b"], entry["gap"]
    reasons = []
    if gap <= 0:
        reasons.append(f"{b} scores lower ({means[b]:.4f} vs {means[a]:.4f})")
    if not consistent:
        reasons.append(f"{a} lower on {d[f'{a}_lower']} of {len(d['seeds'])} seeds")
    if not clear and ci:
        reasons.append(
            f"bootstrap interval of {a} - {b} [{ci['lo']:+.4f}, {ci['hi']:+.4f}] reaches 0 "
            f"(over the {boot.get('episodes', '?')} validation episodes, which every seed shares)"
        )
    if consistent and gap > 0:
        # the seeds agree: the power of the seed test below would be beside the point
        reasons.append(f"every seed has {a} lower: the validation episodes, not the seeds, limit this pair")
    elif entry.get("power") is not None:
        reasons.append(
            f"at a relative gap of {100 * entry['relative']:.1f}% and seed spread "
            f"{100 * entry['relative_std']:.1f}% the pair test has power {entry['power']:.2f} "
            f"with {len(d['seeds'])} seeds; {entry['seeds_for_80']} would give 0.8"
        )
    elif entry.get("seeds_needed"):
        reasons.append(f"about {entry['seeds_needed']} seeds per encoder would separate this gap")
    return reasons


def _pair_power(entry: dict, ca: dict, cb: dict) -> dict:
    """The pair test's power at the pair's measured relative gap and pooled relative seed spread,
    with the seeds it has, and the seeds per encoder for 0.8 (stats.power, normal approximation)."""
    rel_a, rel_b = ca["std"] / ca["mean"], cb["std"] / cb["mean"]
    rel_std = ((rel_a**2 + rel_b**2) / 2) ** 0.5
    rel_gap, n = entry["relative"], min(ca["n"], cb["n"])
    if rel_gap is None or rel_gap <= 0 or rel_std == 0:
        return {"relative_std": rel_std, "power": None, "seeds_for_80": None}
    return {
        "relative_std": rel_std,
        "power": power.pair_power(rel_gap, rel_std, n),
        "seeds_for_80": power.seeds_for(rel_gap, rel_std, 0.8),
    }


def _per_seed(cell: dict, encoders: list[str], ranks: dict, tiers: list[list[str]]) -> dict:
    """Per seed that every encoder of the cell ran: its order, whether that order agrees with every
    planted tier (each apart pair in the planted direction), and the exact p of rho and tau."""
    apart = [(a, b) for a, b, kind in pairs(tiers) if kind == "apart"]
    by_seed = {e: dict(zip(c["seeds"], c["values"], strict=True)) for e, c in cell.items()}
    shared = sorted(set.intersection(*(set(v) for v in by_seed.values())))
    x = [ranks[e] for e in encoders]
    out = {}
    for seed in shared:
        y = [by_seed[e][seed] for e in encoders]
        rho, tau = _exact(x, y, spearman), _exact(x, y, kendall)
        out[str(seed)] = {
            "order": sorted(encoders, key=lambda e: by_seed[e][seed]),
            "agrees": all(by_seed[a][seed] < by_seed[b][seed] for a, b in apart),
            "spearman": rho["value"],
            "spearman_p": rho["p_one_sided"],
            "kendall": tau["value"],
            "kendall_p": tau["p_one_sided"],
        }
    return out


def verify_rows(rows: list[dict], config: Calibration, boot: Bootstrap, where: str) -> list[dict]:
    """`graftbench verify --profile`'s rows for a planted order: one per backbone and suite,
    failing where `rows` (the results log at `where`) do not recover it, with why in numbers."""
    cal = check(rows, config, boot)
    out = []
    for key, c in cal["cells"].items():
        planted = cal["planted"][key.split("/")[1]]
        numbers = ""
        if c.get("spearman"):
            in_order = sum(s["agrees"] for s in c["per_seed"].values())
            numbers = (
                f"rho {c['spearman']['value']:+.2f} (p {c['spearman']['p_one_sided']:.3f}), "
                f"tau {c['kendall']['value']:+.2f} (p {c['kendall']['p_one_sided']:.3f}); "
                f"{in_order} of {len(c['per_seed'])} seeds in the planted order"
            )
        out.append(
            {
                "id": f"calibration:{key}",
                "where": where,
                "released": " < ".join("~".join(t) for t in planted),
                "recomputed": " < ".join(c.get("recovered_order") or ["not run"]),
                "tolerance": "planted order",
                "status": "pass" if c["recovered"] else "fail",
                "note": "; ".join([numbers] * bool(numbers) + c["why"]),
            }
        )
    return out


def _exact(x: list[float], y: list[float], statistic) -> dict:
    test = exact_test(x, y, statistic)
    return {"value": test["statistic"], "p_one_sided": test["p_one_sided_greater"], "orderings": test["orderings"]}
