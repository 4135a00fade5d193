"""`outside_keys` in pipeline.yaml: code no cache key holds, like the engine's, proven with the plan."""

from __future__ import annotations

from pathlib import Path

from graftbench.engine.plan import Planner
from graftbench.engine.workspace import Workspace

from .conftest import PIPELINE

ROOT = Path(__file__).resolve().parents[2]


def test_code_outside_the_keys_stales_nothing_and_code_inside_does(toy):
    toy.set_pipeline({**PIPELINE, "outside_keys": {"toystages.common": "writes exec.log, no output"}})
    toy.run(["total", "slow"])
    common = toy.root / "toystages/common.py"
    toy.write("toystages/common.py", common.read_text() + "\nEDITED = True\n")
    assert {state for state, _ in toy.states().values()} == {"fresh"}
    toy.write("toystages/total.py", (toy.root / "toystages/total.py").read_text() + "\nEDITED = True\n")
    assert toy.states()["total"] == ("stale", "code toystages.total changed")


def test_no_stage_of_the_study_holds_code_outside_the_keys(tmp_path):
    ws = Workspace(ROOT, "smoke", store_root=tmp_path / "store")
    planner, outside = Planner(ws), tuple(ws.pipeline.outside_keys)
    assert {"graftbench.lock", "graftbench.remote", "graftbench.hub"} <= set(outside)
    for spec in ws.pipeline.stages.values():
        held = [m for m in planner.code(spec) if any(m == o or m.startswith(o + ".") for o in outside)]
        assert held == [], spec.name
    # fetch runs under the lock and marks stand-ins: it holds no backbone or stand-in writer code
    fetch = planner.code(ws.pipeline.stages["fetch"])
    assert not [m for m in fetch if m.startswith(("graftbench.backbones", "graftbench.standins"))], sorted(fetch)
