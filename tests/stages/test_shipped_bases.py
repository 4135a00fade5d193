"""The shipped tiny bases (bases/, docs/tour.md): the backbone stage checks recipe, training data and
sha256 before it copies one, and the committed files are what their manifest says. That
`make bases` re-creates them bit for bit is checked by tests/test_slow_rederive.py (slow)."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from graftbench.engine.context import StageContext, Upstream
from graftbench.engine.errors import ConfigError
from graftbench.engine.hashing import sha256_file
from graftbench.engine.workspace import Workspace
from graftbench.profile_schema import Backbone, DataFeatures
from graftbench.records import BaseCell
from stages import backbone

ROOT = Path(__file__).resolve().parents[2]
MANIFEST = ROOT / "bases" / "manifest.json"
BCFG = {
    "variant": "tiny",
    "batch": {"micro": 8, "accumulation": 1},
    "pool_grid": 8,
    "cuda_dtype": "bf16",
    "pretrain": {"steps": 10, "lr": 1e-3, "batch": 8, "seed": 0, "shipped": "bases/manifest.json"},
}
FEATURES = {"cameras": ["cam"], "state_dim": 8, "action_dim": 7, "fps": 10}


def _backbone(bcfg: dict) -> Backbone:
    return Backbone.model_validate(bcfg)


SMOLVLA = _backbone(BCFG)


def _upstream(tmp_path: Path) -> tuple[Path, Path]:
    """A split and a frame cache of one suite, as small as the digest allows."""
    split, frames = tmp_path / "split", tmp_path / "frames"
    (split / "windows").mkdir(parents=True)
    (split / "norm_stats").mkdir()
    (split / "split.json").write_text(json.dumps({"spatial": {"chunk": 50, "train_episodes": [0]}}))
    for part in ("train", "val"):
        np.save(split / "windows" / f"spatial_{part}.npy", np.arange(3))
    (split / "norm_stats" / "spatial.json").write_text("{}")
    (frames / "spatial").mkdir(parents=True)
    np.save(frames / "spatial" / "cam.npy", np.zeros((2, 4, 4, 3), np.uint8))
    return split, frames


def _repo(tmp_path: Path, split: Path, frames: Path, **change) -> tuple[Path, StageContext]:
    """A repository with a one-base manifest made for BCFG and the upstream above, and the
    backbone stage's context for that base (`change` edits the manifest entry)."""
    root = tmp_path / "repo"
    (root / "bases").mkdir(parents=True)
    weights = root / "bases" / "smolvla-spatial.safetensors"
    weights.write_bytes(b"not really tensors, but bytes with a digest")
    entry = {
        "file": weights.name,
        "size": weights.stat().st_size,
        "sha256": sha256_file(weights),
        "recipe": backbone.base_recipe(SMOLVLA, DataFeatures(**FEATURES), 224),
        "training_data": backbone.training_data_digest(split, frames, "spatial"),
        "loss": {"first": 1.0, "last_20_mean": 0.5},
    }
    entry.update(change)
    manifest = {"format": backbone.SHIPPED_FORMAT, "bases": {"smolvla/spatial": entry}}
    (root / "bases" / "manifest.json").write_text(json.dumps(manifest))
    out = tmp_path / "out"
    out.mkdir()
    ctx = StageContext(
        stage="backbone",
        cell=BaseCell(backbone="smolvla", suite="spatial"),
        cell_id="backbone=smolvla,suite=spatial",
        params={"backbones.smolvla": BCFG, "data.features": FEATURES, "frames.size": 224, "train.threads": 1},
        upstream={"split": [Upstream(None, None, split)], "frames": [Upstream(None, None, frames)]},
        out=out,
        profile="p",
        profile_path=root / "profile.yaml",
        root=root,
        exploratory=False,
        freeze={},
        key="",
        store_root=tmp_path,
        typed=SimpleNamespace(
            backbones={"smolvla": SMOLVLA},
            data=SimpleNamespace(features=DataFeatures(**FEATURES)),
            frames=SimpleNamespace(size=224),
            train=SimpleNamespace(threads=1),
        ),
    )
    return root, ctx


def test_a_shipped_base_is_checked_then_copied(tmp_path):
    split, frames = _upstream(tmp_path)
    root, ctx = _repo(tmp_path, split, frames)
    backbone.take_shipped(ctx, "smolvla", "spatial", SMOLVLA)
    assert (ctx.out / "base.safetensors").read_bytes() == (root / "bases" / "smolvla-spatial.safetensors").read_bytes()
    doc = json.loads((ctx.out / "base.json").read_text())
    assert (
        doc["trained_here"] is False
        and doc["cuda_dtype"] == "bf16"
        and doc["shipped"]["manifest"] == "bases/manifest.json"
        and doc["recipe_settings"] == {"compile_model": False, "gradient_checkpointing": False}
    )
    assert "shipped" not in doc["pretrain"] and doc["pretrain"]["steps"] == 10


def test_a_base_made_by_another_recipe_is_refused_naming_the_value(tmp_path):
    split, frames = _upstream(tmp_path)
    other = backbone.base_recipe(
        _backbone({**BCFG, "pretrain": {**BCFG["pretrain"], "steps": 20}}), DataFeatures(**FEATURES), 224
    )
    _, ctx = _repo(tmp_path, split, frames, recipe=other)
    with pytest.raises(ConfigError, match=r"recipe\.pretrain\.steps: the shipped base was made with 20") as exc:
        backbone.take_shipped(ctx, "smolvla", "spatial", SMOLVLA)
    assert "backbones.smolvla.pretrain.shipped: null" in str(exc.value) and "make bases" in str(exc.value)


def test_a_base_trained_on_other_data_is_refused(tmp_path):
    split, frames = _upstream(tmp_path)
    _, ctx = _repo(tmp_path, split, frames)
    np.save(frames / "spatial" / "cam.npy", np.ones((2, 4, 4, 3), np.uint8))  # one frame cache changed
    with pytest.raises(ConfigError, match="trained on other data"):
        backbone.take_shipped(ctx, "smolvla", "spatial", SMOLVLA)


def test_a_tampered_file_is_refused_with_both_digests(tmp_path):
    split, frames = _upstream(tmp_path)
    root, ctx = _repo(tmp_path, split, frames)
    (root / "bases" / "smolvla-spatial.safetensors").write_bytes(b"tampered")
    with pytest.raises(ConfigError, match="is not the manifest's") as exc:
        backbone.take_shipped(ctx, "smolvla", "spatial", SMOLVLA)
    assert "git checkout bases" in str(exc.value)
    assert not (ctx.out / "base.safetensors").exists()


def test_a_base_missing_from_the_manifest_is_one_line(tmp_path):
    split, frames = _upstream(tmp_path)
    _, ctx = _repo(tmp_path, split, frames)
    with pytest.raises(ConfigError, match=r"bases\.pi05/spatial: no such base"):
        backbone.take_shipped(ctx, "pi05", "spatial", SMOLVLA)


def test_the_committed_files_are_what_the_manifest_says():
    manifest = json.loads(MANIFEST.read_text())
    assert manifest["format"] == backbone.SHIPPED_FORMAT
    assert sorted(manifest["bases"]) == ["pi05/object", "pi05/spatial", "smolvla/object", "smolvla/spatial"]
    for entry in manifest["bases"].values():
        path = MANIFEST.parent / entry["file"]
        assert path.stat().st_size == entry["size"] and sha256_file(path) == entry["sha256"]
        assert entry["loss"]["last_20_mean"] < entry["loss"]["first"]  # they were trained


@pytest.mark.parametrize("profile", ["smoke", "tour"])
def test_the_profiles_ask_for_the_recipe_the_bases_were_made_with(tmp_path, profile):
    """An edit to a base's recipe in a profile must come with `make bases` (or shipped: null)."""
    ws = Workspace(ROOT, profile, store_root=tmp_path / "store")
    manifest = json.loads(MANIFEST.read_text())
    for node in ws.nodes["backbone"]:
        name, suite = node.cell.backbone, node.cell.suite
        typed = ws.profile.typed
        assert typed.backbones[name].pretrain.shipped == "bases/manifest.json"
        asked = backbone.base_recipe(typed.backbones[name], typed.data.features, typed.frames.size)
        assert manifest["bases"][f"{name}/{suite}"]["recipe"] == asked
