"""The one overall progress line of `graftbench run`: nodes done of total, the share of the
estimated work done, what is running, elapsed time and an estimate of the time left.

First estimates come from what the store already knows: a node that ran before (under another
key) is expected to take what it took then; otherwise the median of its stage's recorded times;
otherwise the stage's own `estimate` function (pipeline.yaml); a stage with none counts
`DEFAULT_S`. They are guesses made on another machine, or on this one in another mood (a shared
machine ran the same work 23% slower in one window), so the line corrects them from the nodes that
have finished in this run:

* each stage's estimates are scaled by the ratio of measured to estimated seconds of its own
  finished nodes, shrunk toward the run's overall ratio by `PRIOR_S` estimated seconds, so one
  odd node does not swing a stage of 70;
* a stage that has not finished a node yet takes the overall ratio: measured to estimated seconds
  of the finished nodes whose first estimate was informed (history or an estimate function, not a
  `DEFAULT_S` guess), shrunk toward 1 by `OVERALL_PRIOR_S`;
* the time left is the length of the rest of the schedule, not the remaining seconds divided by
  the workers: the nodes still to run are list-scheduled on the workers in the runner's order
  (longest path to the end first, each once its upstream nodes are done, `follow`), and a running
  node is expected to need its corrected estimate less the time it has run, and each node still to
  start `NODE_OVERHEAD_S` more. At the end of a run one long node often runs alone; dividing by the
  workers halved that tail.

On a terminal the line is rewritten in place; in a log (CI, SLURM) it is printed once per finished
node. `quiet` prints nothing. Measured accuracy: docs/measurements.md (bench/smoke_matrix.py
reports it as `eta_err`).
"""

from __future__ import annotations

import heapq
import statistics
import sys
import time

DEFAULT_S = 30.0
# estimated seconds of pseudo-evidence at the overall ratio that a stage's own ratio starts from
PRIOR_S = 60.0
# ... and at ratio 1 (the estimates as given) that the overall ratio starts from: it moves slowly,
# because the first nodes of a run run under contention the later ones do not see (fetch's two
# generators beside the latency stage; on a shared machine, other people's jobs). Chosen by
# replaying recorded runs through this class (docs/measurements.md): 60 s let a slow fetch make
# the whole tour look 30-50% longer than it was
OVERALL_PRIOR_S = 1000.0
# a running node past its corrected estimate is expected to need this share of it again
OVERDUE_SHARE = 0.1
# seconds a worker spends between two nodes (dispatch, the manifest, hashing and publishing the
# outputs), which no node's own time holds: on the cold smoke run (26d30bc) the two workers' slots
# held 2 x 1,332 s, the nodes 2,542 s, the stages that leave one worker idle (frames, the report)
# about 46 s, so 0.48 s a node for 160 nodes; it is 3-5% of a run of 10-15 s nodes
NODE_OVERHEAD_S = 0.5


class Discard:
    """A text stream that drops what is written to it (quiet mode)."""

    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False


def _fmt(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    return (
        f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"
        if seconds >= 3600
        else f"{seconds // 60}m{seconds % 60:02d}s"
        if seconds >= 60
        else f"{seconds}s"
    )


def stage_of(label: str) -> str:
    """A node label is `stage` or `stage[cell id]`."""
    return label.split("[", 1)[0]


class Progress:
    def __init__(self, estimates: dict[str, float], workers: int = 1, out=None, quiet: bool = False, clock=None):
        self.estimates = dict(estimates)  # node label -> expected seconds, for nodes still to compute
        self.first = dict(estimates)  # the first estimates of every node planned (the work's share)
        self.guessed = {label for label, s in estimates.items() if s == DEFAULT_S}  # no history, no function
        self.workers = max(1, workers)
        self.out = out or sys.stderr
        self.quiet = quiet
        self.tty = hasattr(self.out, "isatty") and self.out.isatty()
        self.clock = clock or time.monotonic
        self.total = len(estimates)
        self.done: set[str] = set()
        self.running: list[str] = []
        self.began: dict[str, float] = {}  # label -> when it started (this run's clock)
        self.measured: dict[str, float] = {}  # label -> seconds it took, for finished planned nodes
        self.reads: dict[str, list[str]] | None = None  # label -> upstream labels (follow)
        self.t0 = self.clock()

    @staticmethod
    def estimate(stage_times: dict[str, list[float]], previous: dict[str, float], labels: dict[str, str]) -> dict:
        """{label: seconds} for the nodes `labels` ({label: stage}) from earlier manifests."""
        medians = {s: statistics.median(v) for s, v in stage_times.items() if v}
        return {label: previous.get(label, medians.get(stage, DEFAULT_S)) for label, stage in labels.items()}

    def follow(self, reads: dict[str, list[str]]) -> None:
        """The DAG the run schedules ({label: the labels it reads}): the time left becomes the
        length of the rest of the schedule instead of the remaining seconds over the workers."""
        self.reads = {label: list(ups) for label, ups in reads.items()}

    # ---- events from the executor ----------------------------------------------------------------
    def started(self, labels: list[str]) -> None:
        now = self.clock()
        self.running = [label for label in labels if label not in self.done]
        for label in self.running:
            self.began.setdefault(label, now)
        if self.tty:  # in a log, one line per finished node is enough
            self._show()

    def finished(self, label: str, failed: bool = False) -> None:
        if label not in self.estimates and label not in self.done:
            self.total += 1  # expected to be fresh, but it ran
        if label in self.began and label in self.estimates and not failed:
            self.measured[label] = self.clock() - self.began[label]
        self.done.add(label)
        if label in self.running:
            self.running.remove(label)
        self.estimates.pop(label, None)
        self._show(final=not self.estimates)

    def drop(self, label: str) -> None:
        """A node expected to run that turned out fresh (or was skipped): not part of the count."""
        if self.estimates.pop(label, None) is not None:
            self.total -= 1
            self.first.pop(label, None)

    # ---- the estimate ---------------------------------------------------------------------------
    def ratios(self) -> tuple[float, dict[str, float]]:
        """(overall ratio, {stage: ratio}) of measured to first-estimated seconds of finished nodes."""
        informed = [label for label in self.measured if label not in self.guessed]
        measured, first = sum(self.measured[x] for x in informed), sum(self.first[x] for x in informed)
        overall = (measured + OVERALL_PRIOR_S) / (first + OVERALL_PRIOR_S)
        by_stage: dict[str, list[str]] = {}
        for label in self.measured:
            by_stage.setdefault(stage_of(label), []).append(label)
        stages = {}
        for stage, labels in by_stage.items():
            measured = sum(self.measured[x] for x in labels)
            if all(x in self.guessed for x in labels):  # a guess has nothing to shrink toward
                stages[stage] = measured / max(sum(self.first[x] for x in labels), 1e-9)
            else:
                stages[stage] = (measured + PRIOR_S * overall) / (sum(self.first[x] for x in labels) + PRIOR_S)
        return overall, stages

    def expected(self) -> dict[str, float]:
        """{label: corrected seconds} of every node still to compute."""
        overall, stages = self.ratios()
        return {label: s * stages.get(stage_of(label), overall) for label, s in self.estimates.items()}

    def left_s(self) -> float:
        now = self.clock()
        need = self.expected()
        running = {}
        for label in self.running:
            if label in need:
                ran = now - self.began.get(label, now)
                running[label] = max(need[label] - ran, OVERDUE_SHARE * need[label])
        return self._schedule(need, running)

    def _schedule(self, need: dict[str, float], running: dict[str, float]) -> float:
        """Length of a list schedule of the nodes left on the workers, longest path first (without
        `follow`, as if no node waited for another)."""
        reads = self.reads or {}
        memo: dict[str, set[str]] = {}

        def waits_for(label: str) -> set[str]:
            # the planned nodes still to finish that `label` waits for, through nodes that need no work
            if label not in memo:
                memo[label] = set()
                found: set[str] = set()
                for up in reads.get(label, ()):
                    found |= {up} if up in need else waits_for(up)
                memo[label] = found
            return memo[label]

        deps = {label: waits_for(label) for label in need}
        below: dict[str, list[str]] = {}
        for label, ups in deps.items():
            for up in ups:
                below.setdefault(up, []).append(label)
        path: dict[str, float] = {}

        def longest(label: str) -> float:
            if label not in path:
                path[label] = need[label] + max((longest(d) for d in below.get(label, ())), default=0.0)
            return path[label]

        need = {label: s + (0.0 if label in running else NODE_OVERHEAD_S) for label, s in need.items()}
        events = [(s, label) for label, s in running.items()]
        heapq.heapify(events)
        waiting = {label: set(ups) for label, ups in deps.items() if label not in running}
        ready = [(-longest(label), label) for label, ups in waiting.items() if not ups]
        heapq.heapify(ready)
        free, now = max(0, self.workers - len(running)), 0.0
        while True:
            while free > 0 and ready:
                _, label = heapq.heappop(ready)
                waiting.pop(label, None)
                heapq.heappush(events, (now + need[label], label))
                free -= 1
            if not events:
                return now
            now, label = heapq.heappop(events)
            free += 1
            for child in below.get(label, ()):
                ups = waiting.get(child)
                if ups is not None and label in ups:
                    ups.discard(label)
                    if not ups:
                        heapq.heappush(ready, (-longest(child), child))

    def share_done(self) -> float:
        """The share of the run's first-estimated work that has finished."""
        total = sum(self.first.values())
        return sum(self.first.get(label, 0.0) for label in self.done) / total if total else 1.0

    def line(self) -> str:
        running = ", ".join(self.running[:2]) + (f" +{len(self.running) - 2}" if len(self.running) > 2 else "")
        return (
            f"[{len(self.done)}/{self.total} nodes] {self.share_done():.0%} of the work, "
            f"{_fmt(self.clock() - self.t0)} elapsed, ~{_fmt(self.left_s())} left"
            + (f" | running {running}" if running else "")
        )

    def _show(self, final: bool = False) -> None:
        if self.quiet or not self.total:
            return
        if self.tty:
            print("\r\033[K" + self.line(), end="\n" if final else "", file=self.out, flush=True)
        else:
            print(self.line(), file=self.out, flush=True)

    def close(self) -> None:
        if self.tty and not self.quiet and self.total and self.estimates:
            print(file=self.out, flush=True)
