"""The calibration section of the report (stats.calibration): the recovered order per backbone and
suite, the planted pairs with their evidence, and top-1 transfer per suite.
"""

from __future__ import annotations

from .format import backbone_name, cell_names, enc, esc, fmt, tabular


def _pair_power(p: dict) -> str:
    if p["kind"] != "apart":
        return "--"
    if p.get("power") is not None:
        return f"{p['power']:.2f} ({p['seeds_for_80']:,})"
    return str(p.get("seeds_needed") or "--")


def calibration_section(cal: dict) -> str:
    """The calibration check (stats.calibration): per backbone and suite, recovered or not with the
    order statistics, then every planted pair with its evidence, then top-1 transfer per suite."""
    names = {e: enc(e) for cell in cal["planted"].values() for tier in cell for e in tier}
    return (
        _order_table(cal, names) + _pairs_table(cal, names) + _transfer_table(cal, names) + "\n" + _verdict(cal) + "\n"
    )


def _planted(tiers: list[list[str]], names: dict[str, str]) -> str:
    return " $<$ ".join(" $\\approx$ ".join(names[e] for e in tier) for tier in tiers)


def _order_row(key: str, c: dict, names: dict[str, str]) -> list[str]:
    backbone, suite = cell_names(key)
    if not c.get("pairs"):
        return [backbone, suite, "--", "--", "--", "--", r"\textbf{not recovered}"]
    per_seed = c.get("per_seed", {})
    return [
        backbone,
        suite,
        " $<$ ".join(names[e] for e in c["recovered_order"]),
        f"{c['spearman']['value']:+.2f} ({c['spearman']['p_one_sided']:.3f})",
        f"{c['kendall']['value']:+.2f} ({c['kendall']['p_one_sided']:.3f})",
        f"{sum(s['agrees'] for s in per_seed.values())}/{len(per_seed)}" if per_seed else "--",
        "recovered" if c["recovered"] else r"\textbf{not recovered}",
    ]


def _order_table(cal: dict, names: dict[str, str]) -> str:
    """Per backbone and suite: the recovered order, rho and tau with their exact p, the seeds in order."""
    return tabular(
        "llp{5.2cm}rrrl",
        [
            "Backbone",
            "Suite",
            "Recovered order (seed means)",
            r"$\rho$ ($p$)",
            r"$\tau$ ($p$)",
            "seeds in order",
            "Verdict",
        ],
        [_order_row(key, c, names) for key, c in cal["cells"].items()],
        "Calibration: the seed-mean val\\_mse order against the planted one; Spearman and Kendall with "
        "the exact one-sided permutation $p$ over all orderings (an order that agrees with every planted tier "
        "reaches "
        + ", ".join(sorted({f"$p = {c['p_floor']:.3f}$" for c in cal["cells"].values() if "p_floor" in c}))
        + ": tied members of a tier leave several such orders). Planted: "
        + "; ".join(f"{s}: {_planted(t, names)}" for s, t in cal["planted"].items())
        + ". Seeds in order: the seeds whose own scores put every planted tier before the next.",
        "tab:gen_calibration",
    )


def _pairs_table(cal: dict, names: dict[str, str]) -> str:
    """Every planted pair of every cell, with its gap, seeds, bootstrap interval and power."""
    rows = []
    for key, c in cal["cells"].items():
        backbone, suite = cell_names(key)
        for p in c.get("pairs", []):
            rel = "$\\approx$" if p["kind"] == "close" else "$<$"
            interval = p.get("interval")
            rows.append(
                [
                    backbone,
                    suite,
                    f"{names[p['a']]} {rel} {names[p['b']]}",
                    fmt(p["gap"], signed=True),
                    f"{p['a_lower_seeds']}/{p['seeds']}" if p["kind"] == "apart" else "--",
                    f"[{interval[0]:+.4f}, {interval[1]:+.4f}]" if interval else "--",
                    _pair_power(p),
                    "holds" if p["holds"] else r"\textbf{fails}",
                ]
            )
    return tabular(
        "lllrrrrl",
        ["Backbone", "Suite", "Planted pair", "gap", "seeds", "95\\% CI of $a-b$", "power (seeds for 0.8)", ""],
        rows,
        "Calibration pairs: gap is the seed-mean val\\_mse of the right minus the left encoder. An apart pair "
        "($<$) holds when the left one is lower on every seed and the paired-bootstrap interval of the "
        "difference (validation episodes resampled) lies below zero; power: the chance that two encoders "
        "this far apart, with this pair's relative seed spread, come out in this order at the seeds run, "
        f"and the seeds per encoder that would make it 0.8 (stats.power). A close pair ($\\approx$) holds within {cal['close_fraction']:g} of the "
        "cell's span of seed means.",
        "tab:gen_calibration_pairs",
    )


def _transfer_table(cal: dict, names: dict[str, str]) -> str:
    """Per suite: the top-1 encoder of each backbone, whether it transfers, and the two rhos."""
    rows = [
        [
            suite,
            ", ".join(f"{backbone_name(b)}: {names[e]}" for b, e in sorted(t["top1"].items())),
            "yes" if t["transfers"] else "no",
            fmt(t["rank_correlation"]["rho"], 2, signed=True) if t.get("rank_correlation") else "--",
            fmt(t["planted_rho"], 2, signed=True) if t.get("planted_rho") is not None else "tied tier",
        ]
        for suite, t in cal["transfer"].items()
    ]
    return tabular(
        "llllr",
        ["Suite", "Top-1", "Transfers", r"cross-backbone $\rho$", r"planted $\rho$"],
        rows,
        "Calibration: the top-1 encoder per backbone, whether it is the same on both, and the Spearman "
        "correlation of the two backbones' seed means.",
        "tab:gen_calibration_transfer",
    )


def _verdict(cal: dict) -> str:
    """One sentence: how many cells recover the planted order, and why each other one does not."""
    why = [
        f"{cell_names(k)[0]} / {cell_names(k)[1]}: "
        + esc("; ".join(c["why"])).replace("<", "$<$").replace(">", "$>$").replace("|", "$|$")
        for k, c in cal["cells"].items()
        if c["why"]
    ]
    return f"The planted order is recovered on {cal['recovered']} of {cal['checked']} backbone--suite cells." + (
        "" if not why else " Where it is not, and why: " + " ".join(f"{w}." for w in why)
    )
