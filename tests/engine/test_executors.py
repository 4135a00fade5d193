"""The local executor with several workers: spawned processes, same keys, same results."""

from __future__ import annotations

import os

from graftbench.engine import schedule


def test_local_workers_run_cells_in_other_processes_with_the_same_results(toy):
    toy.write(
        "toystages/square.py",
        """
        import os
        from toystages.common import log

        def run(ctx):
            log(ctx)
            with open(ctx.root / "pids.log", "a") as f:
                f.write(f"{ctx.cell_id} {os.getpid()}\\n")
            n = int((ctx.input("gen") / "n.txt").read_text())
            (ctx.out / "value.txt").write_text(str(n * ctx.cell["x"] + ctx.cfg.square.offset))
        """,
    )
    ws = toy.ws()
    report = schedule.run(ws, ["total"], workers=2)
    assert not report.failed and sorted(report.ran) == ["gen", "square[x=1]", "square[x=2]", "square[x=3]", "total"]
    pids = {line.split()[1] for line in (toy.root / "pids.log").read_text().splitlines()}
    assert str(os.getpid()) not in pids and 1 <= len(pids) <= 2  # the cells ran in the workers
    parallel_total = (ws.store.out_dir(ws.store.read_ref("toy", "total", "_")["key"]) / "total.txt").read_text()

    sequential = toy.ws()
    assert schedule.run(sequential, ["total"], workers=1).reused  # same keys: nothing to redo
    report = schedule.run(sequential, ["total"], force=True, workers=1)
    assert "square[x=2]" not in report.ran  # --force re-runs the named stage only
    assert (ws.store.out_dir(ws.store.read_ref("toy", "total", "_")["key"]) / "total.txt").read_text() == parallel_total


def test_a_failing_worker_cell_is_reported_by_name_and_the_others_finish(toy):
    toy.write(
        "toystages/square.py",
        """
        def run(ctx):
            if ctx.cell["x"] == 2:
                raise RuntimeError("cell x=2 always fails")
            n = int((ctx.input("gen") / "n.txt").read_text())
            (ctx.out / "value.txt").write_text(str(n * ctx.cell["x"]))
        """,
    )
    report = toy.run(["square"], workers=2)
    assert list(report.failed) == ["square[x=2]"] and "always fails" in report.failed["square[x=2]"]
    assert sorted(report.ran) == ["gen", "square[x=1]", "square[x=3]"]


def test_ready_nodes_run_across_stages_longest_path_first(toy):
    """A node starts once its own inputs settle, not when its whole upstream stage has: here the
    cell with the longest expected path (cube[x=2], per its stage's `estimate`) goes first."""
    pipeline = toy.root / "pipeline.yaml"
    data = __import__("yaml").safe_load(pipeline.read_text())
    data["stages"]["cube"] = {
        "entry": "toystages.cube:run",
        "needs": ["square"],
        "matrix": "xs",
        "estimate": "toystages.cube:estimate",
        "outputs": ["value.txt"],
    }
    toy.set_pipeline(data)
    toy.write(
        "toystages/cube.py",
        """
        from toystages.common import log

        def estimate(cell, params):
            return 1000.0 if cell["x"] == 2 else 1.0

        def run(ctx):
            log(ctx)
            v = int((ctx.input("square") / "value.txt").read_text())
            (ctx.out / "value.txt").write_text(str(v * ctx.cell["x"]))
        """,
    )
    report = toy.run(["cube", "slow"], workers=1)
    assert not report.failed
    ran = toy.executions()
    assert ran[:3] == ["gen", "square[x=2]", "cube[x=2]"], ran  # before square[x=1] and [x=3]
    assert ran.index("cube[x=2]") < ran.index("square[x=1]") and "slow" in ran
    order = ["gen", "square[x=1]", "square[x=2]", "square[x=3]", "cube[x=1]", "cube[x=2]", "cube[x=3]", "slow"]
    assert report.ran == order  # the run record keeps the DAG's order
