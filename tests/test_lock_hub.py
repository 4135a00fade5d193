"""The lock and the run-time loaders against the hub, offline: tests.hubfake serves tiny copies of
the paper profile's repositories through huggingface_hub.HfApi's own methods, and every failure
is huggingface_hub's own exception type, built as the installed huggingface_hub builds it, raised
at the call site where the hub raises it. Each failure must stop the command with one line
(docs/errors.md) before any large download."""

from __future__ import annotations

import errno
import json
import shutil

import pytest
import yaml

from graftbench import cli, hub, lock, remote
from graftbench.engine.errors import ConfigError, StoreError
from graftbench.profile_schema import Profile
from tests import hubfake
from tests.conftest import ROOT

PAPER = yaml.safe_load((ROOT / "profiles" / "paper.yaml").read_text())
SMALL_READS = {"config.json", "meta/info.json"}  # what may be fetched before every access check


@pytest.fixture
def fake_hub(tmp_path, monkeypatch):
    remote_home = tmp_path / "remote"
    hubfake.paper_repos(remote_home, PAPER)
    return hubfake.FakeHub(remote_home, tmp_path / "hf" / "hub", monkeypatch)


def _lock(fake_hub, repo):
    return lock.lock(Profile.model_validate(PAPER), "paper", repo, log=lambda m: fake_hub.calls.append(("log", "", m)))


def _cli_lock(repo, capsys) -> tuple[int, str]:
    code = cli.main(["lock", "--profile", "paper", "--root", str(repo)])
    return code, capsys.readouterr().err


def _one_failure_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.startswith("graftbench: ")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_the_hub_lock_fetches_only_what_the_code_reads(fake_hub, repo):
    doc = _lock(fake_hub, repo)
    calls = fake_hub.calls
    first_fetch = next(i for i, c in enumerate(calls) if c[0] in ("hf_hub_download", "download"))
    direct = {e.repo_id for e in lock.remote_inputs(Profile.model_validate(PAPER))}
    checked = [i for i, c in enumerate(calls) if c[0] == "auth_check"]
    assert {calls[i][1] for i in checked} == set(doc["inputs"])  # every repository, the two loaded in turn too
    assert all(i < first_fetch for i in checked if calls[i][1] in direct)  # the direct ones before any file
    first_download = next(i for i, c in enumerate(calls) if c[0] == "download")
    assert all(i < first_download for i in checked)  # all of them before any file beyond the small reads
    assert {c[2] for c in calls[:first_download] if c[0] == "hf_hub_download"} <= SMALL_READS
    # the total and the free disk are printed before the download starts
    total_line = next(i for i, c in enumerate(calls) if c[0] == "log" and "repositories, " in c[2])
    assert total_line < first_download and f"({doc['total_bytes']:,} bytes)" in calls[total_line][2]
    # headers read by range requests, never by downloading the file first
    parsed = {(c[1], c[2]) for c in calls[:first_download] if c[0] == "parse_safetensors_file_metadata"}
    assert (hubfake.PI05, "model.safetensors") in parsed
    # exactly the locked files were fetched: no onnx/, no weight shards, no pytorch_model.bin, no README
    fetched = set(fake_hub.downloaded())
    locked = {(r, rel) for r, e in doc["inputs"].items() for rel in e["files"]}
    assert fetched == locked
    assert not any(rel.startswith("onnx/") or rel.endswith(".bin") or "-of-" in rel for _, rel in fetched)
    # spatial's main is a v2.0 layout: its v3.0 tag was locked, and nothing of main was read
    spatial = doc["inputs"][hubfake.SPATIAL]
    assert spatial["resolved_from"] == "v3.0" and (hubfake.SPATIAL, "meta/episodes.jsonl") not in fetched
    assert doc["inputs"][hubfake.OBJECT]["resolved_from"] == "main"
    assert doc["inputs"][hubfake.SMOLVLA]["safetensors"]["model.safetensors"]["dtypes"] == {"BF16": 12, "F32": 3}


def test_the_run_reads_the_filtered_download_offline(fake_hub, repo, monkeypatch):
    """huggingface_hub's own offline snapshot_download over what the lock fetched: its cached tree
    listing names the unread files (onnx/, shards), so only the lock's allow_patterns let it
    serve the snapshot; the files are then checked against the lock."""
    from huggingface_hub import HfApi, constants
    from huggingface_hub.errors import IncompleteSnapshotError

    doc = _lock(fake_hub, repo)
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    fake_hub.calls.clear()
    with remote.pinned(repo, "paper"):
        for repo_id, entry in doc["inputs"].items():
            folder = remote.folder(repo_id)
            assert folder.name == entry["revision"] and set(entry["files"]) <= {
                p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()
            }
    assert not [c for c in fake_hub.calls if c[0] != "snapshot_download"]  # nothing reached the hub
    commit = doc["inputs"][hubfake.SMOLVLM]["revision"]
    with pytest.raises(IncompleteSnapshotError, match="onnx/"):  # without the patterns: incomplete
        fake_hub.real_snapshot_download(HfApi(), hubfake.SMOLVLM, revision=commit, local_files_only=True)


def test_a_gated_repository_is_one_line_before_any_large_download(fake_hub, repo, capsys):
    from huggingface_hub.errors import GatedRepoError

    gated = hubfake.http_error(403, "GatedRepo", hubfake.api_url(hubfake.PALIGEMMA))
    assert isinstance(gated, GatedRepoError)
    fake_hub.fail[("auth_check", hubfake.PALIGEMMA)] = gated
    code, err = _cli_lock(repo, capsys)
    line = _one_failure_line(err)
    assert code == 2, err
    assert "https://huggingface.co/google/paligemma-3b-pt-224" in line and "gated" in line
    assert "hf auth login" in line and "HF_TOKEN" in line
    assert not [c for c in fake_hub.calls if c[0] == "download"]
    assert {rel for _, rel in fake_hub.downloaded()} <= SMALL_READS
    assert not lock.lock_path(repo, "paper").exists()


def _raise(exc):
    return lambda: exc


FAILURES = [
    # (call, repository, exception, exit code, what the line says)
    (
        "auth_check",
        hubfake.SMOLVLA,
        lambda: hubfake.http_error(404, "RepoNotFound", hubfake.api_url(hubfake.SMOLVLA)),
        2,
        "lerobot/smolvla_base: not found on the hub",
    ),
    (
        "list_repo_tree",
        hubfake.PI05,
        lambda: hubfake.http_error(404, "RevisionNotFound", hubfake.api_url(hubfake.PI05, tail="tree/x")),
        2,
        "not found on the hub (a deleted tag or branch",
    ),
    (
        "hf_hub_download",
        hubfake.OBJECT,
        lambda: hubfake.http_error(
            404, "EntryNotFound", f"https://huggingface.co/{hubfake.OBJECT}/resolve/x/meta/info.json"
        ),
        2,
        "a file is missing on the hub",
    ),
    (
        "auth_check",
        "*",
        lambda: __import__("huggingface_hub.errors").errors.OfflineModeIsEnabled("offline mode is enabled"),
        2,
        "the hub cannot be reached (OfflineModeIsEnabled)",
    ),
    (
        "list_repo_refs",
        "*",
        lambda: __import__("httpx").ConnectError("[Errno -2] Name or service not known"),
        2,
        "the hub cannot be reached (ConnectError: [Errno -2] Name or service not known)",
    ),
    (
        "list_repo_refs",
        hubfake.SPATIAL,
        lambda: hubfake.http_error(503, None, hubfake.api_url(hubfake.SPATIAL, "dataset", "refs")),
        2,
        "the hub answered HTTP 503",
    ),
    (
        "list_repo_refs",
        hubfake.SPATIAL,
        lambda: hubfake.http_error(429, None, hubfake.api_url(hubfake.SPATIAL, "dataset", "refs")),
        2,
        "rate-limited: set HF_TOKEN",
    ),
    (
        "download",
        hubfake.PI05,
        lambda: OSError(errno.ENOSPC, "No space left on device"),
        4,
        "no space left while downloading lerobot/pi05_base@",
    ),
]


@pytest.mark.parametrize("call, repo_id, make, code, said", FAILURES, ids=[f[0] + ":" + f[4][:24] for f in FAILURES])
def test_each_hub_failure_is_one_line_with_its_exit_code(fake_hub, repo, capsys, call, repo_id, make, code, said):
    fake_hub.fail[(call, repo_id)] = make()
    got, err = _cli_lock(repo, capsys)
    line = _one_failure_line(err)
    assert got == code and said in line, line
    assert "(fix: " in line
    assert not lock.lock_path(repo, "paper").exists()


def test_the_real_huggingface_hub_offline_is_one_line(repo, capsys, monkeypatch):
    """No fake: HfApi itself, with HF_HUB_OFFLINE=1, raises OfflineModeIsEnabled at the first call."""
    from huggingface_hub import constants

    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    code, err = _cli_lock(repo, capsys)
    line = _one_failure_line(err)
    assert code == 2 and "the hub cannot be reached (HF_HUB_OFFLINE=1 is set)" in line
    assert "--from-cache HF_HOME" in line


def test_a_disk_too_small_for_the_download_is_refused_before_it(fake_hub, repo, capsys, monkeypatch):
    monkeypatch.setattr(hub, "free_bytes", lambda folder: 100)
    code, err = _cli_lock(repo, capsys)
    line = _one_failure_line(err)
    assert code == 4 and "and the disk has 100 B free" in line and "bytes)" in line
    assert "HF_HOME" in line
    assert not [c for c in fake_hub.calls if c[0] == "download"]


def test_a_download_that_differs_from_the_hub_s_sha256_is_refused(fake_hub, repo, monkeypatch):
    store = fake_hub._store

    def corrupting(repo_id, repo_type, commit, revision, rel, source):
        link = store(repo_id, repo_type, commit, revision, rel, source)
        if repo_id == hubfake.PI05 and rel == "model.safetensors":
            link.resolve().write_bytes(source.read_bytes()[:-1] + b"\1")  # same size, other bytes
        return link

    monkeypatch.setattr(fake_hub, "_store", corrupting)
    with pytest.raises(
        ConfigError, match="model.safetensors: lerobot/pi05_base@.*: sha256 [0-9a-f]{64}, the hub lists"
    ):
        _lock(fake_hub, repo)


def test_the_run_downloads_a_missing_locked_commit_with_the_same_checks(fake_hub, repo, tmp_path, monkeypatch):
    from huggingface_hub import constants

    doc = _lock(fake_hub, repo)
    shutil.rmtree(tmp_path / "hf" / "hub")  # another machine: the lock, an empty hub cache, hub access
    fake_hub.calls.clear()
    with remote.pinned(repo, "paper"):
        folder = remote.folder(hubfake.SMOLVLM)
    assert folder.name == doc["inputs"][hubfake.SMOLVLM]["revision"]
    assert [c[0] for c in fake_hub.calls][:2] == ["auth_check", "snapshot_download"]  # access before any byte
    assert {rel for _, rel in fake_hub.downloaded()} == set(doc["inputs"][hubfake.SMOLVLM]["files"])
    # gated at run time (say, a token without the licence): one line, nothing fetched
    fake_hub.calls.clear()
    fake_hub.fail[("auth_check", hubfake.PALIGEMMA)] = hubfake.http_error(
        403, "GatedRepo", hubfake.api_url(hubfake.PALIGEMMA)
    )
    with remote.pinned(repo, "paper"), pytest.raises(ConfigError) as err:
        remote.folder(hubfake.PALIGEMMA)
    assert "gated" in str(err.value) and "graftbench run --profile paper" in str(err.value)
    assert not fake_hub.downloaded()
    # a disk that cannot hold it
    monkeypatch.setattr(hub, "free_bytes", lambda folder: 0)
    with (
        remote.pinned(repo, "paper"),
        pytest.raises(StoreError, match="lerobot/pi05_base@.*needs .* and the disk has 0 B free"),
    ):
        remote.folder(hubfake.PI05)
    # offline: the fix names the download of exactly the locked files
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    with remote.pinned(repo, "paper"), pytest.raises(ConfigError) as err:
        remote.folder(hubfake.SPATIAL)
    commit = doc["inputs"][hubfake.SPATIAL]["revision"]
    assert f"hf download {hubfake.SPATIAL} --repo-type dataset --revision {commit} --include 'meta/*'" in str(err.value)


def test_the_lock_records_what_run_needs(fake_hub, repo):
    doc = _lock(fake_hub, repo)
    saved = json.loads(lock.lock_path(repo, "paper").read_text())
    assert saved == json.loads(json.dumps(doc))
    for entry in saved["inputs"].values():
        assert {"revision", "resolved_from", "allow_patterns", "files", "reads", "role", "repo_type"} <= set(entry)
        assert all(set(f) == {"size", "sha256"} for f in entry["files"].values())
