"""Matrix stages: expanding a profile's cell blocks into cells, checked against the freeze list.

A block maps axes to a value or a list of values and stands for their cartesian product. In a
block that names a ``protocol``, the study axes it leaves out (backbone, suite, encoder, seed)
default to what freeze.yaml pre-registers for that protocol -- e.g. the seed-44 robustness seed
only for the encoders it was added for. Values a block names explicitly are checked against the
freeze list; a cell outside it is refused unless the run is ``--exploratory``.
"""
from __future__ import annotations

import itertools

from .config import FREEZE_AXES, Freeze
from .errors import ConfigError, FreezeViolation


def cell_id(cell: dict) -> str:
    """Stable, readable id: study axes in a fixed order, then the rest sorted."""
    keys = [a for a in FREEZE_AXES if a in cell] + sorted(k for k in cell if k not in FREEZE_AXES)
    return ",".join(f"{k}={cell[k]}" for k in keys)


def parse_only(spec: str | None) -> dict[str, set[str]]:
    """``--only backbone=smolvla,seed=42`` -> {"backbone": {"smolvla"}, "seed": {"42"}} (| for alternatives)."""
    if not spec:
        return {}
    out: dict[str, set[str]] = {}
    for part in spec.split(","):
        if "=" not in part:
            raise ConfigError("--only", part, "expected key=value", "e.g. --only encoder=siglip_base,seed=42")
        k, v = part.split("=", 1)
        out.setdefault(k.strip(), set()).update(x.strip() for x in v.split("|"))
    return out


def matches(cell: dict | None, only: dict[str, set[str]]) -> bool:
    """A cell matches when it agrees on every selected axis it has: `--only backbone=pi05` keeps
    the features[encoder,suite] cells (they serve every backbone) and drops smolvla's runs."""
    if not only or cell is None:
        return True
    return all(str(cell[k]) in vals for k, vals in only.items() if k in cell)


def expand(blocks: list[dict], freeze: Freeze, profile_path, matrix_name: str,
           exploratory: bool) -> list[tuple[dict, bool]]:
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
        protocol_values = explicit.get("protocol")
        for combo in _product(explicit, freeze, protocol_values is not None, where, profile_path):
            cid = cell_id(combo)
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
            f"first: {refused[0]}. Run with --exploratory to run them labelled as exploratory.")
    return cells


def _product(explicit: dict[str, list], freeze: Freeze, defaults: bool, where: str, path) -> list[dict]:
    other = sorted(k for k in explicit if k not in FREEZE_AXES)
    if not defaults:
        keys = list(explicit)
        return [dict(zip(keys, vals)) for vals in itertools.product(*(explicit[k] for k in keys))]
    out = []
    for protocol in explicit["protocol"]:
        if protocol not in freeze.data["protocols"]:
            raise ConfigError(path, f"{where}.protocol", f"unknown protocol '{protocol}'",
                              f"pre-registered protocols: {sorted(freeze.data['protocols'])}")
        axis_values = {a: explicit.get(a) or freeze.allowed(protocol, a) for a in ("backbone", "suite", "encoder")}
        for backbone, suite, encoder in itertools.product(*axis_values.values()):
            seeds = explicit.get("seed") or freeze.allowed(protocol, "seed", encoder)
            for seed in seeds:
                for extra in itertools.product(*(explicit[k] for k in other)):
                    cell = {"backbone": backbone, "suite": suite, "encoder": encoder, "seed": seed,
                            "protocol": protocol, **dict(zip(other, extra))}
                    out.append(cell)
    return out
