"""The scheduler's first-run guesses (stages/estimates.py): the order they give the smoke cells."""

from __future__ import annotations

from pathlib import Path

import pytest

from graftbench.engine import speed
from graftbench.engine.plan import Planner
from graftbench.engine.workspace import Workspace

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def reference_machine(monkeypatch):
    """The estimates at the speed their constants were fitted at, not this machine's probe (which
    a loaded test machine reads 2x low): the assertions below are about the work, not the machine."""
    from stages.estimates import REFERENCE

    monkeypatch.setattr(speed, "machine", lambda store_root, refresh=False: speed.Speed(REFERENCE, cores=2))


def test_online_encoder_cells_are_expected_to_take_longest(tmp_path):
    ws = Workspace(ROOT, "smoke", store_root=tmp_path / "store")
    est = Planner(ws).estimates(["train", "evaluate"], [], set())
    train = {label: s for label, s in est.items() if label.startswith("train[")}
    online = {label for label in train if "shuffled_image" in label or "P2" in label}
    least_online = min(train[label] for label in online if "siglip_base" in label)
    assert len(online) == 8 and least_online > 5 * max(s for label, s in train.items() if label not in online)
    # P2 trains train.steps_by_protocol's 25 steps, a shuffled-image cell 100
    p2 = train["train[backbone=smolvla,suite=spatial,encoder=siglip_base,seed=42,protocol=P2]"]
    assert p2 < train["train[backbone=smolvla,suite=spatial,encoder=siglip_base,seed=42,protocol=shuffled_image]"]
    evaluate = est["evaluate[backbone=smolvla,suite=spatial,encoder=siglip_base,seed=42,protocol=P2]"]
    assert evaluate < p2  # an evaluation runs the encoder forward only


def test_a_rungs_feature_cache_is_expected_to_take_seconds(tmp_path):
    """A planted-information rung is a colour mask, not a network: the calibration profile's 8 rung
    caches took 0.8-1.7 s each, and a network's guess (FORWARD_DEFAULT_S) made them 60 s."""
    ws = Workspace(ROOT, "calibration", store_root=tmp_path / "store")
    est = Planner(ws).estimates(["features"], [], set())
    assert len(est) == 8 and max(est.values()) < 5
    smoke = Workspace(ROOT, "smoke", store_root=tmp_path / "smoke")
    siglip = Planner(smoke).estimates(["features"], [], set())["features[suite=spatial,encoder=siglip_base]"]
    assert siglip > 20 * max(est.values())


def test_fetch_occupies_a_core_for_each_synthetic_suite_it_generates(tmp_path):
    """The tour's fetch generates its two synthetic suites in two child processes at once: the line
    counts it as two cores beside the latency node (engine/progress.py `demand`)."""
    planner = Planner(Workspace(ROOT, "tour", store_root=tmp_path / "store"))
    planner.estimates(["fetch", "latency"], [], set())
    assert planner.demand == {"fetch": 2.0, "latency": 1.0}


def test_latency_builds_networks_by_their_parameters_and_no_rung(tmp_path):
    """Each candidate is built with random weights at about 14 ns a parameter (SigLIP-B's 93M: 1.2 s)
    and a planted-information rung builds nothing: calibration's latency, all rungs, took 5 s, and
    counting every encoder as a 3 s build had guessed 24 s."""
    calibration = Planner(Workspace(ROOT, "calibration", store_root=tmp_path / "c")).estimates(["latency"], [], set())
    tour = Planner(Workspace(ROOT, "tour", store_root=tmp_path / "t")).estimates(["latency"], [], set())
    assert calibration["latency"] < 6 < tour["latency"]


def test_a_released_checkpoint_is_hashed_once_per_worker_process(tmp_path):
    """The rehearsal's pi0.5 checkpoint: its sha256 is work its process does once (`Work.once`), for
    whichever node opens it first -- the backbone node or a cell -- not a share of it per suite."""
    from graftbench.engine.speed import first_guess
    from stages import estimates

    ws = Workspace(ROOT, "rehearsal", store_root=tmp_path / "store")
    cfg = ws.profile.typed
    node = next(n for n in ws.nodes["backbone"] if n.cell.backbone == "pi05")
    cell = next(n for n in ws.nodes["train"] if n.cell.backbone == "pi05").cell
    backbone = first_guess(estimates.backbone_s, node.cell, cfg, None)
    train = first_guess(estimates.train_s, cell, cfg, None)
    (key, hashing), *_ = backbone.once.items()
    assert key.startswith("sha256 ") and train.once == {key: hashing}
    assert hashing > 5 * backbone.seconds  # 14.5 GB read once: the node's own work is its checks
