"""Release bundles on the smoke profile: export two evaluated cells and re-derive their results rows
from the bundle in an empty store (bitwise). The exported cells as lerobot's tooling loads them:
test_lerobot_policy.py."""

from __future__ import annotations

import json

import pytest

from graftbench.engine import schedule
from graftbench.engine.plan import Planner
from tests.conftest import ROOT, SMOKE_CELLS, out_dir

# minutes: the re-derivation from an empty store (`make test-slow`, CI runs it)
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def bundles(evaluated, tmp_path_factory):
    """One bundle per session cell (`--only` selects by axis values; the two cells differ on two)."""
    from graftbench.engine.bundle import export

    out = {}
    for name, cell in SMOKE_CELLS.items():
        folder = tmp_path_factory.mktemp("bundle") / name
        out[name] = (folder, export(evaluated, folder, only=cell))
    return out


@pytest.fixture(scope="module")
def reviewer(evaluated, bundles, tmp_path_factory):
    """An empty store that re-derives both cells' rows from the bundles (nothing trained)."""
    from graftbench.engine.workspace import Workspace

    root = tmp_path_factory.mktemp("reviewer")
    ws = Workspace(ROOT, "smoke", store_root=root / "store", results_root=root / "results")
    reports = {
        name: schedule.run(ws, ["evaluate"], only=cell, heads=bundles[name][0]) for name, cell in SMOKE_CELLS.items()
    }
    return ws, reports


def test_the_bundle_holds_heads_bases_card_and_lerobot_policies(bundles):
    for name, cell in SMOKE_CELLS.items():
        out, index = bundles[name]
        assert [k for k in index["nodes"] if k.startswith("train[")] == [f"train[{cell}]"]
        assert len([k for k in index["nodes"] if k.startswith("backbone[")]) == 1  # the tiny base trained here
        card = (out / "README.md").read_text()
        assert card.startswith("---\nlibrary_name: graftbench") and "means nothing about the encoders" in card
        policy = out / "policies" / cell
        assert json.loads((policy / "config.json").read_text())["type"] == "graftbench"
        names = {p.name for p in policy.iterdir()}
        assert {"model.safetensors", "policy_preprocessor.json", "policy_postprocessor.json"} <= names


def test_rows_from_the_bundle_equal_the_originals_bitwise(evaluated, reviewer):
    ws, reports = reviewer
    for name, cell in SMOKE_CELLS.items():
        report = reports[name]
        assert not report.failed, report.failed
        assert not [n for n in report.ran if n.startswith(("train[", "backbone["))]  # nothing was trained
        assert f"train[{cell}]" in report.imported
        mine = (out_dir(ws, "evaluate", cell) / "run.json").read_bytes()
        assert mine == (out_dir(evaluated, "evaluate", cell) / "run.json").read_bytes()


def test_trace_and_diff_on_smoke(evaluated, reviewer):
    """trace: every node the last run of a store considered, with its recorded cost; diff: the
    reviewer's store took the same train keys and marks evaluate as from_release."""
    from graftbench.engine.diff import diff_stores
    from graftbench.engine.trace import trace

    ws, _ = reviewer
    result = trace(ws)
    outcomes = {r["node"]: r["outcome"] for r in result["nodes"]}
    cell = SMOKE_CELLS["pi05"]
    assert outcomes[f"train[{cell}]"] == "imported" and outcomes[f"evaluate[{cell}]"] == "computed"
    assert all(r["wall_s"] is not None for r in result["nodes"] if r["outcome"] == "computed")
    rows = {r["node"]: r for r in diff_stores(evaluated.store.root, ws.store.root, "smoke")}
    # the imported head's key differs from the original's only in being labelled from_release (its
    # base came from the bundle too); what it was trained from -- params, code, freeze -- is the same
    train = [c for c in rows[f"train[{cell}]"]["changes"] if c["kind"] != "library"]
    assert [c["name"] for c in train if c["kind"] != "inputs"] == ["from_release"]
    assert "from_release" in [c["name"] for c in rows[f"evaluate[{cell}]"]["changes"]]


def _ctx(ws, node):
    """The context the evaluate stage would get for this node (inputs from the session store)."""
    from graftbench.engine.context import StageContext

    done = Planner(ws).fresh_upstream(node.stage.name)
    return StageContext(
        stage=node.stage.name,
        cell=node.cell,
        cell_id=node.cell_id,
        params=ws.resolved_params(node),
        upstream=ws.upstream_artifacts(node, done),
        out=ws.store.root,
        profile=ws.profile.name,
        profile_path=ws.profile_path,
        root=ws.root,
        exploratory=False,
        freeze=ws.freeze.data,
        key="",
        store_root=ws.store.root,
    )
