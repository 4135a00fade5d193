"""results/<profile>/last_run.js: the last `graftbench run` of a profile, for a page opened from disk.

Written after every run, beside the run record (`provenance.write_run_record`), as a script that
sets one variable (`window.GRAFTBENCH_LAST_RUN = {...};`): a page opened from `file://` may load a
sibling script with `<script src>`, but may not fetch a JSON file. It holds what the run record and
the manifests say, and nothing a stage computed:

  run      profile, start and end (UTC), wall seconds, the `--set` overrides, the stages in the DAG's order
  nodes    every node the run considered, in the DAG's order: its outcome (computed, cached,
           imported, skipped, failed), cache key, the nodes it reads, the digests of its declared
           outputs, the commit, `git describe`, dirty flag and freeze digest it was computed
           with, and what computing it cost when it was computed (wall and CPU seconds, peak memory,
           device, host, worker process)
  timeline where each node sat in this run: seconds from the run's start, its worker (a computed
           node), and whether it lies on the critical path

These are volatile facts (times, hosts, memory): no stage output may hold them, so a page built by
a stage shows them by loading this file at view time. The engine knows no study here either: nodes,
stages, outcomes and manifests only.
"""

from __future__ import annotations

import json
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING

from ..atomic import write_text_atomic

if TYPE_CHECKING:
    from .store import Manifest
    from .workspace import Workspace

NAME = "last_run.js"
VARIABLE = "GRAFTBENCH_LAST_RUN"
FORMAT = 1
REUSED_LANE = "reused"  # nodes that cost nothing in this run (cached, imported, skipped, failed)


def node_facts(
    label: str,
    stage: str,
    cell_id: str | None,
    outcome: str,
    manifest: Manifest | None,
    reads: list[str],
    declared: list[str],
    error: str | None = None,
) -> dict:
    """One node of the document: the run record's line with what its manifest recorded."""
    facts: dict = {
        "node": label,
        "stage": stage,
        "cell_id": cell_id,
        "outcome": outcome,
        "reads": reads,
        "key": None,
        "error": error,
    }
    if manifest is None:
        return facts
    ex = manifest.execution or {}
    ex = ex.get("released_execution") or ex  # a node taken from a release bundle: what its release recorded
    git = manifest.git or {}
    host = ex.get("host") or (manifest.execution or {}).get("host") or {}
    facts.update(
        key=manifest.key,
        outputs={name: manifest.outputs[name] for name in declared if name in manifest.outputs},
        commit=git.get("commit"),
        describe=git.get("describe"),
        dirty=git.get("dirty"),
        freeze_digest=manifest.freeze_digest,
        exploratory=manifest.exploratory,
        computed={
            "started": ex.get("started"),
            "ended": ex.get("ended"),
            "wall_s": ex.get("wall_s"),
            "cpu_s": ex.get("cpu_s"),
            "peak_rss_mb": ex.get("peak_rss_mb"),
            "peak_gpu_mb": ex.get("peak_gpu_mb"),
            "device": (ex.get("notes") or {}).get("device", "cpu"),
            "host": host.get("hostname"),
            "pid": ex.get("pid"),
        },
    )
    return facts


def lay_out(nodes: list[dict], started: float) -> dict:
    """Place each node on this run's timeline (in place: `start_s`, `end_s`, `lane`, `critical`);
    returns {"lanes": [...], "critical_path": [labels], "span_s": seconds}.

    A node computed in this run is a bar from its manifest's start, for its wall seconds, on its
    worker's lane (host and process id; manifests without a process id are packed onto as few
    lanes as their times allow). The manifest's start is kept to the second, so a bar starts no
    earlier than the one before it on its lane ended. Every other node sits, with no length, on
    the `reused` lane at the moment its inputs had settled, when the run decided it. The critical
    path runs back from the node that ended last, each step to the node it read that ended last."""
    by = {n["node"]: n for n in nodes}
    ran = [n for n in nodes if n["outcome"] == "computed" and n.get("computed")]
    for n in ran:
        c = n["computed"]
        n["start_s"] = max(0.0, _ts(c["started"]) - started) if c.get("started") else 0.0
        n["worker"] = f"{c['host']}:{c['pid']}" if c.get("pid") is not None else None
    lanes: dict[str, list[dict]] = {}
    for n in sorted(ran, key=lambda n: (n["start_s"], n["node"])):
        lane = n["worker"] or _free_lane(lanes, n["start_s"])
        previous = lanes.setdefault(lane, [])
        if previous:
            n["start_s"] = max(n["start_s"], previous[-1]["end_s"])
        n["end_s"] = n["start_s"] + float(n["computed"].get("wall_s") or 0.0)
        previous.append(n)
    names = {lane: f"worker {i + 1}" for i, lane in enumerate(sorted(lanes, key=lambda k: lanes[k][0]["start_s"]))}
    for lane, members in lanes.items():
        for n in members:
            n["lane"] = names[lane]
    for n in nodes:  # the DAG's order: what a node reads is placed before it
        if "end_s" not in n:
            settled = max((by[r]["end_s"] for r in n["reads"] if r in by and "end_s" in by[r]), default=0.0)
            n.update(start_s=settled, end_s=settled, lane=REUSED_LANE)
    for n in nodes:
        n["start_s"], n["end_s"], n["critical"] = round(n["start_s"], 3), round(n["end_s"], 3), False
    path = []
    node = max(reversed(nodes), key=lambda n: n["end_s"], default=None)
    while node is not None:
        node["critical"] = True
        path.append(node["node"])
        ups = [by[r] for r in node["reads"] if r in by]
        node = max(ups, key=lambda n: n["end_s"], default=None)
    used = sorted(names.values(), key=lambda s: int(s.split()[1]))
    if any(n["lane"] == REUSED_LANE for n in nodes):
        used.append(REUSED_LANE)
    return {
        "lanes": used,
        "critical_path": path[::-1],
        "span_s": max((n["end_s"] for n in nodes), default=0.0),
    }


def _free_lane(lanes: dict[str, list[dict]], start: float) -> str:
    """A lane whose last bar has ended by `start` (greedy packing), else a new one."""
    for lane, members in lanes.items():
        if lane.startswith("packed ") and members[-1]["end_s"] <= start + 1.0:  # starts are kept to the second
            return lane
    return f"packed {sum(lane.startswith('packed ') for lane in lanes) + 1}"


def document(record: dict, nodes: list[dict], stages: list[str], started: float) -> dict:
    """The whole file's data: the run record's summary, the nodes, their timeline."""
    timeline = lay_out(nodes, started)
    return {
        "format": FORMAT,
        "run": {
            "profile": record["profile"],
            "started": record["started"],
            "ended": record["ended"],
            "wall_s": record["wall_s"],
            "overrides": record.get("overrides") or {},
            "stages": stages,
        },
        "nodes": nodes,
        "timeline": timeline,
    }


def script(doc: dict) -> str:
    """The file's text: a comment line and one assignment (JSON is a JavaScript expression; non-ASCII
    characters are escaped, so no line separator can end the statement early)."""
    body = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    return (
        f"// graftbench: the last run of profile {doc['run']['profile']} (graftbench.engine.lastrun), "
        "rewritten after every run\n"
        f"window.{VARIABLE} = {body};\n"
    )


def write(ws: Workspace, record: dict, done: dict[str, Manifest], started: float) -> Path:
    """results/<profile>/last_run.js for the run `record` describes (its nodes, in the DAG's order)."""
    nodes_by = {n.label: n for ns in ws.nodes.values() for n in ns}
    listed = {item["node"] for item in record["nodes"]}
    nodes = []
    for item in record["nodes"]:
        node = nodes_by[item["node"]]
        nodes.append(
            node_facts(
                item["node"],
                item["stage"],
                item["cell_id"],
                item["outcome"],
                done.get(item["node"]) if item.get("key") else None,
                [u.label for u in ws.reads(node) if u.label in listed],
                list(node.stage.outputs),
                item.get("error"),
            )
        )
    doc = document(record, nodes, list(ws.pipeline.order()), started)
    path = ws.results_dir / NAME
    write_text_atomic(path, script(doc))
    return path


def read(path: Path) -> dict:
    """The document a last_run.js holds (for tests and tools)."""
    text = Path(path).read_text()
    start = text.index(f"window.{VARIABLE} = ") + len(f"window.{VARIABLE} = ")
    return json.loads(text[start : text.rindex(";")])


def _ts(iso: str) -> float:
    return datetime.fromisoformat(iso).timestamp()
