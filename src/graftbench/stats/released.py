"""Verification of the released numbers (paper/released.yaml): every derived claim recomputed.

Each value is kept as the string the paper prints, so its precision is known: "0.0706" stands for
[0.07055, 0.07065]. A numeric claim is recomputed at every corner of its inputs' rounding box,
which gives the interval the printed inputs allow; it passes when that interval meets the
printed claim's own rounding interval (or the claim's comparison: `at_most`, `within_factor_2`).
Integers and names are exact. Nothing here is tuned to the printed results: a claim the inputs
cannot produce fails, and that is a finding about the paper.
"""

from __future__ import annotations

import ast
import dataclasses
import itertools
import math
import operator
from collections.abc import Callable
from decimal import Decimal
from pathlib import Path
from typing import Any

import yaml

from .ranks import average_ranks, kendall, permutation_p, spearman

MAX_CORNERS = 1 << 10


@dataclasses.dataclass(frozen=True)
class Printed:
    text: str

    @property
    def value(self) -> float:
        return float(self.text)

    @property
    def half_ulp(self) -> float:
        """Half a unit of the last printed digit; 0 for integers (counts are exact)."""
        t = self.text.lstrip("+-")
        if "." not in t:
            return 0.0
        return 0.5 * 10 ** Decimal(t).as_tuple().exponent

    @property
    def decimals(self) -> int:
        t = self.text.lstrip("+-")
        return len(t.split(".")[1]) if "." in t else 0


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


# ---- the recomputations --------------------------------------------------------------------
def perm_p_greater(a: list[float], b: list[float]) -> float:
    """Exact one-sided permutation p: the share of all n! orderings of b with rho >= observed."""
    return permutation_p(a, b)["p_one_sided_greater"]


def binom_two_sided(k: int, n: int) -> float:
    tail = sum(math.comb(n, i) for i in range(k, n + 1)) / 2**n
    return min(1.0, 2 * tail)


def _half(xs):
    h = len(xs) // 2
    return xs[:h], xs[h:]


def _pairs(xs):
    return list(zip(xs[::2], xs[1::2], strict=False))


FUNCS: dict[str, Callable[..., Any]] = {
    "same": lambda a: a,
    "sub": lambda a, b: a - b,
    "rel_pct": lambda a, b: (a - b) / b * 100,
    "rel_gain": lambda base, new: (base - new) / base * 100,
    "gap_pct_vs_better": lambda a, b: abs(a - b) / min(a, b) * 100,
    "gap_pct_vs": lambda a, ref: abs(a - ref) / ref * 100,
    "ratio": lambda a, b: a / b,
    "sum": lambda *xs: sum(xs),
    "product": lambda a, b: a * b,
    "product_hours": lambda a, minutes: a * minutes / 60,
    "round4": lambda a: f"{a:.4f}",
    "less": lambda a, b: "true" if a < b else "false",
    "all_less": lambda *xs: "true" if all(p < q for p, q in _pairs(xs)) else "false",
    "min_rel_gain": lambda *xs: min((p1 - p2) / p1 * 100 for p1, p2 in _pairs(xs)),
    "max_rel_gain": lambda *xs: max((p1 - p2) / p1 * 100 for p1, p2 in _pairs(xs)),
    "count_equal": lambda target, *xs: sum(1 for x in xs if x == target),
    "swapped": lambda d1, f1, d2, f2: "true" if (d1 < f1) != (d2 < f2) else "false",
    "seed44_consistent": lambda s_mean, d_mean, s44, d44: "true"
    if 3 * (s_mean - d_mean) - (s44 - d44) > 0
    else "false",
    "diff_of_diffs": lambda a, b, c, d: (a - b) - (c - d),
    "projector_params_m": lambda c, w: (2 * c + c * w + w) / 1e6,
    "attnpool_params_m": lambda c, w: (64 * w + c * w + w + 2 * c + c * w + w) / 1e6,
    "binom_two_sided": lambda k, n: binom_two_sided(int(k), int(n)),
    "spearman": lambda *xs: spearman(*_half(xs)),
    "kendall": lambda *xs: kendall(*_half(xs)),
    "perm_p_greater": lambda *xs: perm_p_greater(*_half(xs)),
    # confound: rho(confound value, grafting rank) with rank 1 = lowest MSE
    "spearman_rank": lambda *xs: spearman(list(_half(xs)[0]), average_ranks(list(_half(xs)[1]))),
}


def _name(arg: str) -> str:
    """main.<backbone>.<suite>.<encoder>.mean -> encoder; meta.<encoder>.<column> -> encoder."""
    parts = arg.split(".")
    return parts[3] if parts[0] == "main" else parts[1]


def _names_order(claim: dict, inputs: list[float]) -> str:
    names = claim.get("names") or [_name(a) for a in claim["args"]]
    return " < ".join(n for _, n in sorted(zip(inputs, names, strict=False)))


def _arg_pick(claim: dict, inputs: list[float], best) -> str:
    return [_name(a) for a in claim["args"]][inputs.index(best(inputs))]


@dataclasses.dataclass
class Row:
    id: str
    where: str
    released: str
    recomputed: str
    tolerance: str
    status: str
    note: str = ""

    def as_dict(self) -> dict:
        return {
            "id": self.id,
            "where": self.where,
            "released": self.released,
            "recomputed": self.recomputed,
            "tolerance": self.tolerance,
            "status": self.status,
            **({"note": self.note} if self.note else {}),
        }


def load(path: Path) -> dict:
    doc = yaml.safe_load(Path(path).read_text())
    values = {}
    for group in doc["values"].values():
        for vid, text in group.items():
            if vid in values:
                raise ValueError(f"{path}: value {vid} is listed twice")
            values[vid] = str(text)
    return {"values": values, "claims": doc["claims"]}


_BINARY = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.FloorDiv: operator.floordiv,
    ast.Mod: operator.mod,
    ast.Pow: operator.pow,
}
_UNARY = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_CALLS = {
    "math.factorial": math.factorial,
    "math.comb": math.comb,
    "math.sqrt": math.sqrt,
    "math.log": math.log,
    "math.exp": math.exp,
    "abs": abs,
    "min": min,
    "max": max,
    "round": round,
}


def arithmetic(expr: str) -> float:
    """The value of a claim's arithmetic expression: numbers, + - * / // % **, parentheses and a
    few pure functions (`math.factorial(4)`). Anything else -- names, attributes, subscripts,
    lambdas -- is refused: claims are data, never code (no `eval`)."""

    def ev(node):
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, int | float) and not isinstance(node.value, bool):
            return node.value
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            left, right = ev(node.left), ev(node.right)
            if isinstance(node.op, ast.Pow) and abs(right) > 64:
                raise ValueError("exponent too large")
            return _BINARY[type(node.op)](left, right)
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
            return _UNARY[type(node.op)](ev(node.operand))
        if isinstance(node, ast.Call) and not node.keywords:
            name = ast.unparse(node.func)
            if name in _CALLS:
                return _CALLS[name](*[ev(a) for a in node.args])
        raise ValueError(f"not allowed in a claim expression: {ast.unparse(node)!r}")

    return ev(ast.parse(str(expr), mode="eval"))


def _exact(claim: dict, released: str, got: str) -> Row:
    """A claim whose recomputed value is a name or an order: it matches or it does not."""
    return Row(
        claim["id"],
        claim["where"],
        released,
        got,
        "exact",
        "pass" if got == released else "fail",
        claim.get("note", ""),
    )


def evaluate_claim(claim: dict, values: dict[str, str]) -> Row:
    fn = claim["fn"]
    released = str(claim["released"])
    try:
        printed = [Printed(values[a]) for a in claim["args"]]
    except KeyError as exc:
        return Row(claim["id"], claim["where"], released, "-", "-", "fail", f"unknown input {exc}")
    if fn == "expr":
        got = arithmetic(claim["expr"])
        return _compare(claim, released, float(got), float(got), float(got))
    if fn in ("argmin", "argmax"):
        xs = [p.value for p in printed]
        got = _arg_pick(claim, xs, min if fn == "argmin" else max)
        return _exact(claim, released, got)
    if fn == "order":
        got = _names_order(claim, [p.value for p in printed])
        return _exact(claim, released, got)
    central = FUNCS[fn](*[p.value for p in printed])
    if isinstance(central, str):
        return _exact(claim, released, central)
    inexact = [i for i, p in enumerate(printed) if p.half_ulp > 0]
    lo = hi = central
    if len(inexact) and 2 ** len(inexact) <= MAX_CORNERS:
        for signs in itertools.product((-1, 1), repeat=len(inexact)):
            xs = [p.value for p in printed]
            for s, i in zip(signs, inexact, strict=False):
                xs[i] += s * printed[i].half_ulp
            v = FUNCS[fn](*xs)
            lo, hi = min(lo, v), max(hi, v)
    return _compare(claim, released, central, lo, hi)


def _compare(claim: dict, released: str, central: float, lo: float, hi: float) -> Row:
    note = claim.get("note", "")
    if not _is_number(released):
        return Row(claim["id"], claim["where"], released, f"{central:g}", "-", "fail", "released value is not a number")
    r = Printed(released)
    half = r.half_ulp if r.half_ulp or not claim.get("approx") else 0.5  # "9%" is rounded, "40 runs" is a count
    compare = claim.get("compare", "round")
    if compare == "at_most":
        ok = lo <= r.value + half + 1e-12
        tol = f"<= {r.value + half:g}"
    elif compare == "within_factor_2":
        ok = r.value / 2 <= central <= r.value * 2
        tol = "factor 2"
    else:
        ok = lo - 1e-12 <= r.value + half and hi + 1e-12 >= r.value - half
        spread = max(hi - central, central - lo)
        tol = f"+-{half + spread:.2g}"
    shown = f"{central:+.{r.decimals + 2}f}" if claim.get("signed") else f"{central:.{r.decimals + 2}f}"
    return Row(claim["id"], claim["where"], released, shown, tol, "pass" if ok else "fail", note)


def verify(path: Path, values: dict[str, str] | None = None) -> list[Row]:
    doc = load(path)
    vals = values if values is not None else doc["values"]
    return [evaluate_claim(c, vals) for c in doc["claims"]]


def dependents(path: Path, value_id: str) -> set[str]:
    return {c["id"] for c in load(path)["claims"] if value_id in c["args"]}
