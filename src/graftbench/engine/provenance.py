"""Provenance: what a run leaves besides the artifacts themselves.

joined rows   results/<profile>/<log>.jsonl: each cell's own row (a stage's `collect` file)
              joined with the facts of its manifests (key, commit, settings, environment, notes)
index         results/<profile>/artifacts.json: every node and its store folder
run record    <store>/runs/<profile>/<time>-<pid>.json: what one `graftbench run` did to each
              node (computed, cached, imported, failed, skipped), read by `graftbench trace`
history       the manifests of every node upstream, for a stage with `history: true`
"""

from __future__ import annotations

import json
import os
import time
from datetime import UTC, datetime
from typing import TYPE_CHECKING

from ..atomic import write_json_atomic, write_text_atomic
from . import lastrun
from .stamp import environment_digest
from .store import Manifest

if TYPE_CHECKING:
    from .nodes import Node, RunReport
    from .workspace import Workspace


def history(ws: Workspace, node: Node, done: dict[str, Manifest]) -> list[dict]:
    """Every node upstream of this one (transitively), with what its manifest recorded."""
    out, todo, seen = [], [node], set()
    while todo:
        n = todo.pop()
        for u in ws.reads(n):
            if u.label not in seen and u.label in done:
                seen.add(u.label)
                todo.append(u)
                m = done[u.label]
                out.append(
                    {
                        "node": u.label,
                        "stage": u.stage.name,
                        "cell_id": u.cell_id,
                        "exploratory": m.exploratory,
                        "execution": m.execution,
                    }
                )
    order = {name: i for i, name in enumerate(ws.pipeline.order())}
    return sorted(out, key=lambda h: (order[h["stage"]], h["node"]))


def _same_cell_chain(ws: Workspace, node: Node, done: dict[str, Manifest]) -> list[Manifest]:
    """The manifests of this node and of every upstream node with the same cell id."""
    chain, todo, seen = [], [node], set()
    while todo:
        n = todo.pop()
        if n.label in seen:
            continue
        seen.add(n.label)
        if n.label in done:
            chain.append(done[n.label])
        todo.extend(u for u in ws.reads(n) if u.cell_id == node.cell_id and u.cell_id)
    return chain


def joined_row(ws: Workspace, node: Node, row: dict, done: dict[str, Manifest]) -> dict:
    """A cell's own result row with the facts of its manifests (the published view)."""
    manifest = done[node.label]
    chain = _same_cell_chain(ws, node, done)
    settings: dict = {}
    for m in chain:
        settings.update(m.settings)
    git = manifest.git or {}
    return {
        **row,
        "cache_key": manifest.key,
        "commit": git.get("commit"),
        "describe": git.get("describe"),
        "dirty": git.get("dirty"),
        "freeze_digest": manifest.freeze_digest,
        "exploratory": manifest.exploratory,
        "profile": manifest.profile,
        "settings": settings,
        "environment": manifest.environment,
        "environment_digest": environment_digest(manifest.environment),
        "notes": {m.stage: m.execution.get("notes", {}) for m in chain},
    }


def collect(ws: Workspace, done: dict[str, Manifest], ran_stages: list[str]) -> None:
    """results/<profile>/<file>: one line per fresh cell of the stages collecting it -- the
    cell's own file joined with its manifests' facts (commit, key, settings, notes) -- rewritten
    atomically after every run so it always matches the store."""
    targets: dict[str, list[tuple[str, str]]] = {}
    for spec in ws.pipeline.stages.values():
        if spec.name not in ran_stages:
            continue  # a run that did not consider this stage leaves its view as it was
        for src, dest in spec.collected:
            targets.setdefault(dest, []).append((spec.name, src))
    for dest, sources in targets.items():
        lines = [line for stage, rel in sources for line in _joined_lines(ws, stage, rel, done)]
        target = ws.results_dir / dest
        if not lines and not target.exists():
            continue
        text = "".join(line + "\n" for line in lines)
        if not target.is_file() or target.read_text() != text:
            write_text_atomic(target, text)


def _joined_lines(ws: Workspace, stage: str, rel: str, done: dict[str, Manifest]) -> list[str]:
    """The lines of file `rel` of every fresh cell of `stage`, each object joined with its provenance."""
    lines = []
    for node in ws.nodes[stage]:
        manifest = done.get(node.label)
        path = ws.store.out_dir(manifest.key) / rel if manifest else None
        if path is None or not path.is_file():
            continue
        for line in path.read_text().splitlines():
            row = json.loads(line) if line.strip() else None
            if isinstance(row, dict):
                lines.append(json.dumps(joined_row(ws, node, row, done), sort_keys=True, default=str))
            elif line.strip():
                lines.append(line)  # not an object: nothing to join it with
    return lines


def write_index(ws: Workspace, index: dict[str, str]) -> None:
    """results/<profile>/artifacts.json: node -> store folder, merged with what was there."""
    if not index:
        return
    path = ws.results_dir / "artifacts.json"
    try:
        data = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        data = {}
    if any(data.get(k) != v for k, v in index.items()):
        write_json_atomic(path, {**data, **index})


def write_run_record(ws: Workspace, report: RunReport, done: dict[str, Manifest], started: float) -> None:
    """runs/<profile>/<time>-<pid>.json: what one `graftbench run` did to each node it
    considered (computed, cached, failed, skipped), for `graftbench trace`."""
    outcome = {
        **dict.fromkeys(report.reused, "cached"),
        **dict.fromkeys(report.imported, "imported"),
        **dict.fromkeys(report.ran, "computed"),
        **dict.fromkeys(report.skipped, "skipped"),
        **dict.fromkeys(report.failed, "failed"),
    }
    nodes = [
        {
            "node": n.label,
            "stage": n.stage.name,
            "cell_id": n.cell_id,
            "outcome": outcome[n.label],
            "key": done[n.label].key if n.label in done else None,
            "error": report.failed.get(n.label),
        }
        for ns in ws.nodes.values()
        for n in ns
        if n.label in outcome
    ]
    ended = time.time()
    record = {
        "format": 1,
        "profile": ws.profile.name,
        "started": iso(started),
        "ended": iso(ended),
        "wall_s": round(ended - started, 3),
        "overrides": dict(ws.overrides),
        "nodes": nodes,
    }
    name = f"{datetime.fromtimestamp(started, UTC):%Y%m%dT%H%M%S}-{os.getpid()}.json"
    write_json_atomic(ws.store.root / "runs" / ws.profile.name / name, record)
    lastrun.write(ws, record, done, started)  # results/<profile>/last_run.js: the same run, for a page opened from disk


def iso(t: float) -> str:
    return datetime.fromtimestamp(t, UTC).isoformat(timespec="seconds")
