"""Matrix stages: expanding a profile's cell blocks into cells, checked against the freeze list.

A block maps axes to a value or a list of values and stands for their cartesian product. In a
block that names the freeze list's registering axis (the study's `protocol`), the study axes it
leaves out default to what freeze.yaml pre-registers for that value, axis by axis in cell-id
order, so a value added after the freeze for some cells only (the robustness seed) appears only
there. Values a block names explicitly are checked against the freeze list; a cell outside it is
refused unless the run is ``--exploratory``.
"""

from __future__ import annotations

import itertools

from .errors import ConfigError, FreezeViolation
from .freeze import Freeze


def cell_id(cell: dict, axes: list[str]) -> str:
    """Stable, readable id: the study axes in their declared order, then the rest sorted."""
    keys = [a for a in axes if a in cell] + sorted(k for k in cell if k not in axes)
    return ",".join(f"{k}={cell[k]}" for k in keys)


def parse_only(spec: str | None) -> list[dict[str, set[str]]]:
    """``--only a=x,b=1|2`` -> [{"a": {"x"}, "b": {"1", "2"}}] (| for alternative values);
    ``;`` separates whole selectors, any of which may match (``a=x,b=1;a=y,b=2``: two cells)."""
    if not spec:
        return []
    selectors = []
    for selector in spec.split(";"):
        out: dict[str, set[str]] = {}
        for part in selector.split(","):
            if "=" not in part:
                raise ConfigError("--only", part, "expected axis=value", "e.g. --only axis=value,other=a|b")
            k, v = part.split("=", 1)
            out.setdefault(k.strip(), set()).update(x.strip() for x in v.split("|"))
        selectors.append(out)
    return selectors


def check_only(only: list[dict[str, set[str]]], cells: list[dict]) -> None:
    """Every axis and value of `--only` must name at least one cell: a typo would run nothing."""
    for axis, values in ((a, v) for selector in only for a, v in selector.items()):
        present = sorted({str(c[axis]) for c in cells if axis in c})
        if not present:
            axes = sorted({a for c in cells for a in c})
            raise ConfigError("--only", axis, "no matrix cell has this axis", f"axes are {axes}")
        unknown = sorted(values - set(present))
        if unknown:
            raise ConfigError(
                "--only", f"{axis}={unknown[0]}", "no matrix cell has this value", f"values of {axis}: {present}"
            )


def matches(cell: dict | None, only: list[dict[str, set[str]]]) -> bool:
    """A cell matches a selector when it agrees on every selected axis it has: `--only
    backbone=pi05` keeps the features[encoder,suite] cells (they serve every backbone) and drops
    smolvla's runs. With several selectors, matching any one is enough."""
    if not only or cell is None:
        return True
    return any(all(str(cell[k]) in vals for k, vals in selector.items() if k in cell) for selector in only)


def expand(
    blocks: list[dict], freeze: Freeze, profile_path, matrix_name: str, exploratory: bool
) -> list[tuple[dict, bool]]:
    """[(cell, is_exploratory)] in block order, duplicates removed."""
    cells: list[tuple[dict, bool]] = []
    seen: set[str] = set()
    refused: list[str] = []
    for b, block in enumerate(blocks):
        where = f"matrix.{matrix_name}[{b}]"
        explicit = {k: (v if isinstance(v, list) else [v]) for k, v in block.items()}
        for k, v in explicit.items():
            if not v:
                raise ConfigError(profile_path, f"{where}.{k}", "empty list of values")
        for combo in _product(explicit, freeze, where, profile_path):
            cid = cell_id(combo, freeze.axes)
            if cid in seen:
                continue
            seen.add(cid)
            why = freeze.violation(combo)
            if why and not exploratory:
                refused.append(f"{cid}: {why}")
            cells.append((combo, bool(why)))
    if refused:
        raise FreezeViolation(
            f"{len(refused)} cell(s) of {profile_path}: matrix.{matrix_name} are outside freeze.yaml; "
            f"first: {refused[0]}. Run with --exploratory to run them labelled as exploratory."
        )
    return cells


def _product(explicit: dict[str, list], freeze: Freeze, where: str, path) -> list[dict]:
    reg = freeze.registered_by
    if reg not in explicit:
        keys = list(explicit)
        return [dict(zip(keys, vals, strict=False)) for vals in itertools.product(*(explicit[k] for k in keys))]
    other = sorted(k for k in explicit if k not in freeze.axes)
    for value in explicit[reg]:
        if value not in freeze.data["protocols"]:
            raise ConfigError(
                path,
                f"{where}.{reg}",
                f"unknown {reg} '{value}'",
                f"pre-registered: {sorted(freeze.data['protocols'])}",
            )
    partial = [{reg: value} for value in explicit[reg]]
    for axis in freeze.data["axes"]:  # fill axis by axis: an addition may depend on earlier axes
        partial = [{**c, axis: v} for c in partial for v in (explicit.get(axis) or freeze.allowed(c, axis))]
    out = []
    for c in partial:
        for extra in itertools.product(*(explicit[k] for k in other)):
            out.append({**{a: c[a] for a in freeze.axes}, **dict(zip(other, extra, strict=False))})
    return out
