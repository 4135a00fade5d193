"""The store: corrupted artifacts are caught and recomputed, killed stages publish nothing,
two processes never corrupt each other."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from graftbench.engine import schedule


def _object_dirs(toy):
    return sorted(p.name for p in (toy.store / "objects").iterdir()) if (toy.store / "objects").exists() else []


def test_edited_artifact_is_reported_and_recomputed(toy):
    ws = toy.ws()
    schedule.run(ws, ["gen"])
    key = ws.store.read_ref("toy", "gen", None)["key"]
    out = ws.store.out_dir(key) / "n.txt"
    out.write_text("999")
    states = toy.states()
    assert states["gen"][0] == "corrupt" and "content changed ['n.txt']" in states["gen"][1]
    report = toy.run(["gen"])
    assert report.corrupt == ["gen"] and report.ran == ["gen"]
    assert out.read_text() == "11"
    assert toy.states()["gen"][0] == "fresh"


def test_truncated_and_extra_files_are_caught(toy):
    ws = toy.ws()
    schedule.run(ws, ["gen"])
    key = ws.store.read_ref("toy", "gen", None)["key"]
    (ws.store.out_dir(key) / "n.txt").write_text("")
    assert toy.states()["gen"][0] == "corrupt"
    toy.run(["gen"])
    (ws.store.out_dir(key) / "stray.bin").write_bytes(b"x")
    state, reason = toy.states()["gen"]
    assert state == "corrupt" and "unexpected ['stray.bin']" in reason


def test_deep_verify_catches_an_edit_that_kept_size_and_mtime(toy):
    """The memo trusts (size, mtime, inode); `graftbench verify` re-hashes everything."""
    ws = toy.ws()
    schedule.run(ws, ["gen"])
    key = ws.store.read_ref("toy", "gen", None)["key"]
    path = ws.store.out_dir(key) / "n.txt"
    st = path.stat()
    path.write_text("12")  # same size as "11"
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    proc = toy.cli("verify", "--only", "artifacts", "--json")
    assert proc.returncode == 1
    rows = {r["id"]: r for r in json.loads(proc.stdout)}
    assert rows["artifact:gen"]["status"] == "fail" and "content changed" in rows["artifact:gen"]["recomputed"]


def test_killed_stage_publishes_nothing_and_the_rerun_completes(toy):
    prof = toy.profile()
    prof["slow"]["seconds"] = 30
    toy.set_profile(prof)
    env = dict(os.environ, PYTHONPATH=str(toy.root))
    proc = subprocess.Popen(
        [sys.executable, "-m", "graftbench.cli", "run", "slow", "--profile", "toy", "--store", str(toy.store)],
        cwd=toy.root,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 60
    while time.time() < deadline and not list((toy.store / "tmp").glob("*/out/partial.txt")):
        time.sleep(0.1)
    assert list((toy.store / "tmp").glob("*/out/partial.txt")), "stage never started"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert _object_dirs(toy) == []
    assert toy.states()["slow"][0] == "missing"
    prof["slow"]["seconds"] = 0
    toy.set_profile(prof)
    report = toy.run(["slow"])
    assert report.ran == ["slow"]
    assert list((toy.store / "tmp").iterdir()) == []  # the dead run's work folder was cleaned up


def test_two_concurrent_processes_run_a_node_once(toy):
    prof = toy.profile()
    prof["slow"]["seconds"] = 2
    toy.set_profile(prof)
    env = dict(os.environ, PYTHONPATH=str(toy.root))
    cmd = [sys.executable, "-m", "graftbench.cli", "run", "slow", "--profile", "toy", "--store", str(toy.store)]
    procs = [
        subprocess.Popen(cmd, cwd=toy.root, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=120) for p in procs]
    for _, err in outs:
        print(err)  # shown in full if the assertion below fails
    assert [p.returncode for p in procs] == [0, 0]
    assert toy.executions() == ["slow"]
    assert len(_object_dirs(toy)) == 1
    assert any("published meanwhile by another process" in err for _, err in outs)
    assert toy.states()["slow"][0] == "fresh"


def test_failing_stage_publishes_nothing_and_is_reported(toy):
    toy.write(
        "toystages/slow.py", "def run(ctx):\n    (ctx.out / 'done.txt').write_text('x')\n    raise ValueError('boom')\n"
    )
    proc = toy.cli("run", "slow")
    assert proc.returncode == 1
    assert "stage slow failed: ValueError: boom" in proc.stderr
    assert _object_dirs(toy) == []


def test_missing_declared_output_fails_the_stage(toy):
    toy.write("toystages/slow.py", "def run(ctx):\n    pass\n")
    proc = toy.cli("run", "slow")
    assert proc.returncode == 1 and "declared outputs not written: ['done.txt']" in proc.stderr


@pytest.mark.parametrize("what", ["manifest", "stamps"])
def test_manifest_records_provenance(toy, what):
    ws = toy.ws()
    schedule.run(ws, ["total"])
    m = ws.store.manifest(ws.store.read_ref("toy", "total", None)["key"])
    if what == "manifest":
        assert m.format == 2
        assert set(m.components) == {
            "stage",
            "cell",
            "params",
            "registry",
            "files",
            "code",
            "inputs",
            "freeze",
            "exploratory",
        }
        assert set(m.components["inputs"]["square"]) == {"x=1", "x=2", "x=3"}
        assert m.outputs.keys() == {"total.txt", "exploratory.txt"}
    else:
        assert m.freeze_digest == ws.freeze_digest and m.profile == "toy"
        assert "python" in m.environment
        assert {"commit", "describe", "dirty"} <= set(m.git)
        ex = m.execution
        assert ex["started"] <= ex["ended"] and ex["host"]["hostname"] and ex["wall_s"] >= 0 and ex["peak_rss_mb"] > 0


def test_a_store_of_another_manifest_format_is_one_clear_error(toy):
    ws = toy.ws()
    schedule.run(ws, ["gen"])
    path = ws.store.object_dir(ws.store.read_ref("toy", "gen", None)["key"]) / "manifest.json"
    data = json.loads(path.read_text())
    data["format"] = 1
    path.write_text(json.dumps(data))
    proc = toy.cli("status")
    assert proc.returncode == 4 and "written by manifest format 1; this graftbench reads format 2" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_ctrl_c_during_a_node_says_where_and_that_a_rerun_resumes(toy):
    import signal
    import subprocess
    import sys
    import time

    prof = toy.profile()
    prof["slow"]["seconds"] = 30.0
    toy.set_profile(prof)
    env = dict(__import__("os").environ, PYTHONPATH=str(toy.root))
    # a suite started in the background (`pytest &` with no job control) inherits SIGINT ignored,
    # and Python then installs no KeyboardInterrupt handler: the child installs it first, as a
    # run started from a terminal has it
    ctrl_c = (
        "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "sys.argv[0] = 'graftbench'; runpy.run_module('graftbench.cli', run_name='__main__')"
    )
    cmd = [
        sys.executable,
        "-c",
        ctrl_c,
        "run",
        "slow",
        "--profile",
        "toy",
        "--store",
        str(toy.store),
        "--results",
        str(toy.root / "results"),
    ]
    proc = subprocess.Popen(cmd, cwd=toy.root, env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while "slow" not in toy.executions() and time.time() < deadline:
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130, err
    assert "interrupted during slow: nothing of it was published" in err and "resumes" in err
    assert "Traceback" not in err
    assert toy.states()["slow"][0] == "missing"


def test_a_full_disk_during_a_node_is_one_line_and_publishes_nothing(toy):
    toy.write(
        "toystages/slow.py",
        """
        import errno

        def run(ctx):
            raise OSError(errno.ENOSPC, "No space left on device", str(ctx.out / "done.txt"))
        """,
    )
    proc = toy.cli("run", "slow")
    assert proc.returncode == 4 and "No space left on device; nothing of this node was published" in proc.stderr
    assert "Traceback" not in proc.stderr and toy.states()["slow"][0] == "missing"


def test_clean_tmp_keeps_the_work_folder_of_a_held_key_and_removes_a_dead_ones(tmp_path):
    """The per-key lock (filelock) tells a live writer from a dead one: a held key's work folder stays."""
    from graftbench.engine.store import Store

    store = Store(tmp_path / "store")
    live, dead = store.new_workdir("k1"), store.new_workdir("k2")
    with store.lock("k1"):
        assert store.clean_tmp() == 1
        assert live.is_dir() and not dead.exists()
    assert store.clean_tmp() == 1 and not live.exists()
