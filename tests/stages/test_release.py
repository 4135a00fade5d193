"""Release bundles on the smoke profile: export two evaluated cells, re-derive their results rows
from the bundle in an empty store (bitwise), and load an exported cell with lerobot's own factory."""

from __future__ import annotations

import json

import pytest
import torch

from tests.conftest import ROOT, SMOKE_CELLS, out_dir

ONLY = "|".join(SMOKE_CELLS.values())


def _only_cells() -> str:
    # one --only per axis value set: the two cells differ on backbone, suite (encoder and seed agree)
    cells = [dict(p.split("=") for p in c.split(",")) for c in SMOKE_CELLS.values()]
    axes = {a: sorted({c[a] for c in cells}) for a in cells[0]}
    return ",".join(f"{a}={'|'.join(v)}" for a, v in axes.items())


@pytest.fixture(scope="module")
def bundle(evaluated, tmp_path_factory):
    from graftbench.engine.bundle import export

    out = tmp_path_factory.mktemp("bundle") / "release"
    index = export(evaluated, out, only=_only_cells())
    return out, index


def test_the_bundle_holds_heads_bases_card_and_lerobot_policies(bundle):
    out, index = bundle
    trained = [k for k in index["nodes"] if k.startswith("train[")]
    assert set(trained) >= {f"train[{c}]" for c in SMOKE_CELLS.values()}
    assert any(k.startswith("backbone[") for k in index["nodes"])  # the tiny bases trained here
    card = (out / "README.md").read_text()
    assert card.startswith("---\nlibrary_name: graftbench") and "means nothing about the encoders" in card
    for cell in SMOKE_CELLS.values():
        assert (out / "policies" / cell / "config.json").is_file()
        assert json.loads((out / "policies" / cell / "config.json").read_text())["type"] == "graftbench"


def test_rows_from_the_bundle_equal_the_originals_bitwise(evaluated, bundle, tmp_path):
    from graftbench.engine.runner import Workspace

    out, _ = bundle
    reviewer = Workspace(ROOT, "smoke", store_root=tmp_path / "empty-store", results_root=tmp_path / "results")
    report = reviewer.run(["evaluate"], only=_only_cells(), heads=out)
    assert not report.failed, report.failed
    assert not [n for n in report.ran if n.startswith(("train[", "backbone["))]  # nothing was trained
    for cell in SMOKE_CELLS.values():
        assert f"train[{cell}]" in report.imported
        mine = (out_dir(reviewer, "evaluate", cell) / "run.json").read_bytes()
        assert mine == (out_dir(evaluated, "evaluate", cell) / "run.json").read_bytes()
        rows = [json.loads(x) for x in (reviewer.results_dir / "runs.jsonl").read_text().splitlines()]
        assert all(r["notes"]["train"] is not None for r in rows)


def test_lerobot_factory_loads_an_exported_cell_and_predicts_graftbenchs_actions(evaluated, bundle):
    from lerobot.policies.factory import get_policy_class
    from lerobot.utils.import_utils import register_third_party_plugins

    from graftbench.recipe.train import load_trained
    from stages.train import cell_setup

    register_third_party_plugins()  # what lerobot-train / lerobot-eval do: finds lerobot_policy_graftbench
    out, _ = bundle
    cell = SMOKE_CELLS["smolvla"]
    policy = get_policy_class("graftbench").from_pretrained(out / "policies" / cell)

    node = next(n for n in evaluated.nodes["evaluate"] if n.cell_id == cell)
    ctx = _ctx(evaluated, node)
    data, built, _, _, _, _ = cell_setup(ctx)
    load_trained(built, out_dir(evaluated, "train", cell))
    built.policy.eval()
    from graftbench.data import keys
    from graftbench.recipe.cell import collate

    batch = built.preprocessor(collate([data.windows("val")[i] for i in range(2)]))
    obs = {k: v for k, v in batch.items() if k != keys.ACTION}
    with torch.no_grad():
        policy.reset()
        torch.manual_seed(0)
        theirs = policy.predict_action_chunk(dict(obs))
        built.policy.reset()
        torch.manual_seed(0)
        ours = built.policy.predict_action_chunk(dict(obs))
    assert theirs.shape == ours.shape and torch.equal(theirs, ours)


def _ctx(ws, node):
    """The context the evaluate stage would get for this node (inputs from the session store)."""
    from graftbench.engine.context import StageContext

    done = ws.fresh_upstream(node.stage.name)
    return StageContext(
        stage=node.stage.name,
        cell=node.cell,
        cell_id=node.cell_id,
        params=ws.resolved_params(node),
        upstream=ws._upstream_artifacts(node, done),
        out=ws.store.root,
        profile=ws.profile.name,
        profile_path=ws.profile_path,
        root=ws.root,
        exploratory=False,
        freeze=ws.freeze.data,
        key="",
        store_root=ws.store.root,
    )
