"""Shared fixtures: the smoke profile's data stages, run once per test session into a temp store.

A test that reads that run (the `smoke` or `evaluated` fixture, directly or through another
fixture) is end to end: it is marked `slow` here, so it runs in `make test-slow`, not in
`make test` (which reads the committed fixtures of tests/fixtures/ instead; docs/setup.md).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from graftbench.engine import schedule

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")

ROOT = Path(__file__).resolve().parents[1]


STUDY = ("pipeline.yaml", "freeze.yaml", "profiles", "registry", "paper", "data_hashes", "stages", "bases")


def copy_study(root: Path, locks: bool = False) -> Path:
    """The study's files under `root`, a repository of its own for tests that edit it, with src/
    linked (code digests read it: a registry entry's code, e.g. a backbone's folder, must be found
    there, as in the checkout); the committed input locks only if `locks`."""
    import shutil

    root.mkdir(parents=True, exist_ok=True)
    ignore = shutil.ignore_patterns("__pycache__", *([] if locks else ["*.lock.json"]))
    for name in STUDY:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, root / name, ignore=ignore)
        else:
            shutil.copy(ROOT / name, root / name)
    (root / "src").symlink_to(ROOT / "src")
    return root


@pytest.fixture
def repo(tmp_path):
    """A copy of the study's declarations under tmp_path/repo, without locks (test_cli_errors has
    its own, module-wide and with locks)."""
    return copy_study(tmp_path / "repo")


def pinned_tag(encoder: str) -> str:
    """The timm weights freeze.yaml pins for a study candidate (`protocol_constants.encoder_weights`);
    the calibration ladder's entries use DINOv2-S's."""
    import yaml

    pinned = yaml.safe_load((ROOT / "freeze.yaml").read_text())["protocol_constants"]["encoder_weights"]
    return pinned.get(encoder, pinned["dinov2_small"])


PIPELINE_FIXTURES = {"smoke", "evaluated"}  # fixtures that run the real pipeline (a minute or more)


@pytest.hookimpl(tryfirst=True)  # before `-m "not slow"` deselects by marker
def pytest_collection_modifyitems(items):
    for item in items:
        if PIPELINE_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(autouse=True, scope="session")
def _results_elsewhere(tmp_path_factory):
    """Tests never touch the repository's results/ (subprocesses inherit the variable)."""
    os.environ["GRAFTBENCH_RESULTS"] = str(tmp_path_factory.mktemp("results"))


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
    from graftbench.engine.workspace import Workspace

    store = tmp_path_factory.mktemp("smoke-store")
    ws = Workspace(ROOT, "smoke", store_root=store)
    report = schedule.run(ws, ["split", "frames"])
    assert not report.failed, report.failed
    return ws


def reduced_run(base: str, name: str, matrix: dict, store: Path, folder: Path, targets=("paper",)):
    """profiles/<base>.yaml renamed `name`, with `matrix` and 5 latency iterations, run to `targets`
    on `store` (the session's smoke store, so its data, frames and bases are reused)."""
    import yaml

    from graftbench.engine.workspace import Workspace

    profile = yaml.safe_load((ROOT / "profiles" / f"{base}.yaml").read_text())
    profile.update(name=name, matrix=matrix)
    profile["latency"]["iterations"] = 5
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(profile))
    ws = Workspace(ROOT, str(path), store_root=store)
    report = schedule.run(ws, list(targets))
    assert not report.failed, report.failed
    return ws


def assert_stats_follow_rows(stats: dict, rows: list[dict]) -> None:
    """What stats.json must say of the mini matrix's three rows (the quick fixture test and the slow
    real-run test share it): the row count, SmolVLA's two seed values and their mean, the
    random-weight note, the failing released claims, not exploratory and no stamps."""
    import pytest

    assert stats["source"]["rows"] == len(rows) == 3
    cell = next(c for c in stats["cells"] if c["backbone"] == "smolvla")
    values = sorted(r["val_mse"] for r in rows if r["backbone"] == "smolvla")
    assert cell["values"] == values or sorted(cell["values"]) == values
    assert cell["mean"] == pytest.approx(sum(values) / 2) and cell["n"] == 2
    assert "carry no meaning" in stats["note"]
    assert stats["released_claims"]["fail"] == len(stats["released_claims"]["failed"]) > 0
    assert stats["exploratory"] is False and "stamps" not in stats


def out_dir(ws, stage: str, cell_id: str | None = None) -> Path:
    return ws.store.out_dir(ws.store.read_ref(ws.profile.name, stage, cell_id)["key"])


SMOKE_CELLS = {  # cheap cells (RepViT features cost seconds): one per backbone
    "smolvla": "backbone=smolvla,suite=spatial,encoder=repvit_m1,seed=42,protocol=P1",
    "pi05": "backbone=pi05,suite=object,encoder=repvit_m1,seed=42,protocol=P1",
}


@pytest.fixture(scope="session")
def evaluated(smoke):
    """The smoke workspace with one evaluated cell per backbone."""
    # one run for both cells, so the profile's two workers train their two tiny bases side by side
    report = schedule.run(smoke, ["evaluate"], only=";".join(SMOKE_CELLS.values()))
    assert not report.failed, report.failed
    return smoke


@pytest.fixture(scope="session")
def slurm(tmp_path_factory):
    """A real single-node SLURM (scripts/slurm-up.sh) for the executor tests; stopped afterwards."""
    import shutil
    import subprocess

    missing = [
        b
        for b in ("slurmctld", "slurmd", "slurmdbd", "munged", "mariadbd")
        if shutil.which(b) is None and not Path(f"/usr/sbin/{b}").exists()
    ]
    if missing or os.geteuid() != 0:
        reason = f"no SLURM here (missing {missing}, root={os.geteuid() == 0}); scripts/setup.sh installs it as root"
        if os.environ.get("CI"):
            pytest.fail(reason)
        pytest.skip(reason)
    folder = tmp_path_factory.mktemp("slurm")
    proc = subprocess.run([str(ROOT / "scripts" / "slurm-up.sh"), str(folder)], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.fail(f"slurm-up failed:\n{proc.stdout}\n{proc.stderr}")
    old = os.environ.get("SLURM_CONF")
    os.environ["SLURM_CONF"] = str(folder / "slurm.conf")
    yield folder
    subprocess.run([str(ROOT / "scripts" / "slurm-down.sh"), str(folder)], capture_output=True)
    if old is None:
        os.environ.pop("SLURM_CONF", None)
    else:
        os.environ["SLURM_CONF"] = old
