"""Scheduling `graftbench run`: which nodes to consider, and the ready loop across stages.

A node is decided as soon as every node it reads has settled (reused, ran, failed, skipped or not
selected): `assess` says whether it is fresh; a stale one is handed to the executor, the one with
the longest expected path to the end of the run first (its estimate plus the longest chain
below it), so no worker idles at the end waiting for one long cell. The order of execution never
enters a key or an output; the report and the run record list nodes in the DAG's order.
"""

from __future__ import annotations

import graphlib
import heapq
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from . import matrix as mx
from .bundle import Bundle
from .config import ConfigError
from .errors import StageFailed
from .execute import execute, publish_refs, run_node_job
from .executors import make_executor
from .nodes import Node, RunOptions, RunReport, load_object
from .plan import CORRUPT, FRESH, PlanEntry, Planner
from .progress import Progress
from .provenance import collect, write_index, write_run_record
from .store import Manifest

if TYPE_CHECKING:
    from .workspace import Workspace


def run(
    ws: Workspace,
    stages: list[str] | None = None,
    force: bool = False,
    only: str | None = None,
    dry_run: bool = False,
    executor: str = "local",
    workers: int | None = None,
    out=None,
    heads: Path | None = None,
) -> RunReport:
    """Run what is stale up to `stages` (all, if none), reusing what is fresh; see the module doc."""
    out = out or sys.stderr
    started = time.time()
    for name in stages or []:
        if name not in ws.pipeline.stages:
            raise ConfigError(
                ws.pipeline.path, f"stages.{name}", "no such stage", f"stages are {list(ws.pipeline.stages)}"
            )
    preflight(ws, RunOptions(executor=executor, dry_run=dry_run))
    ws.store.clean_tmp()
    only_sel = mx.parse_only(only)
    mx.check_only(only_sel, [n.axes for ns in ws.nodes.values() for n in ns if n.axes])
    report = RunReport()
    names = _implemented(ws, ws.pipeline.upstream_closure(stages) if stages else ws.pipeline.order(), report, out)
    forced = set(stages or names) if force else set()
    scheduler = Scheduler(ws, names, only_sel, forced, dry_run, report, out)
    scheduler.loop(executor, workers, Bundle.load(heads) if heads else None)
    collect(ws, scheduler.done, names)
    write_index(ws, scheduler.index)
    if not dry_run:
        write_run_record(ws, report, scheduler.done, started)
    return report


def preflight(ws: Workspace, options: RunOptions) -> None:
    """pipeline.yaml's `preflight` checks (the input lock, the machine), before any work: `run`,
    `run --dry-run` and `status` refuse what one of them refuses, in the same line."""
    for check in ws.pipeline.preflight:
        load_object(check, ws.root, f"preflight[{check}]")(ws, options)


def _implemented(ws: Workspace, names: list[str], report: RunReport, out) -> list[str]:
    """The stages to consider, up to the first one declared `planned` (not implemented yet)."""
    for i, name in enumerate(names):
        if ws.pipeline.stages[name].planned:
            print(
                f"-- {name}: declared in pipeline.yaml but not implemented yet (planned); the DAG stops here", file=out
            )
            report.planned.append(name)
            return names[:i]
    return names


def critical_path(ws: Workspace, order: list[Node], estimates: dict[str, float]) -> dict[str, float]:
    """Each node's expected seconds from its start to the end of the run along its longest
    downstream path: among ready nodes, the scheduler starts the one with the longest first."""
    below: dict[str, list[str]] = {}
    for node in order:
        for u in ws.reads(node):
            below.setdefault(u.label, []).append(node.label)
    out: dict[str, float] = {}
    for node in reversed(order):
        tail = max((out[d] for d in below.get(node.label, [])), default=0.0)
        out[node.label] = estimates.get(node.label, 0.0) + tail
    return out


class Scheduler:
    """One run's ready loop: decide each node once its upstream has settled, run the stale ones."""

    def __init__(self, ws: Workspace, names, only_sel, forced: set[str], dry_run: bool, report: RunReport, out):
        self.ws, self.only_sel, self.forced, self.dry_run = ws, only_sel, forced, dry_run
        self.report, self.out = report, out
        self.order = [node for name in names for node in ws.nodes[name]]
        self.by_label = {n.label: n for n in self.order}
        self.position = {n.label: i for i, n in enumerate(self.order)}  # the DAG's order
        self.done: dict[str, Manifest] = {}
        self.index: dict[str, str] = {}  # node label -> store folder (results/<profile>/artifacts.json)
        self.planner = Planner(ws)
        self.estimates = {} if dry_run else self.planner.estimates(names, only_sel, forced)
        self.progress: Progress | None = None
        self.bundle: Bundle | None = None

    def loop(self, executor: str, workers: int | None, bundle: Bundle | None) -> None:
        """Decide every node whose upstream has settled, submit the stale ones longest path first,
        wait for one to finish, repeat (stdlib graphlib keeps the count of what each node waits for)."""
        ws = self.ws
        shown = int(workers or ws.local_workers()) if executor == "local" else len(self.estimates) or 1
        self.progress = (
            None
            if self.dry_run
            else Progress(
                self.estimates,
                shown,
                self.out,
                quiet=ws.quiet,
                demand=self.planner.demand,
                once=self.planner.once,
            )
        )
        runner = make_executor(
            executor, ws, run_node_job, self._run_here, workers, out=self.out, progress=self.progress
        )
        self.bundle = bundle
        priority = critical_path(ws, self.order, self.estimates)
        reads = {n.label: [u.label for u in ws.reads(n)] for n in self.order}
        if self.progress is not None:
            self.progress.follow(reads)  # the time left is the rest of this schedule
        sorter = graphlib.TopologicalSorter(reads)
        sorter.prepare()
        ready: list[PlanEntry] = []
        try:
            while sorter.is_active():
                ready += self._decide_ready(sorter)
                ready.sort(key=lambda e: -priority[e.node.label])  # the longest path to the end first
                while ready and runner.free() > 0:
                    entry = ready.pop(0)
                    alone = not ready and not runner.running()
                    runner.submit(entry, self.done, force=entry.node.stage.name in self.forced, alone=alone)
                if not runner.running():
                    if not ready and sorter.is_active():  # cannot happen in a DAG; never spin
                        raise StageFailed(self.order[0].label, "its upstream nodes never settled")
                    continue
                for entry, manifest, error in runner.wait():
                    self._finished(entry, manifest, error)
                    sorter.done(entry.node.label)
        finally:
            runner.close()
        self.report.ran.sort(key=self.position.__getitem__)  # the DAG's order, not the order they finished in
        if self.progress is not None:
            self.progress.close()

    def _decide_ready(self, sorter: graphlib.TopologicalSorter) -> list[PlanEntry]:
        """Decide every node whose upstream has settled, in the DAG's order; a node settled here
        (reused, skipped, ...) frees its downstream nodes within the same call. Returns the
        entries to run."""
        entries: list[PlanEntry] = []
        pending: list[tuple[int, str]] = []
        while True:
            for label in sorter.get_ready():
                heapq.heappush(pending, (self.position[label], label))
            if not pending:
                return entries
            _, label = heapq.heappop(pending)
            entry = self._decide(self.by_label[label])
            if entry is not None:
                entries.append(entry)
                continue
            sorter.done(label)  # settled without running
            if self.progress is not None and label not in self.report.imported:
                self.progress.drop(label)

    def _finished(self, entry: PlanEntry, manifest: Manifest | None, error: str | None) -> None:
        label = entry.node.label
        if error is None:
            self.done[label] = manifest
            self._published(entry.node, entry.key)
            self.report.ran.append(label)
        else:
            self.done.pop(label, None)
            self.report.failed[label] = error

    def _run_here(self, entry: PlanEntry, done: dict[str, Manifest], force: bool, out) -> Manifest:
        return execute(self.ws, entry.node, entry, done, force=force, out=out)

    def _published(self, node: Node, key: str) -> None:
        self.index[node.label] = str(publish_refs(self.ws, node, key))

    def _decide(self, node: Node) -> PlanEntry | None:
        """What to do with a node whose upstream has settled: the entry to run, or None when it is
        reused, imported from a bundle, skipped, not selected, or only printed (dry run)."""
        name, report, out, done = node.stage.name, self.report, self.out, self.done
        entry = self.planner.assess(node, done)
        if node.stage.matrix is not None and not mx.matches(node.axes, self.only_sel):
            return None  # not selected: its artifact is used if fresh
        if entry.components is None:
            print(f"-- {node.label}: skipped, {entry.reason}", file=out)
            report.skipped.append(node.label)
            return None
        if entry.state == FRESH and name not in self.forced:
            self._published(node, entry.key)
            report.reused.append(node.label)
            return None
        if entry.state == CORRUPT:
            print(f"!! {node.label}: {entry.reason}; recomputing", file=out)
            report.corrupt.append(node.label)
        if self.bundle is not None and name in self.bundle.stages and not self.dry_run:
            taken = self.bundle.take(self.ws, entry)
            if taken is not None:
                done[node.label] = taken
                self._published(node, entry.key)
                report.imported.append(node.label)
                if self.progress is not None:
                    self.progress.finished(node.label)
                return None
        if self.dry_run:
            done.pop(node.label, None)
            why = f"  ({entry.reason})" if entry.reason else ""
            print(f"would run {node.label}  [{entry.key[:12]}]{why}", file=out)
            report.would_run.append(node.label)
            return None
        return entry
