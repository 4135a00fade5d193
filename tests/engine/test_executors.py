"""The local executor with several workers: spawned processes, same keys, same results."""

from __future__ import annotations

import os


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
            (ctx.out / "value.txt").write_text(str(n * ctx.cell["x"] + ctx.p("square.offset")))
        """,
    )
    ws = toy.ws()
    report = ws.run(["total"], workers=2)
    assert not report.failed and sorted(report.ran) == ["gen", "square[x=1]", "square[x=2]", "square[x=3]", "total"]
    pids = {line.split()[1] for line in (toy.root / "pids.log").read_text().splitlines()}
    assert str(os.getpid()) not in pids and 1 <= len(pids) <= 2  # the cells ran in the workers
    parallel_total = (ws.store.out_dir(ws.store.read_ref("toy", "total", "_")["key"]) / "total.txt").read_text()

    sequential = toy.ws()
    assert sequential.run(["total"], workers=1).reused  # same keys: nothing to redo
    report = sequential.run(["total"], force=True, workers=1)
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
    report = toy.ws().run(["square"], workers=2)
    assert list(report.failed) == ["square[x=2]"] and "always fails" in report.failed["square[x=2]"]
    assert sorted(report.ran) == ["gen", "square[x=1]", "square[x=3]"]
