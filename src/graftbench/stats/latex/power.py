"""The power section of the report (stats.power): the ranking tests' power per spread source, cell,
seed count and planted gap; the seeds a pair needs; the study's own adjacent pairs.
"""

from __future__ import annotations

from .format import cell_names, enc, fmt, tabular

POWER_SOURCES = {"rows": "these rows", "released": "study (printed)"}
POWER_TESTS = ("order", "top1", "every_seed")


def power_table(pw: dict) -> str:
    """The power of the ranking tests (stats.power): per spread source, backbone and suite and seed
    count, the share of simulated studies in which each test recovers the true order, per planted
    gap; then the seeds the pair test needs for the study's own gaps."""
    return _simulated_table(pw) + _seeds_needed_table(pw) + _study_pairs_table(pw)


def _simulated_rows(pw: dict) -> list[list[str]]:
    """One row per (spread source, cell, seed count); the source, cell and spread on its first row."""
    gaps = pw["design"]["gaps"]
    rows = []
    for source, cells in pw["simulated"].items():
        for key, cell in cells.items():
            for i, (n, by_gap) in enumerate(cell["power"].items()):
                rows.append(
                    [
                        POWER_SOURCES.get(source, source) if i == 0 else "",
                        " / ".join(cell_names(key)) if i == 0 else "",
                        f"{100 * cell['relative_std']:.1f}\\%" if i == 0 else "",
                        n,
                        *(f"{by_gap[g][t]:.2f}" for g in gaps for t in POWER_TESTS),
                    ]
                )
    return rows


def _simulated_table(pw: dict) -> str:
    """The simulated power of each test per planted gap (ord / top / all under each gap)."""
    design = pw["design"]
    gaps = design["gaps"]
    rows = _simulated_rows(pw)
    size = pw["simulated_size"]
    exact = pw["exact_size"]
    header = ["Spread", "Backbone / suite", "$s$", "seeds"] + [
        rf"\multicolumn{{3}}{{c}}{{{100 * float(g):g}\%}}" for g in gaps
    ]
    sub = " & ".join(["", "", "", ""] + ["ord", "top", "all"] * len(gaps))
    table = tabular(
        "lllr" + "rrr" * len(gaps),
        header,
        rows,
        f"Power of the ranking tests (simulated, {design['trials']:,} studies per entry, no training): "
        f"{design['encoders']} encoders whose true MSE rise by the planted relative gap from one to the next, "
        "each seed's MSE scattered by the pooled relative seed-to-seed std $s$ of these rows or of the "
        "study's printed table. ord: all seed means in the true order (Spearman and Kendall $+1$, the only "
        f"outcome with exact one-sided permutation $p \\le {design['alpha']:g}$); top: the lowest seed mean "
        "is the true best; all: the better of an adjacent pair lower on every seed (directional "
        f"consistency). Check: with no gap the simulated rate of $p \\le {design['alpha']:g}$ is "
        f"{size['spearman_p']:.4f} (Spearman) and {size['kendall_p']:.4f} (Kendall); the exact permutation "
        f"test's size is {exact['spearman_p']:.4f}.",
        "tab:gen_power",
    )
    # the second header line (ord / top / all under each gap)
    table = table.replace("\\midrule\n", f"\\\\[-1ex] {sub} \\\\\n\\midrule\n", 1) if rows else table
    return table.replace("\\centering\\small", "\\centering\\footnotesize\\setlength{\\tabcolsep}{3pt}", 1)


def _seeds_needed_table(pw: dict) -> str:
    """Per spread source and cell: the seeds per encoder a pair needs at each gap and power."""
    design = pw["design"]
    study = design["study_gaps"]
    all_gaps = study + [g for g in design["gaps"] if g not in study]
    rows = [
        [
            POWER_SOURCES.get(source, source),
            " / ".join(cell_names(key)),
            f"{100 * cell['relative_std']:.1f}\\%",
            *(" / ".join(f"{cell['seeds_for_pair'][g][str(p)]:,}" for p in design["powers"]) for g in all_gaps),
        ]
        for source, cells in pw["simulated"].items()
        for key, cell in cells.items()
    ]
    return tabular(
        "lll" + "r" * len(all_gaps),
        ["Spread", "Backbone / suite", "$s$"] + [f"{100 * float(g):g}\\%" for g in all_gaps],
        rows,
        "Seeds per encoder for the seed means of two encoders a relative gap apart to come out in the "
        f"true order with probability {' / '.join(f'{p:g}' for p in design['powers'])} (normal "
        "approximation, which the simulation matches at 2--10 seeds); "
        + ", ".join(f"{100 * float(g):g}\\%" for g in study)
        + " are the study's smallest gap, its near-tie band and its largest.",
        "tab:gen_power_seeds",
    )


def _study_pairs_table(pw: dict) -> str:
    """The study's own adjacent pairs: gap, spread, seeds, power, and the seeds for each power."""
    powers = pw["design"]["powers"]
    rows = [
        [
            " / ".join(cell_names(key)),
            f"{enc(p['a'])} $<$ {enc(p['b'])}",
            f"{100 * p['relative_gap']:.1f}\\%",
            f"{100 * p['relative_std']:.1f}\\%",
            str(p["seeds"]),
            fmt(p["power"], 2),
            " / ".join(f"{p['seeds_for'][str(q)]:,}" if p["seeds_for"][str(q)] else "--" for q in powers),
        ]
        for key, pairs in pw.get("study_pairs", {}).items()
        for p in pairs
    ]
    return tabular(
        "llrrrrr",
        [
            "Backbone / suite",
            "Printed order, adjacent pair",
            "gap",
            "$s$",
            "seeds",
            "power",
            "seeds for " + " / ".join(f"{q:g}" for q in powers),
        ],
        rows,
        "The study's own adjacent pairs (its printed seed means, paper/released.yaml): the relative gap, the "
        "two encoders' own printed relative seed spread $s$, the chance that their seed means come out in "
        "this order at the study's seeds if the printed gap were the true one, and the seeds per encoder "
        "that would make it "
        f"{' / '.join(f'{q:g}' for q in powers)}.",
        "tab:gen_power_study",
    )
