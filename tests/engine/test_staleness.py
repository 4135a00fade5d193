"""Cache keys: what changes makes which nodes stale, and why `status` says they are."""

from __future__ import annotations

import graftbench.engine.hashing as hashing


def _run(toy, *stages):
    report = toy.run(list(stages) or None)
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
    toy.write("toystages/total.py", (toy.root / "toystages/total.py").read_text() + "\nEDITED = True\n")
    states = toy.states()
    assert states["total"] == ("stale", "code toystages.total changed")
    assert {k: v[0] for k, v in states.items() if k != "total"} == dict.fromkeys(
        ["gen", "square[x=1]", "square[x=2]", "square[x=3]", "slow"], "fresh"
    )


def test_shared_module_change_stales_every_stage_importing_it(toy):
    _run(toy, "total", "slow")
    toy.write("toystages/common.py", (toy.root / "toystages/common.py").read_text() + "\nEDITED = True\n")
    states = toy.states()
    assert all(v[0] == "stale" for k, v in states.items() if not k.startswith("square")), states
    assert "code toystages.common changed" in states["slow"][1]


def test_comments_docstrings_and_formatting_do_not_stale(toy):
    _run(toy, "total", "slow")
    src = (toy.root / "toystages/total.py").read_text()
    edited = '"""A docstring added."""\n# a comment\n' + src.replace(
        "def run(ctx):", "def run(ctx):  # why\n\n"
    ).replace("sum(vals)", "sum( vals )")
    toy.write("toystages/total.py", edited)
    assert {v[0] for v in toy.states().values()} == {"fresh"}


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
    r = toy.run(["total"], force=True)
    assert r.ran == ["total"]


def _with_settings(toy, record_time: bool = False):
    """square reads an execution setting (square.threads) and notes a volatile fact; its run.json
    lines are collected into values.jsonl."""
    import yaml

    pipe = yaml.safe_load((toy.root / "pipeline.yaml").read_text())
    pipe["settings"] = {
        "square.threads": {"may_change_bits": True, "why": "test"},
        "square.every": {"may_change_bits": False, "why": "test"},
    }
    pipe["stages"]["square"]["outputs"] = ["value.txt", "row.json"]
    pipe["stages"]["square"]["collect"] = ["row.json:rows.jsonl"]
    toy.set_pipeline(pipe)
    prof = toy.profile()
    prof["square"].update(threads=1, every=10)
    toy.set_profile(prof)
    toy.write(
        "toystages/square.py",
        """
        import json
        import time
        from toystages.common import log

        def run(ctx):
            log(ctx)
            n = int((ctx.input("gen") / "n.txt").read_text())
            v = n * ctx.cell["x"] + ctx.cfg.square.offset
            (ctx.out / "value.txt").write_text(str(v))
            (ctx.out / "row.json").write_text(json.dumps({"x": ctx.cell["x"], "value": v}) + "\\n")
            ctx.note(wall_s=time.time(), threads=ctx.cfg.square.threads)
        """,
    )


def test_execution_settings_do_not_change_keys(toy):
    _with_settings(toy)
    _run(toy, "total", "slow")
    prof = toy.profile()
    prof["square"].update(threads=4, every=3)
    toy.set_profile(prof)
    assert {v[0] for v in toy.states().values()} == {"fresh"}
    prof["square"]["offset"] = 1  # a real parameter: exactly square and what follows go stale
    toy.set_profile(prof)
    states = toy.states()
    assert states["gen"][0] == "fresh" and states["slow"][0] == "fresh"
    assert {states[f"square[x={x}]"] for x in (1, 2, 3)} == {("stale", "param square.offset changed")}
    assert states["total"][0] == "stale"


def test_settings_and_notes_go_to_the_manifest_and_the_joined_log(toy):
    import json

    _with_settings(toy)
    ws = toy.ws()
    _run(toy, "total")
    m = ws.store.manifest(ws.store.read_ref("toy", "square", "x=2")["key"])
    assert m.settings == {"square.threads": 1, "square.every": 10}
    assert "threads" not in json.dumps(m.components["params"])
    assert m.execution["notes"]["threads"] == 1
    rows = [json.loads(line) for line in (ws.results_dir / "rows.jsonl").read_text().splitlines()]
    assert [r["x"] for r in rows] == [1, 2, 3]
    assert rows[1]["cache_key"] == m.key and rows[1]["settings"]["square.threads"] == 1
    assert rows[1]["notes"]["square"]["threads"] == 1 and "commit" in rows[1]
    assert json.loads((ws.store.out_dir(m.key) / "row.json").read_text()) == {"x": 2, "value": 22}


def test_a_rerun_reproduces_the_output_digest_and_leaves_downstream_fresh(toy):
    """Volatile facts are notes, not outputs: a forced re-run gives the same bytes, so `total`
    (which reads square's outputs by content) is not re-run."""
    _with_settings(toy)
    ws = toy.ws()
    _run(toy, "total")
    before = ws.store.manifest(ws.store.read_ref("toy", "square", "x=1")["key"])
    r = toy.run(["square"], force=True)
    assert sorted(r.ran) == ["square[x=1]", "square[x=2]", "square[x=3]"]
    after = ws.store.manifest(ws.store.read_ref("toy", "square", "x=1")["key"])
    assert after.outputs == before.outputs and after.execution["notes"] != before.execution["notes"]
    r = _run(toy, "total")
    assert r.ran == [] and "total" in r.reused


def test_verify_flags_a_results_log_that_mixes_bit_changing_settings(toy):
    from graftbench.engine.verify import verify_settings

    _with_settings(toy)
    _run(toy, "total")
    assert {r["status"] for r in verify_settings(toy.ws())} == {"pass"}
    prof = toy.profile()
    prof["square"]["threads"] = 2
    toy.set_profile(prof)
    toy.run(["square"], force=True, only="x=2")
    rows = {r["id"]: r for r in verify_settings(toy.ws())}
    assert rows["settings:rows.jsonl:square.threads"]["status"] == "fail"
    assert "rows mix square.threads = 1, 2" in rows["settings:rows.jsonl:square.threads"]["detail"]
    assert "settings:rows.jsonl:square.every" not in rows  # cannot change the bits: not checked


def test_a_stage_code_digest_covers_both_trees_but_not_the_engine():
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    closure = hashing.module_closure("stages.evaluate", [root / "src", root])
    assert {"stages.evaluate", "stages.train", "graftbench.recipe.evaluate", "graftbench.recipe.train"} <= set(closure)
    assert not any(m.startswith("graftbench.engine") for m in closure)
    assert "stages.stats" not in closure  # another stage's module is not part of this one's key
