"""Matrix cells: --only, the freeze list and --exploratory labelling."""

from __future__ import annotations

import json

import pytest
import yaml

from graftbench.engine import schedule
from graftbench.engine.errors import FreezeViolation
from graftbench.engine.freeze import load_freeze
from graftbench.engine.matrix import expand, matches, parse_only


def test_only_runs_just_the_matching_cells(toy):
    report = toy.run(["square"], only="x=2")
    assert report.ran == ["gen", "square[x=2]"]
    assert toy.executions() == ["gen", "square[x=2]"]
    report = toy.run(["square"], only="x=1|3")
    assert sorted(report.ran) == ["square[x=1]", "square[x=3]"]


def test_only_selectors_separated_by_semicolons_pick_whole_cells():
    only = parse_only("backbone=smolvla,suite=spatial;backbone=pi05,suite=object")
    picked = [
        (b, s)
        for b in ("smolvla", "pi05")
        for s in ("spatial", "object")
        if matches({"backbone": b, "suite": s, "seed": 42}, only)
    ]
    assert picked == [("smolvla", "spatial"), ("pi05", "object")]  # not the 4 of backbone=a|b,suite=c|d
    assert matches({"suite": "object"}, only)  # a cell without the backbone axis serves both


def test_only_checks_every_selector(toy):
    proc = toy.cli("run", "square", "--only", "x=1;x=9")
    assert proc.returncode == 2 and "--only: x=9: no matrix cell has this value" in proc.stderr


def test_only_with_an_unknown_axis_is_an_error(toy):
    proc = toy.cli("run", "square", "--only", "y=1")
    assert proc.returncode == 2 and "--only: y: no matrix cell has this axis" in proc.stderr


def test_downstream_of_a_partial_matrix_waits(toy):
    report = toy.run(["total"], only="x=1")
    assert "total" in report.skipped


def _study_toy(toy, block):
    pipe = json.loads(json.dumps(toy.root.joinpath("pipeline.yaml").read_text()))  # keep yaml text
    prof = toy.profile()
    prof["matrix"]["xs"] = [block]
    toy.set_profile(prof)
    return pipe


def test_cell_outside_freeze_is_refused(toy):
    _study_toy(toy, {"design": "D1", "method": ["e1", "e3"]})
    proc = toy.cli("run", "total")
    assert proc.returncode == 3
    assert "method=e3 is not pre-registered" in proc.stderr and "--exploratory" in proc.stderr
    assert toy.executions() == []


def test_exploratory_cells_are_labelled_downstream(toy):
    _study_toy(toy, {"design": "D1", "method": ["e1", "e3"], "trial": [1]})
    ws = toy.ws(exploratory=True)
    report = schedule.run(ws, ["total"])
    assert not report.failed
    flags = {n.cell_id: n.exploratory for n in ws.nodes["square"]}
    assert flags == {
        "machine=m1,dataset=d1,method=e1,trial=1,design=D1": False,
        "machine=m1,dataset=d1,method=e3,trial=1,design=D1": True,
    }
    total = ws.store.manifest(ws.store.read_ref("toy", "total", None)["key"])
    assert total.exploratory is True
    assert (ws.store.out_dir(total.key) / "exploratory.txt").read_text() == "True"
    ok_cell = ws.store.manifest(
        ws.store.read_ref("toy", "square", "machine=m1,dataset=d1,method=e1,trial=1,design=D1")["key"]
    )
    assert ok_cell.exploratory is False


def test_a_profile_that_declares_itself_exploratory_runs_without_the_flag(toy):
    """`exploratory: <reason>` in the profile (the calibration profile's ladder): cells outside the
    freeze list run, labelled, with no --exploratory; an empty reason is refused by type."""
    _study_toy(toy, {"design": "D1", "method": ["e3"], "trial": [1]})
    prof = toy.profile()
    prof["exploratory"] = "a ladder outside the registered methods"
    toy.set_profile(prof)
    proc = toy.cli("run", "total")
    assert proc.returncode == 0, proc.stderr
    ws = toy.ws()
    assert ws.exploratory
    total = ws.store.manifest(ws.store.read_ref("toy", "total", None)["key"])
    assert total.exploratory is True
    prof["exploratory"] = ["not", "a reason"]
    toy.set_profile(prof)
    proc = toy.cli("run", "total")
    assert proc.returncode != 0 and "exploratory" in proc.stderr and "Traceback" not in proc.stderr


def test_registered_defaults_and_additions_follow_the_freeze_list(tmp_path):
    freeze = tmp_path / "freeze.yaml"
    freeze.write_text("""
axes: {site: [b1, b2], task: [s], model: [e1, e2, e3], rep: [42, 43]}
registered_by: arm
default: {arm: A}
protocols: {A: {}, ctl: {model: [e1], rep: [42], site: [b1]}}
additions:
  - {axis: rep, values: [44], where: {model: [e1], arm: [A]}, added_after_freeze: true}
""")
    f = load_freeze(freeze)
    cells = [c for c, _ in expand([{"arm": "A"}], f, "p.yaml", "m", False)]
    assert len(cells) == 2 * (3 + 2 + 2)  # e1 gains the added rep, e2/e3 do not
    assert {c["rep"] for c in cells if c["model"] == "e1"} == {42, 43, 44}
    ctl = [c for c, _ in expand([{"arm": "ctl"}], f, "p.yaml", "m", False)]
    assert ctl == [{"site": "b1", "task": "s", "model": "e1", "rep": 42, "arm": "ctl"}]
    with pytest.raises(FreezeViolation):
        expand([{"arm": "ctl", "rep": 43}], f, "p.yaml", "m", False)
    assert expand([{"arm": "ctl", "rep": 43}], f, "p.yaml", "m", True)[0][1] is True
    with pytest.raises(FreezeViolation):  # the added value outside its `where`
        expand([{"arm": "A", "model": "e2", "rep": 44}], f, "p.yaml", "m", False)


def test_an_addition_may_only_depend_on_earlier_axes(tmp_path):
    from graftbench.engine.errors import ConfigError

    freeze = tmp_path / "freeze.yaml"
    freeze.write_text("""
axes: {rep: [1], model: [e1]}
registered_by: arm
default: {arm: A}
protocols: {A: {}}
additions: [{axis: rep, values: [2], where: {model: [e1]}}]
""")
    with pytest.raises(ConfigError, match="additions\\[0\\].where.model"):
        load_freeze(freeze)


def test_the_study_matrix_has_the_papers_70_runs():
    from pathlib import Path

    from graftbench.engine.workspace import Workspace

    root = Path(__file__).resolve().parents[2]
    for profile in ("smoke", "paper"):
        cells = [n.axes for n in Workspace(root, profile, store_root=Path("/tmp/unused-store")).nodes["train"]]
        by = {}
        for c in cells:
            by[c["protocol"]] = by.get(c["protocol"], 0) + 1
        assert by == {
            "P1": 40,
            "native": 8,
            "native_through_interface": 4,
            "zero_image": 4,
            "shuffled_image": 4,
            "P2": 4,
            "avgpool_ablation": 2,
            "attnpool": 2,
            "perceiver": 2,
        }
        assert sum(1 for c in cells if c["protocol"] == "P1" and c["seed"] == 44) == 8


def test_collected_results_are_not_clobbered_by_a_run_of_other_stages(toy):
    pipe = yaml.safe_load((toy.root / "pipeline.yaml").read_text())
    pipe["stages"]["square"]["collect"] = ["value.txt:values.jsonl"]
    toy.set_pipeline(pipe)
    toy.run(["square"])
    view = toy.ws().results_dir / "values.jsonl"
    assert sorted(view.read_text().split()) == ["11", "22", "33"]
    toy.run(["gen"])
    assert sorted(view.read_text().split()) == ["11", "22", "33"]
    toy.run(["square"], only="x=2")  # unselected cells are still fresh: still in the view
    assert sorted(view.read_text().split()) == ["11", "22", "33"]
