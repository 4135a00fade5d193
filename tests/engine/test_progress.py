"""The progress line of `graftbench run`, its estimates, and the quiet / --json modes."""

from __future__ import annotations

import io
import json

from graftbench.engine.progress import DEFAULT_S, Progress


def test_estimates_come_from_the_nodes_own_history_then_the_stage_median():
    est = Progress.estimate(
        {"train": [10.0, 30.0]}, {"train[a]": 12.0}, {"train[a]": "train", "train[b]": "train", "paper": "paper"}
    )
    assert est == {"train[a]": 12.0, "train[b]": 20.0, "paper": DEFAULT_S}


def test_the_line_counts_down_as_nodes_finish():
    out = io.StringIO()
    p = Progress({"a": 10.0, "b": 20.0}, workers=2, out=out)
    p.started(["a", "b"])
    assert out.getvalue() == ""  # in a log (not a terminal) a line per finished node, none per start
    assert "[0/2 nodes]" in p.line() and "~15s left" in p.line() and "running a, b" in p.line()
    p.finished("a")
    last = out.getvalue().splitlines()[-1]
    assert last.startswith("[1/2 nodes]") and "~10s left" in last and "running b" in last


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
