"""`graftbench diff A B`: what differs between two stores, two profiles or two results logs.

Stores: per node (by the profile's refs), which key components differ -- params old -> new,
code modules, declared files, upstream data digests, freeze digest -- and which library versions
the two executions ran under. Profiles: per node, the resolved params that differ, and the
cells only one of them has. Results logs: per cell, the delta of every numeric field (the CLI
adds the released tolerance). DVC's `params diff` / `metrics diff` are the model.
"""

from __future__ import annotations

import json
from pathlib import Path

from . import results_log
from .errors import ConfigError, StoreError
from .plan import split_settings
from .store import Manifest


def manifests_of(store_root: Path, profile: str) -> dict[str, Manifest]:
    """{node label: manifest} of every node the profile has published in a store."""
    refs = Path(store_root) / "refs" / profile
    if not refs.is_dir():
        raise ConfigError(
            str(store_root),
            "",
            f"no artifacts of profile '{profile}' in this store",
            "give a store that ran this profile (--profile P)",
        )
    out = {}
    for ref in sorted(refs.glob("*/*.json")):
        key = json.loads(ref.read_text())["key"]
        path = Path(store_root) / "objects" / key / "manifest.json"
        if not path.is_file():
            continue
        try:
            manifest = Manifest.from_json(path.read_text(), path)
        except StoreError:
            continue
        out[manifest.stage + (f"[{manifest.cell_id}]" if manifest.cell_id else "")] = manifest
    return out


def diff_values(a, b, prefix: str = "") -> list[tuple[str, object, object]]:
    """[(dotted key, old, new)] for every leaf that differs between two JSON-like values."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            out += diff_values(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else str(k))
        return out
    return [] if a == b else [(prefix, a, b)]


def diff_components(a: dict, b: dict) -> list[dict]:
    """What makes two nodes' keys differ, one entry per changed item."""
    out = []
    for kind in ("params", "files", "code", "inputs"):
        for name, old, new in diff_values(a.get(kind) or {}, b.get(kind) or {}):
            out.append({"kind": kind, "name": name, "old": old, "new": new})
    for kind in ("freeze", "exploratory", "from_release", "cell"):
        if a.get(kind) != b.get(kind):
            out.append({"kind": kind, "name": kind, "old": a.get(kind), "new": b.get(kind)})
    return out


def diff_stores(store_a: Path, store_b: Path, profile: str) -> list[dict]:
    a, b = manifests_of(store_a, profile), manifests_of(store_b, profile)
    rows = []
    for label in sorted(set(a) | set(b)):
        if label not in a or label not in b:
            rows.append({"node": label, "only_in": "A" if label in a else "B", "changes": []})
            continue
        ma, mb = a[label], b[label]
        changes = [] if ma.key == mb.key else diff_components(ma.components, mb.components)
        changes += [
            {"kind": "library", "name": name, "old": old, "new": new}
            for name, old, new in diff_values(ma.environment, mb.environment)
        ]
        if ma.outputs != mb.outputs and ma.key == mb.key:
            changes.append(
                {
                    "kind": "outputs",
                    "name": "same key, different output bytes",
                    "old": sorted(ma.outputs),
                    "new": sorted(mb.outputs),
                }
            )
        rows.append({"node": label, "same_key": ma.key == mb.key, "changes": changes})
    return rows


def diff_paths(a: str, b: str, workspace_of, store_profile: str) -> tuple[str, list[dict]]:
    """(kind, rows) of `graftbench diff A B`: two results logs (a .jsonl), two stores (a folder
    with objects/) or two profiles; `workspace_of(profile)` loads a workspace (None: the given
    profile), `store_profile` is the profile whose refs two stores are compared by."""
    pa, pb = Path(a), Path(b)
    if pa.suffix == ".jsonl" or pb.suffix == ".jsonl":
        return "results", diff_results(read_rows(pa), read_rows(pb), workspace_of(None).freeze.axes)
    if (pa / "objects").is_dir() or (pb / "objects").is_dir():
        return "stores", diff_stores(pa, pb, store_profile)
    return "profiles", diff_plans(workspace_of(a), workspace_of(b))


def diff_plans(ws_a, ws_b) -> list[dict]:
    """Two profiles (or one profile with and without --set): per node, the params that differ."""
    rows = []
    labels_a = {n.label: n for ns in ws_a.nodes.values() for n in ns}
    labels_b = {n.label: n for ns in ws_b.nodes.values() for n in ns}
    for label in [*labels_a, *[k for k in labels_b if k not in labels_a]]:
        if label not in labels_a or label not in labels_b:
            rows.append({"node": label, "only_in": "A" if label in labels_a else "B", "changes": []})
            continue
        pa, _ = split_settings(ws_a.pipeline.settings, ws_a.resolved_params(labels_a[label]))
        pb, _ = split_settings(ws_b.pipeline.settings, ws_b.resolved_params(labels_b[label]))
        changes = [{"kind": "params", "name": n, "old": o, "new": v} for n, o, v in diff_values(pa, pb)]
        rows.append({"node": label, "changes": changes})
    return rows


def read_rows(path: Path) -> list[dict]:
    """A results log given on the command line (one ConfigError line if it is missing or damaged)."""
    return results_log.read_rows(path, "give a complete runs.jsonl written by `graftbench run`")


def diff_results(rows_a: list[dict], rows_b: list[dict], axes: list[str]) -> list[dict]:
    """Per cell (its values on `axes`), every numeric field whose value differs: a, b, b - a."""

    def cid(row):
        return ",".join(f"{a}={row[a]}" for a in axes if a in row)

    a, b = {cid(r): r for r in rows_a}, {cid(r): r for r in rows_b}
    out = []
    for cell in sorted(set(a) | set(b)):
        if cell not in a or cell not in b:
            out.append({"cell": cell, "only_in": "A" if cell in a else "B", "metrics": {}})
            continue
        metrics = {
            k: {"a": a[cell][k], "b": b[cell][k], "delta": b[cell][k] - a[cell][k]}
            for k in sorted(set(a[cell]) & set(b[cell]))
            if _number(a[cell][k]) and _number(b[cell][k]) and a[cell][k] != b[cell][k]
        }
        out.append({"cell": cell, "metrics": metrics})
    return out


def _number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def format_lines(rows: list[dict]) -> tuple[list[str], int]:
    """`graftbench diff` as text: one line per changed component or metric; and how many of the
    rows differ at all."""
    lines, changed = [], 0
    for row in rows:
        name = row.get("node") or row.get("cell")
        if row.get("only_in"):
            lines.append(f"{name}: only in {row['only_in']}")
            changed += 1
            continue
        items = row.get("changes") or []
        for c in items:
            lines.append(f"{name}: {c['kind']} {c['name']}: {c['old']!r} -> {c['new']!r}")
        for metric, m in (row.get("metrics") or {}).items():
            tol = (
                f"  (released tolerance {m['tolerance']:.4f}: {'within' if abs(m['delta']) <= m['tolerance'] else 'OUTSIDE'})"
                if m.get("tolerance") is not None
                else ""
            )
            lines.append(f"{name}: {metric} {m['a']:.6g} -> {m['b']:.6g} (delta {m['delta']:+.3g}){tol}")
        changed += bool(items or row.get("metrics"))
    return lines, changed
