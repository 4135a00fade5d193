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
