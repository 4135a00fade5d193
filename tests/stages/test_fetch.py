"""fetch through the hub code path with a local `data.source` copy, and every bad input it refuses."""

from __future__ import annotations

import json
import shutil

import pytest
import yaml

from graftbench.data import hashes
from graftbench.engine import schedule
from graftbench.engine.workspace import Workspace
from graftbench.profile_schema import Profile
from tests.conftest import ROOT, copy_study, out_dir
from tests.fixtures.tiny_dataset import FOLDER as TINY

REPO_ID = "local/synthetic_object"
REVISION = "0123456789abcdef0123456789abcdef01234567"


@pytest.fixture
def hub_copy(tmp_path):
    """An offline 'hub' copy: data.source/<repo_id>/, with its manifest at a pinned revision (of the
    committed two-episode synthetic_object suite, tests/fixtures/tiny_dataset.py: what fetch checks
    does not depend on the episode count)."""
    src = tmp_path / "source" / REPO_ID
    shutil.copytree(TINY / "synthetic_object", src)
    manifest = tmp_path / "libero_like.json"
    hashes.write_manifest(src, manifest, extra={"repo_id": REPO_ID, "revision": REVISION})
    return src, manifest


def _workspace(tmp_path, manifest, **suite_overrides):
    prof = yaml.safe_load((ROOT / "profiles" / "smoke.yaml").read_text())
    prof["data"]["source"] = str(tmp_path / "source")
    prof["data"]["suites"] = {
        "object": {
            "kind": "hub",
            "repo_id": REPO_ID,
            "revision": REVISION,
            "manifest": str(manifest),
            **suite_overrides,
        }
    }
    features = suite_overrides.pop("features", None)
    if features:
        prof["data"]["features"].update(features)
        prof["data"]["suites"]["object"].pop("features")
    path = tmp_path / "profile.yaml"
    path.write_text(yaml.safe_dump(prof))
    return Workspace(ROOT, str(path), store_root=tmp_path / "store")


def _fails(ws, match):
    report = schedule.run(ws, ["fetch"])
    assert "fetch" in report.failed, report
    assert match in report.failed["fetch"], report.failed["fetch"]
    assert not list((ws.store.root / "objects").iterdir()), "nothing may be published"
    return report.failed["fetch"]


def test_local_source_copy_is_verified_and_linked(hub_copy, tmp_path):
    src, manifest = hub_copy
    ws = _workspace(tmp_path, manifest)
    report = schedule.run(ws, ["fetch"])
    assert report.ran == ["fetch"], report.failed
    folder = out_dir(ws, "fetch")
    info = json.loads((folder / "datasets.json").read_text())["object"]
    assert info["revision"] == REVISION and info["folder"] == "local__synthetic_object"
    parquet = "data/chunk-000/file-000.parquet"
    assert (folder / info["folder"] / parquet).stat().st_ino == (src / parquet).stat().st_ino  # hard link, no copy


def test_tampered_source_file_is_refused(hub_copy, tmp_path):
    src, manifest = hub_copy
    (src / "meta" / "info.json").write_text((src / "meta" / "info.json").read_text().replace('"fps": 10', '"fps": 11'))
    ws = _workspace(tmp_path, manifest)
    msg = _fails(ws, "meta/info.json: sha256")
    assert "expected" in msg
    kept = list((ws.store.root / "rejected").iterdir())  # kept for inspection under the store, not the repository
    assert len(kept) == 1 and kept[0].name.startswith("local__synthetic_object-") and str(kept[0]) in msg


def test_truncated_parquet_is_refused(hub_copy, tmp_path):
    src, manifest = hub_copy
    f = src / "data/chunk-000/file-000.parquet"
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    _fails(_workspace(tmp_path, manifest), "data/chunk-000/file-000.parquet: sha256")


def test_wrong_revision_is_refused(hub_copy, tmp_path):
    _, manifest = hub_copy
    ws = _workspace(tmp_path, manifest, revision="feedfacefeedfacefeedfacefeedfacefeedface")
    msg = _fails(ws, "data.suites.object.revision")
    assert REVISION in msg


def test_unpinned_revision_says_how_to_pin(hub_copy, tmp_path):
    _, manifest = hub_copy
    msg = _fails(_workspace(tmp_path, manifest, revision=None), "revision: not pinned")
    assert "dataset_info" in msg


def test_missing_feature_key_is_named(hub_copy, tmp_path):
    _, manifest = hub_copy
    ws = _workspace(tmp_path, manifest, features={"cameras": ["observation.images.image", "observation.images.front"]})
    _fails(ws, "has no feature 'observation.images.front'")


def test_dimension_mismatch_is_named(hub_copy, tmp_path):
    _, manifest = hub_copy
    msg = _fails(_workspace(tmp_path, manifest, features={"action_dim": 6}), "data.features.action_dim")
    assert "profile says 6" in msg and "dimension 7" in msg


def test_old_codebase_version_points_to_the_converter(hub_copy, tmp_path):
    src, manifest = hub_copy
    info = json.loads((src / "meta" / "info.json").read_text())
    info["codebase_version"] = "v2.1"
    (src / "meta" / "info.json").write_text(json.dumps(info))
    hashes.write_manifest(src, manifest, extra={"repo_id": REPO_ID, "revision": REVISION})
    _fails(_workspace(tmp_path, manifest), "convert_dataset_v21_to_v30")


def test_changed_generation_params_are_refused(tmp_path):
    prof = yaml.safe_load((ROOT / "profiles" / "smoke.yaml").read_text())
    prof["data"]["suites"]["spatial"]["episodes"] = 17
    path = tmp_path / "profile.yaml"
    path.write_text(yaml.safe_dump(prof))
    report = schedule.run(Workspace(ROOT, str(path), store_root=tmp_path / "store"), ["fetch"])
    assert "generation parameters" in report.failed["fetch"] and "hash-data" in report.failed["fetch"]


def test_paper_profile_refuses_unlocked_inputs_before_downloading(tmp_path):
    from graftbench.engine.errors import ConfigError

    ws = Workspace(ROOT, "paper", store_root=tmp_path / "store")
    with pytest.raises(ConfigError, match="graftbench lock --profile paper"):
        schedule.run(ws, ["fetch"])
    assert not list((tmp_path / "store" / "objects").iterdir())


def test_a_locked_hub_dataset_is_fetched_at_its_v3_tag_with_only_its_locked_files(smoke, tmp_path, monkeypatch):
    """A hub suite through the profile's lock and huggingface_hub's offline cache: `main` holds a
    v2.0 layout and the `v3.0` tag the dataset (lerobot's rule picks the tag); the snapshot
    also has a file nothing reads (README.md), which the fetched copy must not contain."""
    import shutil

    from huggingface_hub import constants

    from graftbench import lock, standins

    home = tmp_path / "hf"
    staged = tmp_path / "staged"
    shutil.copytree(out_dir(smoke, "fetch") / "synthetic_object", staged)  # a LeRobotDataset v3.0
    (staged / "README.md").write_text("a dataset card; nothing reads it")
    legacy = tmp_path / "legacy"
    standins.legacy_dataset(legacy, REPO_ID, "v2.0")
    main = standins.publish(home, "dataset", REPO_ID, legacy, ["main"])
    tag = standins.publish(home, "dataset", REPO_ID, staged, ["v3.0"], replace=False)
    root = tmp_path / "repo"
    root.mkdir()
    copy_study(root)
    prof = yaml.safe_load((ROOT / "profiles" / "smoke.yaml").read_text())
    prof["name"] = "locked"
    prof["data"]["suites"] = {"object": {"kind": "hub", "repo_id": REPO_ID, "revision": None, "manifest": None}}
    (root / "profiles" / "locked.yaml").write_text(yaml.safe_dump(prof))
    doc = lock.lock(Profile.model_validate(prof), "locked", root, hf_home=home, log=lambda *a: None)
    assert doc["inputs"][REPO_ID]["revision"] == tag != main and "README.md" not in doc["inputs"][REPO_ID]["files"]
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(home / "hub"))
    monkeypatch.setenv("HF_HUB_CACHE", str(home / "hub"))
    report = schedule.run(Workspace(root, "locked", store_root=tmp_path / "store"), ["fetch"], workers=1)
    assert report.ran == ["fetch"], report.failed
    folder = out_dir(Workspace(root, "locked", store_root=tmp_path / "store"), "fetch")
    info = json.loads((folder / "datasets.json").read_text())["object"]
    assert info["revision"] == tag and info["resolved_from"] == "v3.0" and info["codebase_version"] == "v3.0"
    copied = {
        p.relative_to(folder / info["folder"]).as_posix() for p in (folder / info["folder"]).rglob("*") if p.is_file()
    }
    assert copied == set(doc["inputs"][REPO_ID]["files"])  # README.md stayed out
