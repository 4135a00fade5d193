"""results/<profile>/last_run.js (engine/lastrun.py): the last run of a profile as a script a page
opened from disk can load, with each node's manifest facts and its place on the run's timeline."""

from __future__ import annotations

from graftbench.engine import lastrun, schedule


def _doc(toy) -> dict:
    return lastrun.read(toy.root / "results" / "toy" / lastrun.NAME)


def test_a_run_writes_its_nodes_timeline_and_critical_path(toy):
    schedule.run(toy.ws(), ["total"])
    text = (toy.root / "results" / "toy" / lastrun.NAME).read_text()
    assert text.splitlines()[1].startswith(f"window.{lastrun.VARIABLE} = {{") and text.endswith("};\n")
    doc = _doc(toy)
    by = {n["node"]: n for n in doc["nodes"]}
    assert list(by) == ["gen", "square[x=1]", "square[x=2]", "square[x=3]", "total"]  # the DAG's order
    assert doc["run"]["profile"] == "toy" and set(doc["run"]["stages"]) == {"gen", "square", "total", "slow"}
    total = by["total"]
    assert total["outcome"] == "computed" and len(total["key"]) == 64
    assert total["reads"] == ["square[x=1]", "square[x=2]", "square[x=3]"]
    assert set(total["outputs"]) == {"total.txt"}  # declared outputs only (exploratory.txt is not declared)
    assert total["computed"]["pid"] and total["computed"]["peak_rss_mb"] > 0
    assert {n["lane"] for n in doc["nodes"]} == {"worker 1"}  # one worker, in this process
    ends = [(n["start_s"], n["end_s"]) for n in doc["nodes"]]
    assert all(0 <= a <= b for a, b in ends) and all(ends[i][1] <= ends[i + 1][0] for i in range(len(ends) - 1))
    path = doc["timeline"]["critical_path"]
    assert path[0] == "gen" and path[-1] == "total" and len(path) == 3
    assert all(by[label]["critical"] for label in path) and sum(n["critical"] for n in doc["nodes"]) == 3


def test_a_no_op_run_puts_every_node_on_the_reused_lane_with_its_original_cost(toy):
    schedule.run(toy.ws(), ["total"])
    first = {n["node"]: n for n in _doc(toy)["nodes"]}
    schedule.run(toy.ws(), ["total"])
    doc = _doc(toy)
    assert {n["outcome"] for n in doc["nodes"]} == {"cached"}
    assert {n["lane"] for n in doc["nodes"]} == {lastrun.REUSED_LANE} and doc["timeline"]["lanes"] == ["reused"]
    assert all(n["start_s"] == n["end_s"] == 0 for n in doc["nodes"])
    for n in doc["nodes"]:  # the cost as recorded when the node was computed
        assert n["computed"] == first[n["node"]]["computed"] and n["key"] == first[n["node"]]["key"]


def test_a_failed_node_is_listed_with_its_error_and_no_key(toy):
    toy.write("toystages/total.py", "def run(ctx):\n    raise RuntimeError('boom')\n")
    schedule.run(toy.ws(), ["total"])
    total = next(n for n in _doc(toy)["nodes"] if n["node"] == "total")
    assert total["outcome"] == "failed" and total["key"] is None and "boom" in total["error"]


def test_manifests_without_a_worker_are_packed_onto_lanes():
    """Stores written before manifests named the worker process: bars packed as their times allow."""

    def node(label, start, wall, reads=()):
        return {
            "node": label,
            "stage": label[0],
            "outcome": "computed",
            "reads": list(reads),
            "computed": {"started": f"2026-01-01T00:00:{start:02d}+00:00", "wall_s": wall, "host": "h", "pid": None},
        }

    nodes = [node("a", 0, 2.0), node("b", 0, 5.0), node("c", 3, 1.0, ["a"]), node("d", 6, 1.0, ["b", "c"])]
    t0 = lastrun._ts("2026-01-01T00:00:00+00:00")
    timeline = lastrun.lay_out(nodes, t0)
    lanes = {n["node"]: n["lane"] for n in nodes}
    assert lanes["a"] != lanes["b"] and lanes["c"] == lanes["a"] and len(timeline["lanes"]) == 2
    assert timeline["critical_path"] == ["b", "d"] and timeline["span_s"] == 7.0
