"""The one overall progress line of `graftbench run`: nodes done of total, the share of the
estimated work done, what is running, elapsed time and an estimate of the time left, with the
range it is sure of while few nodes have finished.

First estimates come from what the store already knows: a node that ran before (under another
key) is expected to take what it took then; otherwise the median of its stage's recorded times;
otherwise the stage's own `estimate` function (pipeline.yaml), whose work (GFLOP, GB, interpreter
work) is divided by this machine's probed speed (engine/speed.py: a few seconds once per machine,
cached in the store); a stage with none counts `DEFAULT_S`. The first line says which speed the
guesses assume. They are still guesses (a shared machine runs the same work 20-50% slower in one
window than in the next), so the line corrects them from the nodes that have finished in this run:

* a stage that has not finished a node yet takes the overall ratio: measured to estimated seconds
  of the finished nodes whose first estimate was informed (history or an estimate function, not a
  `DEFAULT_S` guess), shrunk toward 1 by `OVERALL_PRIOR_SHARE` of the run's estimated work (a
  share, not seconds: the tour's and the rehearsal's nodes differ 10x in length);
* each stage's estimates are scaled by the ratio of measured to estimated seconds of its own
  finished nodes, shrunk toward the overall ratio by `STAGE_PRIOR_NODES` of its mean node, so one
  odd node does not swing a stage of 70;
* the time left is the length of the rest of the schedule, not the remaining seconds divided by
  the workers: the nodes still to run are list-scheduled on the workers in the runner's order
  (longest path to the end first, each once its upstream nodes are done, `follow`), and a running
  node is expected to need its corrected estimate less the time it has run, and each node still to
  start `NODE_OVERHEAD_S` more (`IN_PROCESS_OVERHEAD_S` with one worker, whose nodes run in
  this process);
* what a worker process does once (`once`: timm's import, a checkpoint's sha256 that the process
  memoises) is charged to the first node holding its key on each worker, when it starts, and in
  the schedule of what is left to the first such nodes still to come;
* nodes that want more cores than there are (`taskset`, a CPU quota: engine/speed.py
  `usable_cores`) share them: each node wants the cores its estimate assumed (`demand`: one, its
  threads, or its child processes side by side), and while the nodes running want D of c cores
  each runs at min(1, c / D) of the speed its estimate assumed. A node's measured seconds are
  counted at that speed (the wall time times the share it had, moment by moment), and the
  schedule of what is left runs each node at the share it will have: 0.8 of a core is 0.8x
  speed for a one-core node that runs alone and 0.4x for each of two side by side, and a node
  generating two suites in two child processes beside a one-core node on two cores slows both
  to 2/3;
* how sure: the relative spread `spread()` of the time left, from `FIRST_SPREAD` (the first
  guesses' error) shrinking as informed work finishes, plus the spread of the stage ratios seen so
  far for the work of stages that have not finished a node; while it is above `SURE_SPREAD` the line
  shows the range, "~8m02s left (6m40s-9m40s)".

On a terminal the line is rewritten in place; in a log (CI, SLURM) it is printed once per finished
node. `quiet` prints nothing. Measured accuracy: docs/progress.md (bench/eta_replay.py replays
recorded runs through this class; bench/smoke_matrix.py reports a live run's `eta_err`).
"""

from __future__ import annotations

import heapq
import math
import statistics
import sys
import time

DEFAULT_S = 30.0
# pseudo-evidence at the overall ratio that a stage's own ratio starts from, in the stage's mean
# first-estimated node
STAGE_PRIOR_NODES = 1.0
# ... and at ratio 1 (the estimates at the probed speed) that the overall ratio starts from, as a
# share of the run's first-estimated work. Chosen by replaying recorded runs through this class
# (bench/eta_replay.py, docs/progress.md): at 1% the idle tour replayed with first guesses 2.5x
# too long or too short (no probe to correct them, as for a GPU the CPU probe cannot see) is
# 19% and 1% off at 10% of the work, at 3% 29% and 13%; 3% is better where the probe was right
# and the first nodes are odd (the tour under a CPU quota: 15% at 10% against 18%). The
# earlier 1,000 estimated seconds (docs/history/measurements-log.md) learnt a uniformly 2.4x
# slower machine only after 58% of the tour
OVERALL_PRIOR_SHARE = 0.01
# the relative error of a first estimate at the probed speed before any node has finished, and the
# spread below which the line stops showing its range
FIRST_SPREAD = 0.3
STAGE_SPREAD = 0.25  # how far a stage's own ratio is taken to stray from the overall one, unseen
SURE_SPREAD = 0.1
# a running node past its corrected estimate is expected to need this share of it again
OVERDUE_SHARE = 0.1
# seconds a worker process spends between two nodes (dispatch, rebuilding the workspace and
# re-checking the key, the manifest, publishing the outputs), which no node's own time holds: on
# the cold smoke run (26d30bc) the two workers' slots held 2 x 1,332 s, the nodes 2,542 s, the
# stages that leave one worker idle (frames, the report) about 46 s, so 0.48 s a node for 160
# nodes; it is 3-5% of a run of 10-15 s nodes. With one worker the nodes run in the submitting
# process, back to back: the rehearsal-idle recording's 50 gaps held 1.7 s in all
NODE_OVERHEAD_S = 0.5
IN_PROCESS_OVERHEAD_S = 0.05


def _shrunk(measured: float, first: float, prior: float, toward: float) -> float:
    """The ratio measured / first, shrunk toward `toward` by `prior` first-estimated seconds of
    pseudo-evidence, in log space, so the prior pulls a ratio of 0.4 as hard as one of 2.5. Replayed
    on the idle tour with first guesses 2.5x too long / too short, the error at 10% of the work:
    18.8% / 0.9% at a 1% prior (arithmetically, (measured + prior * toward) / (first + prior):
    21.6% / 2.2%), 29.1% / 13.2% at 3% (35.7% / 7.0%)."""
    if first <= 0 or measured <= 0:
        return toward
    return math.exp((first * math.log(measured / first) + prior * math.log(toward)) / (first + prior))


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
    def __init__(
        self,
        estimates: dict[str, float],
        workers: int = 1,
        out=None,
        quiet: bool = False,
        clock=None,
        basis: str | None = None,
        cores: float | None = None,
        demand: dict[str, float] | None = None,
        once: dict[str, dict[str, float]] | None = None,
    ):
        self.estimates = dict(estimates)  # node label -> expected seconds, for nodes still to compute
        # node label -> the cores it occupies while it runs (its threads, its child processes; 1
        # when not given), as its estimate assumed them
        self.demand = dict(demand or {})
        # node label -> {key: seconds} of what a worker process does once (an import, a memoised
        # checkpoint hash): charged to the first node holding the key on each of the workers, when
        # it starts (`paid`: how many have); not part of `first` until then
        self.once = {label: dict(keys) for label, keys in (once or {}).items() if keys}
        self.paid: dict[str, int] = {}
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
        # label -> seconds it took at a whole core (its wall time times its share of a core), for
        # finished planned nodes; `effective` accumulates them while a node runs
        self.measured: dict[str, float] = {}
        self.effective: dict[str, float] = {}
        self.reads: dict[str, list[str]] | None = None  # label -> upstream labels (follow)
        self.t0 = self._last = self.clock()
        if basis is None or cores is None:
            from . import speed

            assumed = speed.last()  # the speed this process's estimate functions assumed, if any did
            if basis is None and assumed is not None:
                basis = speed.basis()
            if cores is None and assumed is not None:
                cores = assumed.cores
        self.basis = basis  # what the first estimates assume, printed once before the first line
        self.cores = cores  # the cores the workers share (None: as many as workers)
        self._said_basis = False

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
        now = self._advance()
        self.running = [label for label in labels if label not in self.done]
        for label in self.running:
            if label not in self.began:
                self.began[label] = now
                cost = self._pays(label, self.paid)
                if cost and label in self.estimates:
                    self.first[label] += cost
                    self.estimates[label] += cost
        if self.tty:  # in a log, one line per finished node is enough
            self._show()

    def finished(self, label: str, failed: bool = False) -> None:
        self._advance()
        if label not in self.estimates and label not in self.done:
            self.total += 1  # expected to be fresh, but it ran
        if label in self.began and label in self.estimates and not failed:
            self.measured[label] = self.effective.get(label, 0.0)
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
    def share(self, running) -> float:
        """The share of the speed its estimate assumed that each of the `running` nodes side by side
        gets: 1 while their demands fit in the cores, else cores / the demands."""
        wanted = sum(self.demand.get(label, 1.0) for label in running)
        return min(1.0, self.cores / wanted) if self.cores and wanted > 0 else 1.0

    def _advance(self) -> float:
        """Credit each running node with the time since the last event at its share of a core."""
        now = self.clock()
        if self.running and now > self._last:
            credit = (now - self._last) * self.share(self.running)
            for label in self.running:
                self.effective[label] = self.effective.get(label, 0.0) + credit
        self._last = max(self._last, now)
        return now

    def ratios(self) -> tuple[float, dict[str, float]]:
        """(overall ratio, {stage: ratio}) of measured (at a whole core) to first-estimated seconds
        of finished nodes."""
        informed = [label for label in self.measured if label not in self.guessed]
        measured, first = sum(self.measured[x] for x in informed), sum(self.first[x] for x in informed)
        prior = OVERALL_PRIOR_SHARE * sum(s for label, s in self.first.items() if label not in self.guessed)
        overall = _shrunk(measured, first, prior, 1.0)
        by_stage: dict[str, list[str]] = {}
        for label in self.measured:
            by_stage.setdefault(stage_of(label), []).append(label)
        stages = {}
        for stage, labels in by_stage.items():
            measured = sum(self.measured[x] for x in labels)
            first = sum(self.first[x] for x in labels)
            if all(x in self.guessed for x in labels):  # a guess has nothing to shrink toward
                stages[stage] = measured / max(first, 1e-9)
            else:
                stages[stage] = _shrunk(measured, first, STAGE_PRIOR_NODES * first / len(labels), overall)
        return overall, stages

    def expected(self, ratios: tuple[float, dict[str, float]] | None = None) -> dict[str, float]:
        """{label: corrected seconds} of every node still to compute (at `ratios`, else this moment's)."""
        overall, stages = ratios or self.ratios()
        return {label: s * stages.get(stage_of(label), overall) for label, s in self.estimates.items()}

    def spread(self) -> float:
        """The relative uncertainty of the time left: the machine's (`FIRST_SPREAD`, shrinking as
        informed work finishes, at the pace the overall ratio learns), and the stages' -- for the
        share of the work left in stages that have not finished a node, how far the stage ratios
        seen so far scatter around the overall one (`STAGE_SPREAD` before two stages are seen) --
        and a `DEFAULT_S` guess's, which is no estimate at all."""
        informed_total = sum(s for label, s in self.first.items() if label not in self.guessed) or 1.0
        done = sum(self.first[x] for x in self.measured if x not in self.guessed)
        prior = OVERALL_PRIOR_SHARE * informed_total
        overall, stages = self.ratios()
        # a machine whose speed drifts (other jobs come and go) shows it in how far its finished
        # nodes stray from their stage's ratio; that drift goes on, however much has finished
        strays = [
            (self.first[x], math.log(self.measured[x] / (self.first[x] * stages[stage_of(x)])))
            for x in self.measured
            if x not in self.guessed and self.measured[x] > 0 and self.first[x] > 0
        ]
        weight = sum(w for w, _ in strays)
        drift = math.sqrt(sum(w * d * d for w, d in strays) / weight) if weight else 0.0
        machine = max(FIRST_SPREAD * math.sqrt(prior / (prior + done)), drift)
        informed = {stage_of(x) for x in self.measured if x not in self.guessed}
        scatter = [math.log(stages[s] / overall) for s in informed if stages[s] > 0]
        seen = math.sqrt(sum(x * x for x in scatter) / len(scatter)) if len(scatter) >= 2 else STAGE_SPREAD
        left = sum(self.estimates.values()) or 1.0
        unseen = sum(s for label, s in self.estimates.items() if stage_of(label) not in stages) / left
        guessed = sum(s for label, s in self.estimates.items() if label in self.guessed) / left
        return math.sqrt(machine**2 + (unseen * max(seen, STAGE_SPREAD / 2)) ** 2 + guessed**2)

    def _pays(self, label: str, paid: dict[str, int]) -> float:
        """Seconds of once-per-process work that `label` does as it starts, counted into `paid`:
        each key's first node on each worker pays it."""
        cost = 0.0
        for key, seconds in self.once.get(label, {}).items():
            if paid.get(key, 0) < self.workers:
                paid[key] = paid.get(key, 0) + 1
                cost += seconds
        return cost

    def _once_left(self) -> float:
        """Seconds of once-per-process work still to be paid by the nodes left."""
        holders: dict[str, tuple[int, float]] = {}
        for label in self.estimates:
            if label not in self.began:
                for key, seconds in self.once.get(label, {}).items():
                    count, _ = holders.get(key, (0, 0.0))
                    holders[key] = (count + 1, seconds)
        return sum(
            seconds * min(count, max(0, self.workers - self.paid.get(key, 0)))
            for key, (count, seconds) in holders.items()
        )

    def node_overhead(self) -> float:
        """Seconds between two nodes on a worker: a worker process's, or the submitting process's."""
        return NODE_OVERHEAD_S if self.workers > 1 else IN_PROCESS_OVERHEAD_S

    def left_s(self) -> float:
        self._advance()
        ratios = self.ratios()
        need = self.expected(ratios)
        running = {}
        for label in self.running:
            if label in need:
                ran = self.effective.get(label, 0.0)
                running[label] = max(need[label] - ran, OVERDUE_SHARE * need[label])
        return self._schedule(need, running, ratios[0])

    def _schedule(self, need: dict[str, float], running: dict[str, float], machine: float = 1.0) -> float:
        """Length of a list schedule of the nodes left on the workers, longest path first (without
        `follow`, as if no node waited for another), the nodes side by side sharing the cores.
        `need` and `running` (what a running node has left) are seconds at a whole core."""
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

        overhead = self.node_overhead()
        need = {label: s + (0.0 if label in running else overhead) for label, s in need.items()}
        active = dict(running)  # label -> seconds at a whole core it has left
        waiting = {label: set(ups) for label, ups in deps.items() if label not in running}
        ready = [(-longest(label), label) for label, ups in waiting.items() if not ups]
        heapq.heapify(ready)
        paid = dict(self.paid)  # once-per-process work, paid at the machine's overall ratio
        now = 0.0
        while True:
            while len(active) < self.workers and ready:
                _, label = heapq.heappop(ready)
                waiting.pop(label, None)
                active[label] = need[label] + self._pays(label, paid) * machine
            if not active:
                return now
            share = self.share(active)
            label = min(active, key=active.__getitem__)
            step = active.pop(label)
            now += step / share
            for other in active:
                active[other] -= step
            for child in below.get(label, ()):
                ups = waiting.get(child)
                if ups is not None and label in ups:
                    ups.discard(label)
                    if not ups:
                        heapq.heappush(ready, (-longest(child), child))

    def share_done(self) -> float:
        """The share of the run's first-estimated work that has finished."""
        total = sum(self.first.values()) + self._once_left()
        return sum(self.first.get(label, 0.0) for label in self.done) / total if total else 1.0

    def line(self) -> str:
        running = ", ".join(self.running[:2]) + (f" +{len(self.running) - 2}" if len(self.running) > 2 else "")
        left = self.left_s()
        sure = ""
        if self.estimates and left >= 1:
            spread = self.spread()
            if spread > SURE_SPREAD:
                sure = f" ({_fmt(left / (1 + spread))}-{_fmt(left * (1 + spread))})"
        return (
            f"[{len(self.done)}/{self.total} nodes] {self.share_done():.0%} of the work, "
            f"{_fmt(self.clock() - self.t0)} elapsed, ~{_fmt(left)} left{sure}"
            + (f" | running {running}" if running else "")
        )

    def _show(self, final: bool = False) -> None:
        if self.quiet or not self.total:
            return
        if self.basis and not self._said_basis:
            self._said_basis = True
            print(self.basis, file=self.out, flush=True)
        if self.tty:
            print("\r\033[K" + self.line(), end="\n" if final else "", file=self.out, flush=True)
        else:
            print(self.line(), file=self.out, flush=True)

    def close(self) -> None:
        if self.tty and not self.quiet and self.total and self.estimates:
            print(file=self.out, flush=True)
