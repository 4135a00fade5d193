"""The input lock from a local hub cache in huggingface_hub's layout (`--from-cache`): every remote
input of the paper profile (and what the checkpoints load in turn) resolved to a commit, datasets
as lerobot resolves them, only the files the code reads, with the safetensors headers' dtypes and
each checkpoint's config checked by the installed lerobot; `run` refuses an unlocked profile
before doing anything. The hub path is in test_lock_hub.py."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest
import yaml

from graftbench import hub, lock, standins
from graftbench.engine.errors import ConfigError
from graftbench.profile_schema import Profile
from tests import hubfake
from tests.conftest import ROOT

PAPER = yaml.safe_load((ROOT / "profiles" / "paper.yaml").read_text())
QUIET = {"log": lambda *a: None}


@pytest.fixture
def hub_cache(tmp_path):
    home = tmp_path / "hf"
    hubfake.paper_repos(home, PAPER)
    return home


def _datasets_only(**suite) -> dict:
    prof = json.loads(json.dumps(PAPER))
    prof["backbones"] = {b: {**cfg, "variant": "tiny"} for b, cfg in prof["backbones"].items()}
    prof["encoders"] = {n: {**cfg, "pretrained": False} for n, cfg in prof["encoders"].items()}
    prof["data"]["suites"] = {"spatial": {**prof["data"]["suites"]["spatial"], **suite}}
    return prof


def test_the_paper_profile_has_ten_remote_inputs_once_locked(hub_cache, repo):
    doc = lock.lock(Profile.model_validate(PAPER), "paper", repo, hf_home=hub_cache, **QUIET)
    inputs = doc["inputs"]
    assert set(inputs) >= {
        "lerobot/libero_spatial_image",
        "lerobot/libero_object_image",
        "lerobot/smolvla_base",
        "lerobot/pi05_base",
        "HuggingFaceTB/SmolVLM2-500M-Video-Instruct",
        lock.PI05_TOKENIZER,
    }
    assert len(inputs) == 10  # + the four timm weight repositories
    assert doc["format"] == lock.FORMAT == 2
    assert all(lock.COMMIT.fullmatch(e["revision"]) for e in inputs.values())
    spatial = inputs["lerobot/libero_spatial_image"]
    assert spatial["repo_type"] == "dataset" and spatial["codebase_version"] == "v3.0"
    assert spatial["files"]["meta/info.json"]["size"] == len(hubfake.info_json())
    assert doc["total_bytes"] == sum(f["size"] for e in inputs.values() for f in e["files"].values())
    assert lock.lock_path(repo, "paper").is_file()
    assert not any(e.get("standin") for e in inputs.values())  # no standins.json in this cache


def test_only_the_files_the_code_reads_are_locked(hub_cache, repo):
    inputs = lock.lock(Profile.model_validate(PAPER), "paper", repo, hf_home=hub_cache, **QUIET)["inputs"]
    every = {rel for e in inputs.values() for rel in e["files"]}
    for repo_id, entry in inputs.items():  # the real repositories' unread files, placeholders here
        unread = set(standins.UNREAD.get(repo_id, ())) | {"README.md", "policy_preprocessor.json"}
        unread |= set(standins.UNREAD["timm"]) if entry["reads"] == "timm" else set()
        assert not set(entry["files"]) & unread, (repo_id, set(entry["files"]) & unread)
    assert not any(rel.startswith("onnx/") for rel in every)
    assert set(inputs[hubfake.SMOLVLM]["files"]) == {
        "config.json",
        "tokenizer.json",
        "tokenizer_config.json",
        "processor_config.json",
        "chat_template.jinja",
    }
    assert set(inputs[hubfake.PALIGEMMA]["files"]) == {"config.json", "tokenizer.json", "tokenizer_config.json"}
    assert set(inputs[hubfake.SMOLVLA]["files"]) == {"config.json", "model.safetensors"}
    assert inputs[hubfake.SMOLVLA]["allow_patterns"] == list(hub.READS["checkpoint"])
    for repo_id in hubfake.encoder_repos(PAPER):
        assert set(inputs[repo_id]["files"]) == {"config.json", "model.safetensors"}


def test_safetensors_dtypes_and_parameters_come_from_the_header(hub_cache, repo):
    inputs = lock.lock(Profile.model_validate(PAPER), "paper", repo, hf_home=hub_cache, **QUIET)["inputs"]
    assert inputs[hubfake.SMOLVLA]["safetensors"] == {
        "model.safetensors": {"dtypes": {"BF16": 12, "F32": 3}, "parameters": 15}
    }
    assert inputs[hubfake.PI05]["safetensors"]["model.safetensors"] == {"dtypes": {"F32": 15}, "parameters": 15}
    assert "safetensors" not in inputs[hubfake.PALIGEMMA]  # its weight shards are not read, nor parsed
    config = inputs[hubfake.SMOLVLA]["config"]
    assert config["class"] == "SmolVLAConfig" and config["lerobot"] == "0.6.1"


# ---- datasets, as lerobot 0.6 resolves them ----------------------------------------------------
def test_lerobot_s_codebase_version_and_converter_are_the_ones_named():
    import importlib.util

    from lerobot.datasets.dataset_metadata import CODEBASE_VERSION

    from graftbench.data import lerobot_io

    assert lerobot_io.CODEBASE == CODEBASE_VERSION
    assert importlib.util.find_spec("lerobot.scripts.convert_dataset_v21_to_v30") is not None


@pytest.mark.parametrize(
    "refs, chosen",
    [
        ({"main"}, "main"),
        ({"main", "v3.0"}, "v3.0"),
        ({"main", "v2.1", "v3.0"}, "v3.0"),
        ({"main", "v3"}, "v3"),  # packaging: v3 == v3.0, as lerobot's get_safe_version compares
        ({"main", "v2.1"}, "main"),  # an older tag only: main decides, by its meta/info.json
        ({"main", "v3.1"}, "main"),  # newer than lerobot 0.6 reads
        ({"main", "not-a-version", "refs/pr/1"}, "main"),
    ],
)
def test_the_dataset_ref_follows_lerobot_s_rule(refs, chosen):
    assert lock.dataset_ref({r: "0" * 40 for r in refs}) == chosen


def test_v3_on_main(tmp_path, repo):
    commit = hubfake.repo(tmp_path / "hf", "dataset", hubfake.SPATIAL, hubfake.dataset_files())
    entry = lock.lock(Profile.model_validate(_datasets_only()), "p", repo, hf_home=tmp_path / "hf", **QUIET)["inputs"][
        hubfake.SPATIAL
    ]
    assert entry["revision"] == commit and entry["resolved_from"] == "main"
    assert "README.md" not in entry["files"] and "data/chunk-000/file-000.parquet" in entry["files"]


@pytest.mark.parametrize("legacy", ["v2.0", "v2.1"])
def test_main_at_v2_with_a_v3_tag_resolves_to_the_tag(tmp_path, repo, legacy):
    home = tmp_path / "hf"
    main = hubfake.repo(home, "dataset", hubfake.SPATIAL, hubfake.legacy_files(legacy), ["main"])
    tagged = hubfake.repo(home, "dataset", hubfake.SPATIAL, hubfake.dataset_files(), ["v3.0"], replace=False)
    entry = lock.lock(Profile.model_validate(_datasets_only()), "p", repo, hf_home=home, **QUIET)["inputs"][
        hubfake.SPATIAL
    ]
    assert entry["revision"] == tagged != main and entry["resolved_from"] == "v3.0"
    assert "meta/episodes.jsonl" not in entry["files"]  # nothing of main's v2 layout


@pytest.mark.parametrize(
    "legacy, route",
    [
        ("v2.1", "python -m lerobot.scripts.convert_dataset_v21_to_v30 --repo-id=lerobot/libero_spatial_image"),
        ("v2.0", "lerobot.datasets.v21.convert_dataset_v20_to_v21 --repo-id=lerobot/libero_spatial_image"),
    ],
)
def test_a_v2_only_dataset_is_refused_with_lerobot_s_route(tmp_path, repo, legacy, route):
    home = tmp_path / "hf"
    hubfake.repo(home, "dataset", hubfake.SPATIAL, hubfake.legacy_files(legacy), ["main", legacy])
    with pytest.raises(ConfigError) as err:
        lock.lock(Profile.model_validate(_datasets_only()), "p", repo, hf_home=home, **QUIET)
    msg = str(err.value)
    assert msg.startswith("lerobot/libero_spatial_image@main (") and "\n" not in msg
    assert f"codebase_version '{legacy}', but lerobot 0.6 reads v3.0" in msg and "no v3.0 tag" in msg
    assert route in msg
    if legacy == "v2.0":  # two steps: to v2.1 with an older lerobot, then this lerobot's converter
        assert "lerobot<0.4" in msg and "convert_dataset_v21_to_v30" in msg
    assert not lock.lock_path(repo, "p").exists()


def test_a_dataset_revision_pinned_in_the_profile_is_locked_as_given(tmp_path, repo):
    home = tmp_path / "hf"
    main = hubfake.repo(home, "dataset", hubfake.SPATIAL, hubfake.dataset_files(), ["main"])
    hubfake.repo(home, "dataset", hubfake.SPATIAL, hubfake.dataset_files(cameras=("a", "b")), ["v3.0"], replace=False)
    entry = lock.lock(Profile.model_validate(_datasets_only(revision=main)), "p", repo, hf_home=home, **QUIET)[
        "inputs"
    ][hubfake.SPATIAL]
    assert entry["revision"] == main and entry["resolved_from"] == "profile"


def test_a_dataset_without_the_profile_s_cameras_is_refused_at_lock_time(tmp_path, repo):
    home = tmp_path / "hf"
    hubfake.repo(home, "dataset", hubfake.SPATIAL, hubfake.dataset_files(cameras=("observation.images.front",)))
    with pytest.raises(ConfigError, match="data.features.cameras: dataset lerobot/libero_spatial_image@"):
        lock.lock(Profile.model_validate(_datasets_only()), "p", repo, hf_home=home, **QUIET)


# ---- checkpoint configs, parsed by the installed lerobot -----------------------------------------
def _pi05_config(**edit) -> str:
    doc = json.loads(hubfake.policy_config("pi05"))
    for key, value in edit.items():
        if value is None:
            doc.pop(key)
        else:
            doc[key] = value
    return json.dumps(doc)


@pytest.mark.parametrize(
    "edit, named",
    [
        (
            {"brand_new_field": 1, "another_one": True},
            "another_one, brand_new_field: unknown to lerobot 0.6.1's PI05Config",
        ),
        ({"type": "pi07"}, "type: 'pi07' is not a policy type of lerobot 0.6.1"),
        ({"chunk_size": "fifty"}, "lerobot 0.6.1's PI05Config does not decode it: `chunk_size`"),
    ],
)
def test_a_checkpoint_config_lerobot_cannot_read_is_one_line(tmp_path, repo, edit, named):
    home = tmp_path / "hf"
    hubfake.paper_repos(home, PAPER, pi05_config=_pi05_config(**edit))
    with pytest.raises(ConfigError) as err:
        lock.lock(Profile.model_validate(PAPER), "paper", repo, hf_home=home, **QUIET)
    msg = str(err.value)
    assert msg.startswith("lerobot/pi05_base@") and "/config.json: " in msg and "\n" not in msg
    assert named in msg
    assert "saved by lerobot 0.6.1 or older, or upgrade lerobot" in msg


def test_a_config_without_optional_fields_is_locked_with_what_lerobot_filled_in(tmp_path, repo):
    home = tmp_path / "hf"
    hubfake.paper_repos(home, PAPER, pi05_config=_pi05_config(chunk_size=None, compile_model=None))
    config = lock.lock(Profile.model_validate(PAPER), "paper", repo, hf_home=home, **QUIET)["inputs"][hubfake.PI05][
        "config"
    ]
    assert config["defaulted"] == ["chunk_size", "compile_model"]


def test_a_missing_required_field_is_named(tmp_path):
    """A config class with a field that has no default (as a newer lerobot could add): a
    config.json without it is named before lerobot's decoder runs."""
    import dataclasses

    from lerobot.configs.policies import PreTrainedConfig

    name = "graftbench_test_required"
    if name not in PreTrainedConfig.get_known_choices():

        @PreTrainedConfig.register_subclass(name)
        @dataclasses.dataclass
        class Required(PreTrainedConfig):
            width: int = dataclasses.field(kw_only=True)  # no default: required

    (tmp_path / "config.json").write_text(json.dumps({"type": name}))
    with pytest.raises(ConfigError, match="config.json: width: required by lerobot 0.6.1's Required and missing"):
        lock.check_policy_config(tmp_path / "config.json", "org/ckpt@0123456789ab")


# ---- a cache that lacks something, and the run-time checks ---------------------------------------
def test_a_repository_missing_from_the_cache_says_what_to_download(hub_cache, repo):
    shutil.rmtree(standins.repo_folder(hub_cache, "model", hubfake.PALIGEMMA))
    with pytest.raises(ConfigError) as err:
        lock.lock(Profile.model_validate(PAPER), "paper", repo, hf_home=hub_cache, **QUIET)
    msg = str(err.value)
    assert "google/paligemma-3b-pt-224: not in this hub cache" in msg
    assert (
        "hf download google/paligemma-3b-pt-224 --include 'config.json'" in msg and "--include 'tokenizer.json'" in msg
    )


def test_an_unlocked_or_tag_locked_profile_is_refused_before_any_work(hub_cache, repo):
    def graftbench(*argv):
        return subprocess.run(
            [sys.executable, "-m", "graftbench.cli", *argv, "--root", str(repo), "--store", str(repo / "store")],
            capture_output=True,
            text=True,
            cwd=repo,
        )

    proc = graftbench("run", "--profile", "paper", "--dry-run")
    assert proc.returncode == 2 and "no lock" in proc.stderr and "graftbench lock --profile paper" in proc.stderr
    assert "would run" not in proc.stderr and "Traceback" not in proc.stderr
    done = graftbench("lock", "--profile", "paper", "--from-cache", str(hub_cache))
    assert done.returncode == 0, done.stderr
    assert "10 repositories, " in done.stderr and " bytes); to download 0 B into " in done.stderr
    assert "lerobot/libero_spatial_image@" in done.stderr and "(v3.0)" in done.stderr
    assert "would run fetch" in graftbench("run", "--profile", "paper", "--dry-run").stderr
    path = lock.lock_path(repo, "paper")
    doc = json.loads(path.read_text())
    doc["inputs"]["lerobot/pi05_base"]["revision"] = "main"
    path.write_text(json.dumps(doc))
    proc = graftbench("run", "--profile", "paper", "--dry-run")
    assert proc.returncode == 2 and "'main' is not a 40-hex commit" in proc.stderr
    path.write_text(json.dumps({**doc, "format": 1}))  # a lock of the previous format
    proc = graftbench("run", "--profile", "paper", "--dry-run")
    assert proc.returncode == 2 and "format: written by lock format 1; this graftbench reads format 2" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_a_drifted_file_is_named_with_both_digests(hub_cache, repo):
    doc = lock.lock(Profile.model_validate(PAPER), "paper", repo, hf_home=hub_cache, **QUIET)
    entry = lock.RemoteInput("lerobot/smolvla_base", "model", "backbones.smolvla")
    _, folder = lock.cached_snapshot(hub_cache, entry)
    lock.verify_files(doc, "lerobot/smolvla_base", folder)
    (folder / "model.safetensors").resolve().write_text("changed")
    with pytest.raises(ConfigError, match="locked sha256 [0-9a-f]{64}, found [0-9a-f]{64}"):
        lock.verify_files(doc, "lerobot/smolvla_base", folder)


def test_unread_extra_files_are_ignored_and_readable_ones_refused(hub_cache, repo):
    """A user who downloaded a whole repository: its weights and onnx/ do not matter; a file the
    code would read (AutoTokenizer picks up tokenizer.model) that the lock does not list does."""
    doc = lock.lock(Profile.model_validate(PAPER), "paper", repo, hf_home=hub_cache, **QUIET)
    _, folder = lock.cached_snapshot(hub_cache, lock.RemoteInput(hubfake.SMOLVLM, "model", "vlm"))
    assert (folder / "onnx" / "vision_encoder.onnx").is_file()  # the placeholders are in the snapshot
    (folder / "onnx" / "extra_export.onnx").write_text("a fuller download")
    lock.verify_files(doc, hubfake.SMOLVLM, folder)
    (folder / "tokenizer.model").write_text("a sentencepiece model the lock never saw")
    with pytest.raises(
        ConfigError, match="tokenizer.model: .*locked sha256 none \\(not in the lock, and the code may read it\\)"
    ):
        lock.verify_files(doc, hubfake.SMOLVLM, folder)


def test_the_smoke_profile_has_no_remote_input():
    assert (
        lock.remote_inputs(Profile.model_validate(yaml.safe_load((ROOT / "profiles" / "smoke.yaml").read_text()))) == []
    )


def test_each_role_reads_what_its_loader_reads():
    """The allow_patterns select the loaders' files by huggingface_hub's own filter."""
    names = [
        "config.json",
        "model.safetensors",
        "onnx/config.json",
        "onnx/model.onnx",
        "model-00001-of-00003.safetensors",
        "model.safetensors.index.json",
        "tokenizer.json",
        "tokenizer.model",
        "README.md",
        "meta/info.json",
        "meta/episodes/chunk-000/file-000.parquet",
        "data/chunk-000/file-000.parquet",
        "videos/observation.images.image/chunk-000/file-000.mp4",
        "images/x.png",
    ]
    assert hub.select(names, hub.READS["checkpoint"]) == ["config.json", "model.safetensors"]
    assert hub.select(names, hub.READS["tokenizer"]) == ["config.json", "tokenizer.json", "tokenizer.model"]
    assert hub.select(names, hub.READS["dataset"]) == [
        "data/chunk-000/file-000.parquet",
        "meta/episodes/chunk-000/file-000.parquet",
        "meta/info.json",
        "videos/observation.images.image/chunk-000/file-000.mp4",
    ]


@pytest.mark.parametrize(
    "broken, said",
    [
        ({"meta/info.json": "{not json"}, "meta/info.json: not JSON"),
        ({"model.safetensors": b"\xff" * 16}, "model.safetensors: not a readable safetensors file"),
    ],
)
def test_an_unreadable_metadata_file_is_one_line(tmp_path, repo, broken, said):
    home = tmp_path / "hf"
    hubfake.paper_repos(home, PAPER)
    target = hubfake.SPATIAL if "meta/info.json" in broken else hubfake.SMOLVLA
    repo_type = "dataset" if target == hubfake.SPATIAL else "model"
    files = hubfake.dataset_files() if target == hubfake.SPATIAL else hubfake.checkpoint_files("smolvla")
    hubfake.repo(home, repo_type, target, {**files, **broken}, ["v3.0" if target == hubfake.SPATIAL else "main"])
    with pytest.raises(ConfigError) as err:
        lock.lock(Profile.model_validate(PAPER), "paper", repo, hf_home=home, **QUIET)
    assert said in str(err.value) and str(err.value).startswith(target + "@"), str(err.value)
