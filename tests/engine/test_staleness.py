"""Cache keys: what changes makes which nodes stale, and why `status` says they are."""
from __future__ import annotations

import graftbench.engine.hashing as hashing


def _run(toy, *stages):
    report = toy.ws().run(list(stages) or None)
    assert not report.failed, report.failed
    return report


def test_first_run_runs_everything_second_run_nothing(toy):
    r1 = _run(toy, "total")
    assert sorted(r1.ran) == ["gen", "square[x=1]", "square[x=2]", "square[x=3]", "total"]
    r2 = _run(toy, "total")
    assert r2.ran == [] and len(r2.reused) == 5
    assert toy.executions().count("gen") == 1
    assert (toy.ws().results_dir / "total.txt").read_text() == str((10 + 1) * 6)


def test_param_change_makes_only_that_stage_and_downstream_stale(toy):
    _run(toy, "total", "slow")
    prof = toy.profile()
    prof["total"]["scale"] = 2
    toy.set_profile(prof)
    states = toy.states()
    assert states["gen"][0] == "fresh"
    assert all(states[f"square[x={x}]"][0] == "fresh" for x in (1, 2, 3))
    assert states["total"] == ("stale", "param total.scale changed")
    assert states["slow"][0] == "fresh"

    prof["gen"]["n"] = 11
    toy.set_profile(prof)
    states = toy.states()
    assert states["gen"] == ("stale", "param gen.n changed")
    assert states["square[x=2]"][0] == "stale" and "upstream gen" in states["square[x=2]"][1]
    assert states["slow"][0] == "fresh"
    r = _run(toy, "total")
    assert "gen" in r.ran and "total" in r.ran


def test_declared_file_change_is_named(toy):
    _run(toy, "gen")
    toy.write("inputs/a.txt", "5")
    assert toy.states()["gen"] == ("stale", "file inputs/a.txt changed")
    toy.write("inputs/b.txt", "1")
    assert "file inputs/b.txt added" in toy.states()["gen"][1]


def test_code_change_in_one_module_stales_only_its_stages(toy):
    _run(toy, "total", "slow")
    toy.write("toystages/total.py", (toy.root / "toystages/total.py").read_text() + "\n# edited\n")
    states = toy.states()
    assert states["total"] == ("stale", "code toystages.total changed")
    assert {k: v[0] for k, v in states.items() if k != "total"} == dict.fromkeys(
        ["gen", "square[x=1]", "square[x=2]", "square[x=3]", "slow"], "fresh")


def test_shared_module_change_stales_every_stage_importing_it(toy):
    _run(toy, "total", "slow")
    toy.write("toystages/common.py", (toy.root / "toystages/common.py").read_text() + "\n# edited\n")
    states = toy.states()
    assert all(v[0] == "stale" for k, v in states.items() if not k.startswith("square")), states
    assert "code toystages.common changed" in states["slow"][1]


def test_identical_upstream_output_keeps_downstream_fresh(toy):
    """Inputs enter the key by content: re-running gen to the same bytes changes nothing below."""
    _run(toy, "total")
    prof = toy.profile()
    prof["gen"]["n"] = 9
    toy.write("inputs/a.txt", "2")  # 9 + 2 == 10 + 1: same n.txt
    toy.set_profile(prof)
    r = _run(toy, "total")
    assert r.ran == ["gen"] and "total" in r.reused


def test_noop_run_reads_no_file_content(toy, monkeypatch):
    _run(toy, "total", "slow")
    calls = []
    real = hashing.sha256_file
    monkeypatch.setattr(hashing, "sha256_file", lambda p: calls.append(p) or real(p))
    r = _run(toy, "total", "slow")
    assert r.ran == []
    hashed = [p for p in calls if "toystages" not in str(p)]  # source files are read for code digests
    assert hashed == [], hashed


def test_force_reruns_only_the_named_stage(toy):
    _run(toy, "total")
    r = toy.ws().run(["total"], force=True)
    assert r.ran == ["total"]
