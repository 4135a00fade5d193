"""Which of the pre-registered cells a results log holds, and what it leaves out (the report's first
page says so when a profile runs a part of the study, e.g. the tour).

The registered cells are freeze.yaml's, expanded by the engine's own matrix code (every protocol,
each with the axis values it registers, and the values added after the freeze), so this module
holds no list of its own.
"""

from __future__ import annotations

from pathlib import Path

from ..engine import matrix as mx
from ..engine.freeze import Freeze


def registered_cells(freeze_data: dict) -> list[dict]:
    """Every cell freeze.yaml registers, in the engine's order."""
    freeze = Freeze(Path("freeze.yaml"), freeze_data)
    block = {freeze.registered_by: freeze.registered_values()}
    return [cell for cell, _ in mx.expand([block], freeze, "freeze.yaml", "registered", False)]


def coverage(rows: list[dict], freeze_data: dict, rest: str | None) -> dict:
    """{registered, run, protocols: [{protocol, registered, run, run_only: {axis: values}}], rest}.

    `run_only` names, for a protocol some of whose cells ran, the axes on which the run has fewer
    values than the freeze list registers for it (the values it has); a protocol none of whose
    cells ran has `run` 0. Rows outside the freeze list (exploratory) are not counted."""
    freeze = Freeze(Path("freeze.yaml"), freeze_data)
    axes, reg = freeze.axes, freeze.registered_by
    have = {tuple(str(r.get(a)) for a in axes) for r in rows}
    by_protocol: dict[str, dict] = {}
    for cell in registered_cells(freeze_data):
        entry = by_protocol.setdefault(cell[reg], {"registered": [], "run": []})
        entry["registered"].append(cell)
        if tuple(str(cell[a]) for a in axes) in have:
            entry["run"].append(cell)
    protocols = []
    for name, entry in by_protocol.items():
        only = {}
        if entry["run"]:
            for axis in axes:
                ran = sorted({c[axis] for c in entry["run"]}, key=str)
                if len(ran) < len({c[axis] for c in entry["registered"]}):
                    only[axis] = ran
        protocols.append(
            {"protocol": name, "registered": len(entry["registered"]), "run": len(entry["run"]), "run_only": only}
        )
    return {
        "registered": sum(p["registered"] for p in protocols),
        "run": sum(p["run"] for p in protocols),
        "protocols": protocols,
        "rest": rest,
    }


def note(cov: dict, esc) -> str:
    """A paragraph for the report's first page, or "" when every registered cell ran."""
    if cov["run"] == cov["registered"]:
        return ""
    parts = []
    for p in cov["protocols"]:
        if p["run"] == p["registered"]:
            continue
        if not p["run"]:
            parts.append(f"{esc(p['protocol'])} (all {p['registered']})")
            continue
        has = "; ".join(f"{esc(axis)} {', '.join(esc(str(v)) for v in vals)}" for axis, vals in p["run_only"].items())
        parts.append(
            f"{esc(p['protocol'])} ({p['registered'] - p['run']} of {p['registered']}: this run has only {has})"
        )
    text = (
        f"This run has {cov['run']} of the {cov['registered']} cells the freeze list registers. "
        f"Left out: {'; '.join(parts)}. Every table below is computed from the cells that ran, and a "
        "statistic that needs a left-out cell (a second seed, another protocol) is empty."
    )
    if cov["rest"]:
        text += f" To run the rest: \\texttt{{{esc(cov['rest'])}}}."
    return text
