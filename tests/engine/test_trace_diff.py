"""`graftbench trace` and `graftbench diff` on the toy pipeline (from manifests and run records)."""

from __future__ import annotations

import json
import shutil

from graftbench.engine import schedule


def test_trace_reports_every_node_of_the_last_run_with_its_cost(toy):
    toy.run(["total"])
    proc = toy.cli("trace", "--json", check=True)
    result = json.loads(proc.stdout)
    by = {r["node"]: r for r in result["nodes"]}
    assert set(by) == {"gen", "square[x=1]", "square[x=2]", "square[x=3]", "total"}
    assert {r["outcome"] for r in by.values()} == {"computed"}
    assert all(r["wall_s"] is not None and r["peak_rss_mb"] > 0 for r in by.values())
    assert result["stages"]["square"]["nodes"] == 3 and result["total"]["computed"] == 5
    toy.run(["total"])  # a no-op: the next trace shows every node cached, with its original cost
    again = json.loads(toy.cli("trace", "--json", check=True).stdout)
    assert {r["outcome"] for r in again["nodes"]} == {"cached"}
    assert again["total"]["computed_wall_s"] == 0 and again["total"]["wall_s"] == result["total"]["wall_s"]
    csv = toy.cli("trace", "--csv", check=True).stdout.splitlines()
    assert csv[0].startswith("node,stage,cell_id,outcome") and len(csv) == 6
    assert "TOTAL" in toy.cli("trace", check=True).stdout


def test_trace_lists_failed_nodes_apart(toy):
    toy.write("toystages/total.py", "def run(ctx):\n    raise RuntimeError('boom')\n")
    toy.run(["total"])
    result = json.loads(toy.cli("trace", "--json", check=True).stdout)
    assert [r["node"] for r in result["failed"]] == ["total"] and "boom" in result["failed"][0]["error"]


def test_trace_without_a_run_is_one_line(toy):
    proc = toy.cli("trace")
    assert proc.returncode == 2 and "no run of profile 'toy'" in proc.stderr and "Traceback" not in proc.stderr


def test_diff_of_two_stores_names_the_changed_param_and_code(toy):
    toy.run(["total"])
    other = toy.root / "store-b"
    shutil.copytree(toy.store, other)
    prof = toy.profile()
    prof["total"]["scale"] = 3
    toy.set_profile(prof)
    from graftbench.engine.workspace import Workspace

    schedule.run(Workspace(toy.root, "toy", other), ["total"])
    proc = toy.cli("diff", str(toy.store), str(other), "--json", check=True)
    rows = {r["node"]: r for r in json.loads(proc.stdout)["nodes"]}
    assert rows["gen"]["changes"] == [] and rows["gen"]["same_key"]
    assert rows["total"]["changes"] == [{"kind": "params", "name": "total.scale", "old": 1, "new": 3}]
    text = toy.cli("diff", str(toy.store), str(other), check=True).stdout
    assert "total: params total.scale: 1 -> 3" in text


def test_diff_of_two_profiles_and_two_results_logs(toy):
    prof = toy.profile()
    prof["name"] = "toy2"
    prof["square"]["offset"] = 5
    (toy.root / "profiles" / "toy2.yaml").write_text(json.dumps(prof))
    proc = toy.cli("diff", "toy", "toy2", "--json", check=True)
    rows = {r["node"]: r for r in json.loads(proc.stdout)["nodes"]}
    assert rows["square[x=1]"]["changes"][0]["name"] == "square.offset" and rows["gen"]["changes"] == []
    a, b = toy.root / "a.jsonl", toy.root / "b.jsonl"
    a.write_text('{"design": "D1", "method": "e1", "val_mse": 0.5}\n')
    b.write_text('{"design": "D1", "method": "e1", "val_mse": 0.25}\n')
    rows = json.loads(toy.cli("diff", str(a), str(b), "--json", check=True).stdout)["nodes"]
    assert rows == [{"cell": "method=e1,design=D1", "metrics": {"val_mse": {"a": 0.5, "b": 0.25, "delta": -0.25}}}]


def test_environment_stamp_and_mixed_environments_are_flagged(toy, tmp_path):
    import torch  # noqa: F401  (the torch block is stamped only where a stage imported torch)

    from graftbench.engine.stamp import environment_stamp
    from graftbench.engine.verify import verify_settings

    (toy.root / "uv.lock").write_text("lock")
    env = environment_stamp(toy.root, ("numpy",))
    assert env["uv_lock_sha256"] and env["libraries"]["numpy"] and env["torch"]["version"]
    assert set(env["determinism"]) >= {"deterministic_algorithms", "cudnn_benchmark"}
    pipe = __import__("yaml").safe_load((toy.root / "pipeline.yaml").read_text())
    pipe["stages"]["square"]["collect"] = ["value.txt:rows.jsonl"]
    toy.set_pipeline(pipe)
    ws = toy.ws()
    ws.results_dir.mkdir(parents=True, exist_ok=True)
    (ws.results_dir / "rows.jsonl").write_text('{"environment_digest": "aaa"}\n{"environment_digest": "bbb"}\n')
    rows = {r["id"]: r for r in verify_settings(ws)}
    assert (
        rows["environment:rows.jsonl"]["status"] == "fail"
        and "2 environments" in rows["environment:rows.jsonl"]["detail"]
    )


def _released_toy(toy):
    import yaml

    pipe = yaml.safe_load((toy.root / "pipeline.yaml").read_text())
    pipe["release"] = {"stages": ["square"]}
    toy.set_pipeline(pipe)


def test_export_then_run_with_the_bundle_reproduces_downstream_without_recomputing(toy, tmp_path):
    _released_toy(toy)
    toy.run(["total"])
    original = (toy.ws().results_dir / "total.txt").read_text()
    bundle = tmp_path / "bundle"
    toy.cli("export", str(bundle), check=True)
    index = json.loads((bundle / "graftbench-bundle.json").read_text())
    assert sorted(index["nodes"]) == ["square[x=1]", "square[x=2]", "square[x=3]"]
    # a reviewer: an empty store, the bundle instead of the square stage
    shutil.rmtree(toy.store)
    (toy.root / "exec.log").unlink()
    report = json.loads(toy.cli("run", "total", "--heads", str(bundle), "--json", check=True).stdout)
    assert sorted(report["imported"]) == ["square[x=1]", "square[x=2]", "square[x=3]"]
    assert toy.executions() == ["gen", "total"]  # square was not computed
    assert (toy.ws().results_dir / "total.txt").read_text() == original
    ws = toy.ws()
    total = ws.store.manifest(ws.store.read_ref("toy", "total", None)["key"])
    assert total.components["from_release"] is True


def test_a_bundle_made_differently_or_tampered_with_is_refused(toy, tmp_path):
    _released_toy(toy)
    toy.run(["total"])
    bundle = tmp_path / "bundle"
    toy.cli("export", str(bundle), check=True)
    prof = toy.profile()
    prof["square"]["offset"] = 7
    toy.set_profile(prof)
    proc = toy.cli("run", "total", "--heads", str(bundle))
    assert proc.returncode == 2 and "params square.offset: bundle 0, here 7" in proc.stderr
    prof["square"]["offset"] = 0
    toy.set_profile(prof)
    shutil.rmtree(toy.store)
    (bundle / "nodes" / "square" / "x=2" / "value.txt").write_text("999")
    proc = toy.cli("run", "total", "--heads", str(bundle))
    assert proc.returncode == 2 and "value.txt: sha256" in proc.stderr and "Traceback" not in proc.stderr
