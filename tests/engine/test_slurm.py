"""The SLURM executor against a real single-node SLURM (munge, slurmdbd, slurmctld, slurmd)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.conftest import ROOT, SMOKE_CELLS


def test_matrix_cells_run_as_array_jobs_and_a_failing_cell_is_retried_once(toy, slurm, capsys):
    toy.write(
        "toystages/square.py",
        """
        from toystages.common import log

        def run(ctx):
            log(ctx)
            if ctx.cell["x"] == 2:
                raise RuntimeError("cell x=2 always fails")
            n = int((ctx.input("gen") / "n.txt").read_text())
            (ctx.out / "value.txt").write_text(str(n * ctx.cell["x"]))
        """,
    )
    report = toy.run(["square"], executor="slurm")
    err = capsys.readouterr().err
    assert sorted(report.ran) == ["gen", "square[x=1]", "square[x=3]"]
    assert list(report.failed) == ["square[x=2]"] and "always fails" in report.failed["square[x=2]"]
    assert "attempt 2" in err and err.count("submitted") == 3  # gen; the 3 cells; the retry of one
    assert "[4/4 nodes]" in err  # the progress line counts SLURM jobs as they end (the failed cell too)
    assert toy.executions().count("square[x=2]") == 2 and toy.executions().count("square[x=1]") == 1
    ids = subprocess.run(
        ["sacct", "-n", "-X", "-o", "JobID,State", "--parsable2"], capture_output=True, text=True
    ).stdout
    assert "COMPLETED" in ids and "FAILED" in ids


@pytest.mark.slow  # a real smoke cell through sbatch: minutes (`make test-slow`, CI runs it)
def test_a_smoke_cell_on_slurm(evaluated, slurm, tmp_path):
    """A real training cell, submitted by the CLI; the job publishes into the shared store."""
    cell = SMOKE_CELLS["smolvla"].replace("seed=42", "seed=43")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "graftbench.cli",
            "run",
            "train",
            "--executor",
            "slurm",
            "--only",
            cell,
            "--store",
            str(evaluated.store.root),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr
    assert "submitted 1 job(s) to SLURM" in proc.stderr
    ref = evaluated.store.read_ref("smoke", "train", cell)
    manifest = evaluated.store.manifest(ref["key"])
    assert manifest.cell["seed"] == 43
    assert json.loads((evaluated.store.out_dir(ref["key"]) / "train.json").read_text())[
        "steps"
    ] == evaluated.profile.get("train.steps")
    assert evaluated.store.verify(ref["key"], deep=True)[0]
