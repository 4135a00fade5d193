"""Adding an encoder re-keys only its own nodes and the aggregates; a display edit only what
prints it; fetch, split and frames never depend on the encoder registry. Shown on the smoke
profile's planned keys, with every node's outputs assumed to follow its key (so an upstream
change always reaches downstream: the strictest reading of a cache key, no store needed).
bench/extension.py reads the same edit from a finished store's plan."""

from __future__ import annotations

import importlib.util
import shutil
import types

import pytest

from graftbench.engine.hashing import sha256_json
from graftbench.engine.plan import Planner
from graftbench.engine.workspace import Workspace
from tests.conftest import ROOT

_spec = importlib.util.spec_from_file_location("bench_extension", ROOT / "bench" / "extension.py")
extension = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(extension)

AGGREGATES = {"controls", "latency", "stats", "resources", "paper", "browse"}  # stages that read every encoder's cells


def planned_keys(repo, store, profile: str = "smoke") -> dict[str, str]:
    """{node: key} of every node, each node's outputs standing in as a digest of its key."""
    ws = Workspace(repo, profile, store_root=store, exploratory=True)
    done, keys = {}, {}
    for name in ws.pipeline.order():
        for node in ws.nodes[name]:
            comps, why, _ = Planner(ws).components(node, done)
            assert comps is not None, why
            keys[node.label] = sha256_json(comps)
            done[node.label] = types.SimpleNamespace(
                outputs={"key": keys[node.label]}, exploratory=comps["exploratory"], components=comps, execution={}
            )
    return keys


@pytest.fixture(scope="module")
def before(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ext")
    return planned_keys(extension.copy_checkout(tmp / "repo"), tmp / "store")


def test_adding_an_encoder_re_keys_only_its_nodes_and_the_aggregates(before, tmp_path):
    repo = extension.copy_checkout(tmp_path / "repo")
    extension.add_encoder(repo, "smoke")
    after = planned_keys(repo, tmp_path / "store")
    changed = {label.split("[")[0] for label in before if after[label] != before[label]}
    new = sorted(set(after) - set(before))
    assert changed == AGGREGATES, changed
    assert len(new) == 10 and all("encoder=resnet18" in n for n in new)  # 2 feature caches, 4 train, 4 evaluate


def test_a_display_edit_re_keys_only_what_prints_it(before, tmp_path):
    repo = extension.copy_checkout(tmp_path / "repo")
    extension.rename_display(repo)
    after = planned_keys(repo, tmp_path / "store")
    assert {label for label in before if after[label] != before[label]} == {"stats", "resources", "paper", "browse"}


def test_fetch_split_and_frames_hold_no_encoder_registry_or_code(tmp_path):
    ws = Workspace(ROOT, "smoke", store_root=tmp_path)
    for stage in ("fetch", "split", "frames"):
        node = ws.nodes[stage][0]
        code = Planner(ws).node_code(node)
        assert not ws.uses(node), stage
        assert not [
            m for m in code if m.startswith(("graftbench.graft", "graftbench.backbones", "graftbench.registry"))
        ]


def test_a_backbones_code_joins_its_own_cells_only(tmp_path):
    """Before registries, no stage's key held the backbone folders (imported by name): an edit to
    backbones/pi05/ re-ran nothing. Now a pi0.5 cell holds pi05/ and a SmolVLA cell does not."""
    ws = Workspace(ROOT, "smoke", store_root=tmp_path)
    cells = {n.cell.backbone: Planner(ws).node_code(n) for n in ws.nodes["train"] if n.cell.protocol == "P1"}
    assert "graftbench.backbones.pi05.modeling" in cells["pi05"]
    assert not [m for m in cells["smolvla"] if m.startswith("graftbench.backbones.pi05")]
    assert not [m for m in cells["pi05"] if m.startswith("graftbench.backbones.smolvla")]


def test_the_rungs_code_joins_the_rung_cells_only(tmp_path):
    """The calibration rungs are built by their entry's `code` (graftbench.graft.rungs), not by an
    import in graft/encoders.py: an edit to them re-keys the cells that use a rung, and of the smoke
    study only latency (which builds whatever a profile lists, so it reads every entry's code) and
    what reads it; no smoke cell."""
    ws = Workspace(ROOT, "calibration", store_root=tmp_path / "s0")
    rung_cell = next(n for n in ws.nodes["train"] if n.cell.encoder == "calib_pos1")
    assert "graftbench.graft.rungs" in Planner(ws).node_code(rung_cell)
    smoke = Workspace(ROOT, "smoke", store_root=tmp_path / "s1")
    for stage in ("features", "train", "evaluate"):
        for node in smoke.nodes[stage]:
            assert not {"graftbench.graft.rungs", "graftbench.data.synthetic"} & set(
                Planner(smoke).node_code(node)
            ), node.label

    repo = extension.copy_checkout(tmp_path / "repo")
    (repo / "src").unlink()  # copy_checkout links src/: edit a copy, never the checkout's own files
    shutil.copytree(ROOT / "src", repo / "src", ignore=shutil.ignore_patterns("__pycache__"))
    before = {p: planned_keys(repo, tmp_path / f"b-{p}", p) for p in ("smoke", "calibration")}
    with (repo / "src" / "graftbench" / "graft" / "rungs.py").open("a") as f:
        f.write("\n\ndef _an_edit():\n    return None\n")
    after = {p: planned_keys(repo, tmp_path / f"a-{p}", p) for p in ("smoke", "calibration")}
    changed = {p: {label for label in before[p] if after[p][label] != before[p][label]} for p in before}
    assert changed["smoke"] == {"latency", "stats", "resources", "paper", "browse"}, changed["smoke"]
    rung_nodes = {label for label in before["calibration"] if "encoder=calib_" in label}
    assert rung_nodes and rung_nodes <= changed["calibration"]
    assert not {label.split("[")[0] for label in changed["calibration"]} & {"fetch", "split", "frames", "backbone"}
