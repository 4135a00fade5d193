"""The one overall progress line of `graftbench run`: nodes done of total, what is running,
elapsed time and an estimate of the time left.

Estimates come from what the store already knows: a node that ran before (under another key)
is expected to take what it took then; otherwise the median of its stage's recorded times; a
stage never run here counts `DEFAULT_S`. On a terminal the line is rewritten in place; in a log
(CI, SLURM) it is printed once per finished node. `quiet` prints nothing.
"""

from __future__ import annotations

import statistics
import sys
import time

DEFAULT_S = 30.0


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


class Progress:
    def __init__(self, estimates: dict[str, float], workers: int = 1, out=None, quiet: bool = False):
        self.estimates = dict(estimates)  # node label -> expected seconds, for nodes to compute
        self.workers = max(1, workers)
        self.out = out or sys.stderr
        self.quiet = quiet
        self.tty = hasattr(self.out, "isatty") and self.out.isatty()
        self.total = len(estimates)
        self.done: set[str] = set()
        self.running: list[str] = []
        self.t0 = time.monotonic()

    @staticmethod
    def estimate(stage_times: dict[str, list[float]], previous: dict[str, float], labels: dict[str, str]) -> dict:
        """{label: seconds} for the nodes `labels` ({label: stage}) from earlier manifests."""
        medians = {s: statistics.median(v) for s, v in stage_times.items() if v}
        return {label: previous.get(label, medians.get(stage, DEFAULT_S)) for label, stage in labels.items()}

    def started(self, labels: list[str]) -> None:
        self.running = [label for label in labels if label not in self.done]
        self._show()

    def finished(self, label: str, failed: bool = False) -> None:
        if label not in self.estimates and label not in self.done:
            self.total += 1  # expected to be fresh, but it ran
        self.done.add(label)
        if label in self.running:
            self.running.remove(label)
        self.estimates.pop(label, None)
        self._show(final=not self.estimates)

    def drop(self, label: str) -> None:
        """A node expected to run that turned out fresh (or was skipped): not part of the count."""
        if self.estimates.pop(label, None) is not None:
            self.total -= 1

    def left_s(self) -> float:
        return sum(self.estimates.values()) / self.workers

    def line(self) -> str:
        running = ", ".join(self.running[:2]) + (f" +{len(self.running) - 2}" if len(self.running) > 2 else "")
        return (
            f"[{len(self.done)}/{self.total} nodes] {_fmt(time.monotonic() - self.t0)} elapsed, "
            f"~{_fmt(self.left_s())} left" + (f" | running {running}" if running else "")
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
