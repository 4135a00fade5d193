"""A synthetic suite's generator child that fails: one line, its output kept in a log file, and a
full disk said as the store's, with the bytes the suite needs (issue: 127 lines of a child's
progress bars and traceback for a 4 MB store)."""

from __future__ import annotations

import errno
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from graftbench.data import synthetic
from graftbench.engine.errors import StoreError

ROOT = Path(__file__).resolve().parents[2]


def test_the_child_exits_with_its_no_space_status_on_a_full_disk(monkeypatch, capsys):
    def full(*args):
        raise OSError(errno.ENOSPC, "No space left on device", "/store/x.parquet")

    monkeypatch.setattr(synthetic, "generate", full)
    argv = ["synthetic", "synthetic_spatial", "out", "--episodes", "2", "--length", "5", "6"]
    monkeypatch.setattr(sys, "argv", [*argv, "--image-size", "8", "--seed", "0"])
    with pytest.raises(SystemExit) as exit_:
        synthetic.main()
    assert exit_.value.code == synthetic.NO_SPACE_EXIT
    assert capsys.readouterr().err.strip() == "OSError: No space left on device writing /store/x.parquet"


def test_a_failed_child_is_one_line_and_its_output_a_file(monkeypatch, tmp_path):
    noise = "".join(f"episode {i}: 100%|####|\n" for i in range(120)) + "Traceback ...\nValueError: bad episode\n"

    def child(cmd, **kwargs):
        return subprocess.CompletedProcess(cmd, 1, stdout="", stderr=noise)

    monkeypatch.setattr(synthetic.subprocess, "run", child)
    with pytest.raises(synthetic.GenerationFailed) as failed:
        synthetic.generate_in_subprocess(
            "synthetic_spatial", tmp_path / "out", 2, (5, 6), 8, 0, log_dir=tmp_path / "logs"
        )
    message = str(failed.value)
    assert "\n" not in message and message.startswith("generating synthetic_spatial failed (exit 1): ValueError: bad")
    assert not failed.value.no_space and failed.value.log.parent == tmp_path / "logs"
    assert failed.value.log.read_text() == noise and str(failed.value.log) in message


def test_a_full_store_during_generation_is_a_store_error_with_the_bytes_needed(monkeypatch, tmp_path):
    import stages.fetch as fetch

    def full(name, parent, *args, log_dir=None):
        raise synthetic.GenerationFailed(name, synthetic.NO_SPACE_EXIT, "OSError: No space left", tmp_path / "g.log")

    monkeypatch.setattr(fetch.synthetic, "generate_in_subprocess", full)
    (tmp_path / "out").mkdir()
    ctx = SimpleNamespace(out=tmp_path / "out", store_root=tmp_path / "store")
    params = {"episodes": 2, "length": [5, 6], "image_size": 8, "seed": 0}
    manifest = ROOT / "data_hashes" / "synthetic_spatial.json"
    with pytest.raises(StoreError) as err:
        fetch._synthetic(ctx, "spatial", "synthetic_spatial", params, manifest)
    line = str(err.value)
    needed = sum(f["size"] for f in __import__("json").loads(manifest.read_text())["files"].values())
    assert "\n" not in line and line.startswith(f"{tmp_path / 'store'}: no space left generating synthetic_spatial")
    assert f"({needed / 1e6:.1f} MB needed, " in line and "g.log" in line and "point --store" in line
    assert err.value.exit_code == 4
