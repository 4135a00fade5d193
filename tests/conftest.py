"""Shared fixtures: the smoke profile's data stages, run once per test session into a temp store."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True, scope="session")
def _one_thread():
    """On 2 shared cores more torch threads ran 2-40x slower; tests use one."""
    try:
        import torch
        torch.set_num_threads(1)
    except ImportError:
        pass


@pytest.fixture(scope="session")
def smoke(tmp_path_factory):
    """Workspace of the smoke profile with fetch, split and frames done (about a minute, once)."""
    from graftbench.engine.runner import Workspace
    store = tmp_path_factory.mktemp("smoke-store")
    ws = Workspace(ROOT, "smoke", store_root=store)
    report = ws.run(["split", "frames"])
    assert not report.failed, report.failed
    return ws


def out_dir(ws, stage: str, cell_id: str | None = None) -> Path:
    return ws.store.out_dir(ws.store.read_ref(ws.profile.name, stage, cell_id)["key"])
