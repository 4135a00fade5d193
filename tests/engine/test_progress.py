"""The progress line of `graftbench run`, its estimates, and the quiet / --json modes."""

from __future__ import annotations

import io
import json
import math

import pytest

from graftbench.engine.progress import (
    DEFAULT_S,
    IN_PROCESS_OVERHEAD_S,
    NODE_OVERHEAD_S,
    OVERALL_PRIOR_SHARE,
    STAGE_PRIOR_NODES,
    Progress,
)


def test_estimates_come_from_the_nodes_own_history_then_the_stage_median():
    est = Progress.estimate(
        {"train": [10.0, 30.0]}, {"train[a]": 12.0}, {"train[a]": "train", "train[b]": "train", "paper": "paper"}
    )
    assert est == {"train[a]": 12.0, "train[b]": 20.0, "paper": DEFAULT_S}


class Clock:
    """A hand-moved clock: the line's arithmetic without waiting."""

    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_the_line_counts_down_as_nodes_finish():
    out, clock = io.StringIO(), Clock()
    p = Progress({"a": 10.0, "b": 20.0}, workers=2, out=out, clock=clock, basis="", cores=2)
    p.started(["a", "b"])
    assert out.getvalue() == ""  # in a log (not a terminal) a line per finished node, none per start
    # two workers, both nodes running: b alone needs 20 s (the remaining seconds over the workers said 15)
    assert "[0/2 nodes] 0% of the work" in p.line() and "~20s left (" in p.line() and "running a, b" in p.line()
    clock.now = 10.0
    p.finished("a")
    last = out.getvalue().splitlines()[-1]
    assert last.startswith("[1/2 nodes] 33% of the work") and "~10s left" in last and "running b" in last


def test_the_time_left_follows_the_schedule_not_the_sum():
    """One worker free, one long node last: the tail is that node, not the seconds over the workers."""
    clock = Clock()
    p = Progress({"gen": 10.0, "x[1]": 10.0, "x[2]": 10.0, "long": 100.0}, workers=2, clock=clock, basis="", cores=2)
    p.follow({"gen": [], "x[1]": ["gen"], "x[2]": ["gen"], "long": ["x[1]"]})
    # gen, then x[1] (its chain is longer) beside x[2], then long alone; each still to start costs
    # its worker NODE_OVERHEAD_S more
    assert p.left_s() == 120.0 + 3 * NODE_OVERHEAD_S
    p.started(["gen"])
    clock.now = 4.0
    assert p.left_s() == 116.0 + 2 * NODE_OVERHEAD_S  # gen has 6 s to go, and no overhead left


def test_stage_ratios_correct_the_estimates_from_finished_nodes():
    clock = Clock()
    estimates = {f"train[{i}]": 10.0 for i in range(4)} | {"evaluate[0]": 10.0, "fetch": 30.0}
    p = Progress(estimates, workers=1, clock=clock, basis="", cores=1)
    assert "fetch" in p.guessed and "train[0]" not in p.guessed  # 30 s is the default guess
    p.started(["fetch"])
    clock.now = 90.0
    p.finished("fetch")  # three times its guess: a guess says nothing about the machine
    overall, stages = p.ratios()
    assert overall == 1.0 and stages["fetch"] == 3.0
    assert p.left_s() == pytest.approx(50.0 + 5 * IN_PROCESS_OVERHEAD_S)  # one worker: in this process
    for i in range(2):  # the train cells take twice their estimate on this machine
        p.started([f"train[{i}]"])
        clock.now += 20.0
        p.finished(f"train[{i}]")
    overall, stages = p.ratios()
    prior = OVERALL_PRIOR_SHARE * 50  # a share of the informed first estimates (4 train cells, 1 evaluation)
    # shrunk in log space: 2x on 20 s of evidence against `prior` s at 1
    assert overall == pytest.approx(2 ** (20 / (20 + prior)))
    stage_prior = STAGE_PRIOR_NODES * 10
    assert stages["train"] == pytest.approx(
        math.exp((20 * math.log(2) + stage_prior * math.log(overall)) / (20 + stage_prior))
    )
    assert 1 < overall < stages["train"] < 2
    # two train cells at the train ratio, the evaluation (no node of its own yet) at the overall one
    assert p.left_s() == pytest.approx(20 * stages["train"] + 10 * overall + 3 * IN_PROCESS_OVERHEAD_S)
    assert p.share_done() == 50 / 80


def test_a_running_node_past_its_estimate_still_needs_time():
    clock = Clock()
    p = Progress({"a": 10.0}, workers=1, clock=clock, basis="", cores=1)
    p.started(["a"])
    clock.now = 25.0
    assert p.left_s() == 1.0  # OVERDUE_SHARE of its estimate, not a negative or zero time


def test_run_prints_progress_and_what_it_produced(toy):
    proc = toy.cli("run", "total", check=True)
    assert "[5/5 nodes]" in proc.stderr and "results in" in proc.stderr and "total.txt" in proc.stderr
    assert "next: graftbench verify --profile toy" in proc.stderr


def test_quiet_and_json_modes(toy):
    quiet = toy.cli("run", "total", "--quiet", check=True)
    assert ">>" not in quiet.stderr and "nodes]" not in quiet.stderr
    toy.write("inputs/a.txt", "2")
    report = json.loads(toy.cli("run", "total", "--json", check=True).stdout)
    assert report["ran"] == ["gen", "square[x=1]", "square[x=2]", "square[x=3]", "total"] and report["failed"] == {}
