"""Matrix cells: --only, the freeze list and --exploratory labelling."""
from __future__ import annotations

import json

import pytest
import yaml

from graftbench.engine.config import load_freeze
from graftbench.engine.errors import FreezeViolation
from graftbench.engine.matrix import expand


def test_only_runs_just_the_matching_cells(toy):
    report = toy.ws().run(["square"], only="x=2")
    assert report.ran == ["gen", "square[x=2]"]
    assert toy.executions() == ["gen", "square[x=2]"]
    report = toy.ws().run(["square"], only="x=1|3")
    assert sorted(report.ran) == ["square[x=1]", "square[x=3]"]


def test_only_with_an_unknown_axis_is_an_error(toy):
    proc = toy.cli("run", "square", "--only", "y=1")
    assert proc.returncode == 2 and "--only: y: no matrix cell has this axis" in proc.stderr


def test_downstream_of_a_partial_matrix_waits(toy):
    report = toy.ws().run(["total"], only="x=1")
    assert "total" in report.skipped


def _study_toy(toy, block):
    pipe = json.loads(json.dumps(toy.root.joinpath("pipeline.yaml").read_text()))  # keep yaml text
    prof = toy.profile()
    prof["matrix"]["xs"] = [block]
    toy.set_profile(prof)
    return pipe


def test_cell_outside_freeze_is_refused(toy):
    _study_toy(toy, {"protocol": "P1", "encoder": ["e1", "e3"]})
    proc = toy.cli("run", "total")
    assert proc.returncode == 3
    assert "encoder=e3 is not pre-registered" in proc.stderr and "--exploratory" in proc.stderr
    assert toy.executions() == []


def test_exploratory_cells_are_labelled_downstream(toy):
    _study_toy(toy, {"protocol": "P1", "encoder": ["e1", "e3"], "seed": [1]})
    ws = toy.ws(exploratory=True)
    report = ws.run(["total"])
    assert not report.failed
    flags = {n.cell_id: n.exploratory for n in ws.nodes["square"]}
    assert flags == {"backbone=bb,suite=s1,encoder=e1,seed=1,protocol=P1": False,
                     "backbone=bb,suite=s1,encoder=e3,seed=1,protocol=P1": True}
    total = ws.store.manifest(ws.store.read_ref("toy", "total", None)["key"])
    assert total["exploratory"] is True
    assert (ws.store.out_dir(total["key"]) / "exploratory.txt").read_text() == "True"
    ok_cell = ws.store.manifest(ws.store.read_ref("toy", "square", "backbone=bb,suite=s1,encoder=e1,seed=1,protocol=P1")["key"])
    assert ok_cell["exploratory"] is False


def test_protocol_defaults_follow_the_freeze_list(tmp_path):
    freeze = tmp_path / "freeze.yaml"
    freeze.write_text("""
backbones: [b1, b2]
suites: [s]
encoders: [e1, e2, e3]
seeds: {primary: [42, 43], robustness: {seeds: [44], encoders: [e1], protocols: [P1]}}
metric: {primary: mse}
protocols: {P1: {encoders: pool}, ctl: {encoders: [e1], seeds: [42], backbones: [b1]}}
""")
    f = load_freeze(freeze)
    cells = [c for c, _ in expand([{"protocol": "P1"}], f, "p.yaml", "m", False)]
    assert len(cells) == 2 * (3 + 2 + 2)  # e1 gains the robustness seed, e2/e3 do not
    assert {c["seed"] for c in cells if c["encoder"] == "e1"} == {42, 43, 44}
    ctl = [c for c, _ in expand([{"protocol": "ctl"}], f, "p.yaml", "m", False)]
    assert ctl == [{"backbone": "b1", "suite": "s", "encoder": "e1", "seed": 42, "protocol": "ctl"}]
    with pytest.raises(FreezeViolation):
        expand([{"protocol": "ctl", "seed": 43}], f, "p.yaml", "m", False)
    assert expand([{"protocol": "ctl", "seed": 43}], f, "p.yaml", "m", True)[0][1] is True


def test_the_study_matrix_has_the_papers_70_runs():
    from pathlib import Path
    from graftbench.engine.runner import Workspace
    root = Path(__file__).resolve().parents[2]
    for profile in ("smoke", "paper"):
        cells = [n.cell for n in Workspace(root, profile, store_root=Path("/tmp/unused-store")).nodes["train"]]
        by = {}
        for c in cells:
            by[c["protocol"]] = by.get(c["protocol"], 0) + 1
        assert by == {"P1": 40, "native": 8, "native_through_interface": 4, "zero_image": 4, "shuffled_image": 4,
                      "P2": 4, "avgpool_ablation": 2, "attnpool": 2, "perceiver": 2}
        assert sum(1 for c in cells if c["protocol"] == "P1" and c["seed"] == 44) == 8


def test_collected_results_are_not_clobbered_by_a_run_of_other_stages(toy):
    pipe = yaml.safe_load((toy.root / "pipeline.yaml").read_text())
    pipe["stages"]["square"]["collect"] = ["value.txt:values.jsonl"]
    toy.set_pipeline(pipe)
    toy.ws().run(["square"])
    view = toy.ws().results_dir / "values.jsonl"
    assert sorted(view.read_text().split()) == ["11", "22", "33"]
    toy.ws().run(["gen"])
    assert sorted(view.read_text().split()) == ["11", "22", "33"]
    toy.ws().run(["square"], only="x=2")  # unselected cells are still fresh: still in the view
    assert sorted(view.read_text().split()) == ["11", "22", "33"]
