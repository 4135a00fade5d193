"""The paper path offline: stand-ins in huggingface_hub's cache layout, remote inputs loaded at
their locked commit with their files checked, and (slow) one real-size SmolVLA P1 cell of the
rehearsal profile end to end through the offline hub cache."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from graftbench import lock, remote, standins
from graftbench.engine.errors import ConfigError
from graftbench.engine.hashing import sha256_file
from graftbench.profile_schema import Profile
from tests.conftest import ROOT, copy_study


@pytest.fixture
def offline_cache(tmp_path, monkeypatch):
    """An empty hub cache that huggingface_hub reads (offline) for the duration of a test."""
    from huggingface_hub import constants

    home = tmp_path / "hf"
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(home / "hub"))
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    return home


def _stage(tmp_path, files: dict[str, str]) -> Path:
    staged = tmp_path / "staged"
    for rel, text in files.items():
        (staged / rel).parent.mkdir(parents=True, exist_ok=True)
        (staged / rel).write_text(text)
    return staged


def _lock(root: Path, profile: str, hf_home: Path, repo_id: str, repo_type: str = "model") -> dict:
    commit, folder = lock.cached_snapshot(hf_home, lock.RemoteInput(repo_id, repo_type, "test"))
    entry = {"repo_type": repo_type, "revision": commit, "resolved_from": "main", "role": "t", "reads": "vlm"}
    entry |= {"allow_patterns": ["*"], "files": lock.file_digests(folder)}
    doc = {"format": lock.FORMAT, "profile": profile, "inputs": {repo_id: entry}}
    lock.lock_path(root, profile).parent.mkdir(parents=True, exist_ok=True)
    lock.lock_path(root, profile).write_text(json.dumps(doc))
    return doc


def test_published_stand_in_has_the_hub_layout_and_a_content_commit(tmp_path, offline_cache):
    files = {"config.json": "{}", "sub/model.safetensors": "weights"}
    commit = standins.publish(offline_cache, "model", "org/name", _stage(tmp_path, files))
    repo = offline_cache / "hub" / "models--org--name"
    assert (repo / "refs" / "main").read_text() == commit and lock.COMMIT.fullmatch(commit)
    link = repo / "snapshots" / commit / "sub" / "model.safetensors"
    assert link.is_symlink() and not os.path.isabs(os.readlink(link)) and link.read_text() == "weights"
    assert commit == standins.standin_commit({rel: sha256_file(repo / "snapshots" / commit / rel) for rel in files})
    # the same bytes: the same commit; one byte more: another
    again = standins.publish(offline_cache, "model", "org/name", _stage(tmp_path / "b", files))
    assert again == commit
    changed = standins.publish(
        offline_cache, "model", "org/name", _stage(tmp_path / "c", {**files, "config.json": "{ }"})
    )
    assert changed != commit
    # a second snapshot beside the first, under a tag (refs/v3.0), as a cached tag is laid out
    tagged = standins.publish(
        offline_cache, "model", "org/name", _stage(tmp_path / "d", {"x.json": "{}"}), ["v3.0"], replace=False
    )
    assert (repo / "refs" / "v3.0").read_text() == tagged and (repo / "refs" / "main").read_text() == changed
    assert (repo / "snapshots" / changed).is_dir() and (repo / "snapshots" / tagged / "x.json").is_file()


def test_the_dataset_stand_ins_cover_two_layouts_and_lock_as_lerobot_resolves_them(tmp_path):
    """spatial: main at v2.0 and the v3.0 dataset under a v3.0 tag; object: v3.0 on main. The lock
    from their cache takes the tag, then main, marks both stand-ins, and skips the placeholders."""
    from graftbench.data import lerobot_io

    home = tmp_path / "hf"
    record = standins.write(home, [standins.SPATIAL, standins.OBJECT], log=lambda *a: None)
    spatial = standins.repo_folder(home, "dataset", standins.SPATIAL)
    refs = record[standins.SPATIAL]["refs"]
    assert set(refs) == {"main", "v3.0"} and refs["v3.0"] == record[standins.SPATIAL]["commit"] != refs["main"]
    main_info = json.loads((spatial / "snapshots" / refs["main"] / "meta" / "info.json").read_text())
    assert main_info["codebase_version"] == "v2.0" and main_info["features"]["observation.state"]["shape"] == [8]
    assert (spatial / "snapshots" / refs["v3.0"] / "README.md").is_file()  # an unread placeholder
    lerobot_io.info(spatial / "snapshots" / refs["v3.0"])  # the tag holds what lerobot 0.6 reads
    assert set(record[standins.OBJECT]["refs"]) == {"main"}
    prof = yaml.safe_load((ROOT / "profiles" / "rehearsal.yaml").read_text())
    prof["backbones"] = {b: {**cfg, "variant": "tiny"} for b, cfg in prof["backbones"].items()}
    prof["encoders"] = {n: {**cfg, "pretrained": False} for n, cfg in prof["encoders"].items()}
    doc = lock.lock(Profile.model_validate(prof), "datasets", tmp_path, hf_home=home, log=lambda *a: None)
    got = doc["inputs"]
    assert got[standins.SPATIAL]["resolved_from"] == "v3.0" and got[standins.SPATIAL]["revision"] == refs["v3.0"]
    assert got[standins.OBJECT]["resolved_from"] == "main"
    assert all(standins.is_standin(e) and "README.md" not in e["files"] for e in got.values())


def test_the_vlm_and_tokenizer_stand_ins_carry_unread_files_the_lock_skips(tmp_path):
    """SmolVLM2's weights and onnx/ exports, PaliGemma's weight shards: in the stand-in snapshots
    under their real names, never in the lock (what SmolVLA and pi0.5 load in turn)."""
    from graftbench import hub
    from graftbench.lock import resolve

    home = tmp_path / "hf"
    standins.write(home, [standins.SMOLVLM, standins.PALIGEMMA], log=lambda *a: None)
    source = hub.CacheSource(home, "graftbench lock")
    for repo_id, reads in ((standins.SMOLVLM, "vlm"), (standins.PALIGEMMA, "tokenizer")):
        entry = lock.RemoteInput(repo_id, "model", f"backbones.x ({reads})", reads)
        plan, _ = resolve._plan(entry, source, None, "profile")  # a model's plan reads no profile
        snapshot = set(source.listing(entry, plan.commit))
        assert set(standins.UNREAD[repo_id]) <= snapshot  # the placeholders are there
        assert not set(plan.listed) & set(standins.UNREAD[repo_id]), set(plan.listed) & set(standins.UNREAD[repo_id])
        assert plan.skipped == len(standins.UNREAD[repo_id]) and "config.json" in plan.listed


def test_a_locked_input_loads_at_its_commit_through_snapshot_download(tmp_path, offline_cache):
    standins.publish(offline_cache, "model", "org/name", _stage(tmp_path, {"config.json": "{}"}))
    doc = _lock(tmp_path, "p", offline_cache, "org/name")
    with remote.pinned(tmp_path, "p"):
        folder = remote.folder("org/name")
        assert folder.name == doc["inputs"]["org/name"]["revision"] and (folder / "config.json").is_file()
        with pytest.raises(ConfigError, match="other/repo: not locked"):
            remote.folder("other/repo")
    assert not remote.active()


def test_drift_tag_and_missing_snapshot_are_one_line_each(tmp_path, offline_cache):
    standins.publish(offline_cache, "model", "org/name", _stage(tmp_path, {"config.json": "{}"}))
    doc = _lock(tmp_path, "p", offline_cache, "org/name")
    path = lock.lock_path(tmp_path, "p")
    commit = doc["inputs"]["org/name"]["revision"]
    blob = (offline_cache / "hub" / "models--org--name" / "snapshots" / commit / "config.json").resolve()
    blob.write_text('{"drifted": 1}')
    with remote.pinned(tmp_path, "p"), pytest.raises(ConfigError) as err:
        remote.folder("org/name")
    assert "config.json" in str(err.value) and str(err.value).count("sha256") == 1
    assert len([d for d in str(err.value).split() if lock.COMMIT.fullmatch(d[:40]) and len(d.strip(",")) == 64]) == 2
    doc["inputs"]["org/name"]["revision"] = "v1.0"
    path.write_text(json.dumps(doc))
    with remote.pinned(tmp_path, "p"), pytest.raises(ConfigError, match="'v1.0' is not a 40-hex commit"):
        remote.folder("org/name")
    doc["inputs"]["org/name"]["revision"] = "f" * 40
    path.write_text(json.dumps(doc))
    with remote.pinned(tmp_path, "p"), pytest.raises(ConfigError, match="not in this hub cache") as err:
        remote.folder("org/name")
    assert "\n" not in str(err.value) and "hf download org/name --revision ffff" in str(err.value)


def test_the_rehearsal_profile_reads_the_paper_inputs():
    rehearsal = yaml.safe_load((ROOT / "profiles" / "rehearsal.yaml").read_text())
    paper = yaml.safe_load((ROOT / "profiles" / "paper.yaml").read_text())
    assert {e.repo_id for e in lock.remote_inputs(Profile.model_validate(rehearsal))} == {
        e.repo_id for e in lock.remote_inputs(Profile.model_validate(paper))
    }
    assert set(standins.parts()) >= {e.repo_id for e in lock.remote_inputs(Profile.model_validate(paper))} | {
        standins.SMOLVLM,
        standins.PALIGEMMA,
    }
    for key in ("frames", "split", "latency"):
        assert (
            rehearsal[key]["size" if key != "split" else "chunk"] == paper[key]["size" if key != "split" else "chunk"]
        )
    assert rehearsal["train"]["encoder_input"] == 224 and rehearsal["backbones"]["pi05"]["pool_grid"] == 16
    assert rehearsal["backbones"]["pi05"]["batch"] == {"micro": 2, "accumulation": 4}
    assert rehearsal["train"]["precision"] == paper["train"]["precision"]


# ---- the CI slice: one real-size SmolVLA P1 cell through the offline hub cache ---------------
SLICE_REPOS = [standins.SPATIAL, standins.SMOLVLA, standins.timm_repo("siglip_base")]


def _slice_profile() -> dict:
    prof = yaml.safe_load((ROOT / "profiles" / "rehearsal.yaml").read_text())
    prof["name"] = "slice"
    prof["data"]["suites"] = {"spatial": prof["data"]["suites"]["spatial"]}
    pi05 = {k: v for k, v in prof["backbones"]["pi05"].items() if k != "layers"}
    prof["backbones"]["pi05"] = {**pi05, "variant": "tiny"}  # bound constants stay; not a remote input, not run
    for name, cfg in prof["encoders"].items():
        if name not in ("native", "siglip_base"):
            cfg["pretrained"] = False
    prof["train"]["steps"] = 1
    prof["train"]["threads"] = 1
    prof["features"]["threads"] = 1
    prof["matrix"] = {
        "bases": [{"backbone": "smolvla", "suite": "spatial"}],
        "features": [{"encoder": "siglip_base", "suite": "spatial"}],
        "runs": [{"protocol": "P1", "backbone": "smolvla", "suite": "spatial", "encoder": "siglip_base", "seed": 42}],
    }
    return prof


@pytest.mark.slow
def test_ci_slice_real_size_smolvla_p1_through_the_offline_hub_cache(tmp_path):
    """Stand-ins (kept across runs under $GRAFTBENCH_CACHE/standins-hub, or the folder
    $GRAFTBENCH_STANDINS_HUB names, e.g. the rehearsal's), lock from the cache, run to the
    results log with HF_HUB_OFFLINE=1: the released-checkpoint loaders, the lock checks, 224 px
    encoder input, the 8x8 grid of a real SmolVLA; the row shows the real sizes."""
    from graftbench.backbones.generated import cache_root

    hf_home = Path(os.environ.get("GRAFTBENCH_STANDINS_HUB") or cache_root() / "standins-hub")
    standins.write(hf_home, SLICE_REPOS, log=lambda *a: None)
    repo = tmp_path / "repo"
    repo.mkdir()
    copy_study(repo)
    (repo / "profiles" / "slice.yaml").write_text(yaml.safe_dump(_slice_profile(), sort_keys=False))
    env = dict(os.environ, HF_HOME=str(hf_home), HF_HUB_OFFLINE="1", PYTHONPATH=os.pathsep.join(sys.path))

    def graftbench(*argv):
        return subprocess.run(
            [sys.executable, "-m", "graftbench.cli", *argv, "--root", str(repo), "--store", str(tmp_path / "store")],
            capture_output=True,
            text=True,
            cwd=repo,
            env=env,
        )

    refused = graftbench("run", "--profile", "slice", "--dry-run")
    assert refused.returncode == 2 and "graftbench lock --profile slice" in refused.stderr
    locked = graftbench("lock", "--profile", "slice", "--from-cache", str(hf_home))
    assert locked.returncode == 0, locked.stderr
    done = graftbench("run", "--profile", "slice", "evaluate", "--results", str(tmp_path / "results"))
    assert done.returncode == 0, done.stderr[-3000:]
    (row,) = (json.loads(line) for line in (tmp_path / "results" / "slice" / "runs.jsonl").read_text().splitlines())
    assert row["trainable_params"] == 739_776 and row["token_grid"] == "64x960"
    # the stand-in's bf16/fp32 mix, cast at load to the CPU compute dtype (fp32) and recorded
    assert row["compute_dtype"] == "fp32" and row["notes"]["train"]["compute_dtype"] == "fp32"
    load = row["notes"]["train"]["backbone_load"]
    assert set(load["file"]) == {"BF16", "F32"} and set(load["held"]) == {"F32"}
    base = json.loads(next((tmp_path / "store" / "objects").glob("*/out/base.json")).read_text())
    assert base["cuda_dtype"] == "bf16" and base["stored_dtypes"] == load["file"]
    assert base["recipe_settings"]["compile_model"] is False and row["backbone_settings"]["compile_model"] is False
    assert isinstance(base["released_settings"], dict)  # what the stand-in's config.json says of them
    datasets = json.loads(next((tmp_path / "store" / "objects").glob("*/out/datasets.json")).read_text())
    assert (
        datasets["spatial"]["revision"]
        == json.loads(lock.lock_path(repo, "slice").read_text())["inputs"][standins.SPATIAL]["revision"]
    )


# ---- the released layouts and sizes ---------------------------------------------------------
# public file metadata of the released model.safetensors files
PI05_RELEASED = {"bytes": 14_467_165_872, "tensors": 812}
SMOLVLA_RELEASED = {"bytes": 906_712_520}


def _file_size(entries, metadata) -> int:
    """The size of the safetensors file of a layout: the 8-byte length, the compact JSON header
    padded to 8 bytes, the data (what `safetensors_stream.write` writes; the test below checks)."""
    import torch

    from graftbench import safetensors_stream

    header = {"__metadata__": dict(sorted(metadata.items()))} if metadata else {}
    offset = 0
    for name, dtype, shape in safetensors_stream.file_order(entries):
        size = torch.Size(shape).numel() * torch.empty((), dtype=dtype).element_size()
        span = [offset, offset + size]
        header[name] = {"dtype": safetensors_stream.NAME[dtype], "shape": list(shape), "data_offsets": span}
        offset += size
    text = len(json.dumps(header, separators=(",", ":"), ensure_ascii=False).encode())
    return 8 + text + (-text % 8) + offset


def _values(entries) -> dict:
    import torch

    out: dict = {}
    for _, dtype, shape in entries:
        out[dtype] = out.get(dtype, 0) + torch.Size(shape).numel()
    return out


def _meta_pi05(tiny: bool = False):
    from lerobot.policies.pi05 import PI05Config, PI05Policy

    if not tiny:
        return standins._empty(PI05Policy, PI05Config(dtype="float32", **standins._released_features(32, 32, 3, 224)))
    from graftbench.backbones.pi05 import tiny_pi05

    with tiny_pi05():
        variants = {"paligemma_variant": "tiny_vlm", "action_expert_variant": "tiny_expert"}
        config = PI05Config(dtype="float32", **variants, **standins._released_features(8, 7, 2, 224))
        return standins._empty(PI05Policy, config)


def _meta_smolvla_real():
    from lerobot.policies.smolvla import SmolVLAConfig, SmolVLAPolicy

    from graftbench.backbones.smolvla.configuration import vlm_dir

    config = SmolVLAConfig(
        vlm_model_name=str(vlm_dir("real500m")), load_vlm_weights=False, **standins._released_features(6, 6, 3, 256)
    )
    return standins._empty(SmolVLAPolicy, config)


def test_a_layouts_size_is_the_size_the_stand_in_writer_writes(tmp_path):
    """`_file_size` of the layouts (the release checks below) against the files the writers write
    for the tiny policies: SmolVLA's mix of dtypes, pi0.5's layout with its tie in the metadata."""
    from tests.backbones.test_loading import _meta_smolvla

    (tmp_path / "smolvla").mkdir()
    standins._save_policy(_meta_smolvla(), tmp_path / "smolvla", [], standins.smolvla_dtype)
    written = (tmp_path / "smolvla" / "model.safetensors").stat().st_size
    assert _file_size(*standins.checkpoint_layout(_meta_smolvla(), standins.smolvla_dtype)) == written
    (tmp_path / "pi05").mkdir()
    standins.save_pi05(_meta_pi05(tiny=True), tmp_path / "pi05")
    entries, metadata = standins.pi05_layout(_meta_pi05(tiny=True))
    assert metadata == {standins.PI05_TIE[1]: standins.PI05_TIE[0]}
    assert _file_size(entries, metadata) == (tmp_path / "pi05" / "model.safetensors").stat().st_size


def test_the_pi05_stand_in_has_the_released_layout_and_size():
    """From the writer's own layout (the policy on the meta device: nothing drawn or written): 812
    tensors, all F32, 3,616,757,520 values, header and data the release's 14,467,165,872 bytes.
    openpi's names with the tie in the metadata is the one reading that fits: lerobot's names (the
    former stand-in) are 4,728 bytes over, the embedding stored instead of the head 24 bytes over,
    the tie left out of the metadata 144 bytes under. Every key maps onto the policy (the strict
    load's key check, at the real size)."""
    import torch

    from graftbench.backbones.pi05.modeling import EMBEDDING, HEAD, _remap_keys

    policy = _meta_pi05()
    entries, metadata = standins.pi05_layout(policy)
    assert len(entries) == PI05_RELEASED["tensors"] and _values(entries) == {torch.float32: 3_616_757_520}
    assert _file_size(entries, metadata) == PI05_RELEASED["bytes"]
    names = {n for n, _, _ in entries}
    assert not [n for n in names if n.startswith("model.")] and standins.PI05_TIE[1] not in names
    mapping = _remap_keys(policy, sorted(names))
    assert set(mapping) == set(policy.state_dict()) and mapping[EMBEDDING] == mapping[HEAD] == standins.PI05_TIE[0]
    float32 = lambda name: torch.float32  # noqa: E731
    head, embedding = standins.PI05_TIE
    others = {
        "lerobot's names": standins.checkpoint_layout(policy, float32, omit={EMBEDDING}),
        "the embedding stored": (standins.checkpoint_layout(policy.model, float32, omit={head})[0], {head: embedding}),
        "no tie in the metadata": standins.checkpoint_layout(policy.model, float32, omit={embedding}),
    }
    over = {why: _file_size(*layout) - PI05_RELEASED["bytes"] for why, layout in others.items()}
    assert over == {"lerobot's names": 4_728, "the embedding stored": 24, "no tie in the metadata": -144}


def test_the_smolvla_stand_in_has_the_released_dtypes_and_size():
    """From the writer's own layout at the real size: the VLM and expert BF16 but the expert's 16
    cross-attention k/v projections ([320, 320], lerobot re-creates them in fp32 after the bf16
    load), those and SmolVLA's own projections F32: the release's 906,712,520 bytes; and the
    stand-in's dtypes are what hold_in's bf16 layout holds, tensor by tensor."""
    import torch

    from graftbench.backbones.smolvla.modeling import hold_in

    policy = _meta_smolvla_real()
    entries, metadata = standins.checkpoint_layout(policy, standins.smolvla_dtype)
    assert _values(entries) == {torch.bfloat16: 446_772_624, torch.float32: 3_273_552}
    assert _file_size(entries, metadata) == SMOLVLA_RELEASED["bytes"]
    cross_kv = {
        f"model.vlm_with_expert.lm_expert.layers.{i}.self_attn.{p}_proj.weight" for i in range(1, 16, 2) for p in "kv"
    }
    assert {n for n, d, _ in entries if d == torch.float32} == cross_kv | {
        n for n, _, _ in entries if not n.startswith("model.vlm_with_expert.")
    }
    assert {s for n, _, s in entries if n in cross_kv} == {(320, 320)}
    hold_in(policy, "bf16")
    assert {n: t.dtype for n, t in policy.state_dict(keep_vars=True).items()} == {n: d for n, d, _ in entries}
