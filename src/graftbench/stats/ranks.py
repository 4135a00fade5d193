"""Rank statistics, one implementation each: average ranks, Spearman's rho, Kendall's tau, and the
exact permutation test of rho. Used by the results tables (stats.tables) and by the recomputation of
the released claims (stats.released).
"""

from __future__ import annotations

import itertools
import math

EPS = 1e-12  # an ordering's rho counts as "at least the observed" within this (float round-off)


def average_ranks(xs: list[float]) -> list[float]:
    """1-based ranks, ties sharing their average rank."""
    order = sorted(range(len(xs)), key=lambda i: xs[i])
    out = [0.0] * len(xs)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and xs[order[j + 1]] == xs[order[i]]:
            j += 1
        for k in range(i, j + 1):
            out[order[k]] = (i + j) / 2 + 1
        i = j + 1
    return out


def spearman(a: list[float], b: list[float]) -> float:
    ra, rb = average_ranks(a), average_ranks(b)
    ma, mb = sum(ra) / len(ra), sum(rb) / len(rb)
    cov = sum((x - ma) * (y - mb) for x, y in zip(ra, rb, strict=False))
    return cov / math.sqrt(sum((x - ma) ** 2 for x in ra) * sum((y - mb) ** 2 for y in rb))


def kendall(a: list[float], b: list[float]) -> float:
    n = len(a)
    s = sum(
        math.copysign(1, (a[i] - a[j]) * (b[i] - b[j])) if (a[i] - a[j]) * (b[i] - b[j]) else 0
        for i in range(n)
        for j in range(i + 1, n)
    )
    return s / (n * (n - 1) / 2)


def permutation_p(x: list[float], y: list[float]) -> dict:
    """Exact permutation p-values of Spearman's rho over all len(y)! orderings of y: one-sided
    (the share with rho >= observed) and two-sided (|rho| >= |observed|)."""
    test = exact_test(x, y, spearman)
    return {"rho": test.pop("statistic"), **test}


def exact_test(x: list[float], y: list[float], statistic) -> dict:
    """`statistic(x, y)` and its exact permutation p-values over all len(y)! orderings of y."""
    observed = statistic(x, y)
    values = [statistic(x, list(p)) for p in itertools.permutations(y)]
    return {
        "statistic": observed,
        "orderings": len(values),
        "p_one_sided_greater": sum(v >= observed - EPS for v in values) / len(values),
        "p_two_sided": sum(abs(v) >= abs(observed) - EPS for v in values) / len(values),
    }
