"""Tiny repositories in huggingface_hub's cache layout, and a hub that serves them.

`paper_repos(home)` writes the ten repositories of the paper profile, kilobytes each but with the
files the code reads in the real formats (a lerobot-saved config.json, real safetensors headers,
a LeRobotDataset meta/info.json) and the real repositories' unread files as placeholders
(standins.UNREAD). `FakeHub` serves such a folder through `huggingface_hub.HfApi`'s own methods
(monkeypatched), downloads landing in the test's hub cache in the layout huggingface_hub writes
(blobs/, snapshots/<commit>/ links, refs/, trees/<commit>.json), so that huggingface_hub's real
offline `snapshot_download` reads them afterwards. Failures are huggingface_hub's own exceptions,
built as the installed huggingface_hub builds them (`hf_raise_for_status` on an HTTP response).
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
from pathlib import Path

from graftbench import lock, standins
from graftbench.profile_schema import Profile

SMOLVLA, PI05, SMOLVLM = standins.SMOLVLA, standins.PI05, standins.SMOLVLM
SPATIAL, OBJECT, PALIGEMMA = standins.SPATIAL, standins.OBJECT, standins.PALIGEMMA


def http_error(status: int, code: str | None, url: str) -> Exception:
    """The exception huggingface_hub raises for this hub answer (GatedRepo, RepoNotFound,
    RevisionNotFound, EntryNotFound or a bare status)."""
    import httpx
    from huggingface_hub.utils import hf_raise_for_status

    response = httpx.Response(status, headers={"X-Error-Code": code} if code else {}, request=httpx.Request("GET", url))
    try:
        hf_raise_for_status(response)
    except Exception as exc:  # noqa: BLE001 - the point is to return what it raised
        return exc
    raise AssertionError(f"hf_raise_for_status did not raise for {status} {code}")


def api_url(repo_id: str, repo_type: str = "model", tail: str = "auth-check") -> str:
    return f"https://huggingface.co/api/{repo_type}s/{repo_id}/{tail}"


def safetensors_bytes(tensors: dict[str, tuple[str, list[int]]]) -> bytes:
    """A valid safetensors file: 8-byte little-endian header length, JSON header, zero data."""
    import struct

    width = {"F32": 4, "BF16": 2, "F16": 2, "I64": 8}
    header, offset = {}, 0
    for name, (dtype, shape) in sorted(tensors.items()):
        n = functools.reduce(lambda a, b: a * b, shape, 1) * width[dtype]
        header[name] = {"dtype": dtype, "shape": shape, "data_offsets": [offset, offset + n]}
        offset += n
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    return struct.pack("<Q", len(text)) + text + bytes(offset)


@functools.cache
def policy_config(kind: str) -> str:
    """config.json as the installed lerobot saves a default config of this policy type."""
    import tempfile

    from lerobot.policies.pi05 import PI05Config
    from lerobot.policies.smolvla import SmolVLAConfig

    cls = {"smolvla": SmolVLAConfig, "pi05": PI05Config}[kind]
    kwargs = {"vlm_model_name": SMOLVLM} if kind == "smolvla" else {}
    with tempfile.TemporaryDirectory() as tmp:
        cls(**kwargs)._save_pretrained(Path(tmp))
        return (Path(tmp) / "config.json").read_text()


def info_json(version: str = "v3.0", cameras=("observation.images.image", "observation.images.wrist_image")) -> str:
    """meta/info.json of a LIBERO-like LeRobotDataset (256 px cameras, state 8, action 7, 10 fps)."""
    image = {"dtype": "image", "shape": [256, 256, 3], "names": ["height", "width", "channel"]}
    features = {cam: image for cam in cameras}
    features["observation.state"] = {"dtype": "float32", "shape": [8], "names": None}
    features["action"] = {"dtype": "float32", "shape": [7], "names": None}
    return json.dumps({"codebase_version": version, "fps": 10, "robot_type": "panda", "features": features})


def dataset_files(version: str = "v3.0", **info) -> dict[str, str | bytes]:
    return {
        "meta/info.json": info_json(version, **info),
        "meta/stats.json": "{}",
        "meta/tasks.parquet": b"PAR1 tasks",
        "meta/episodes/chunk-000/file-000.parquet": b"PAR1 episodes",
        "data/chunk-000/file-000.parquet": b"PAR1" + bytes(2048),
        "README.md": "a dataset card, not read",
    }


def legacy_files(version: str) -> dict[str, str | bytes]:
    return {
        "meta/info.json": info_json(version),
        "meta/episodes.jsonl": '{"episode_index": 0}\n',
        "meta/tasks.jsonl": '{"task_index": 0}\n',
        "data/chunk-000/episode_000000.parquet": b"PAR1 v2",
        "README.md": "a dataset card, not read",
    }


def checkpoint_files(kind: str, config: str | None = None, dtype: str = "F32") -> dict[str, str | bytes]:
    weights = {"model.a.weight": (dtype, [4, 3]), "model.norm.weight": ("F32", [3])}
    return {
        "config.json": config or policy_config(kind),
        "model.safetensors": safetensors_bytes(weights),
        "policy_preprocessor.json": "{}",  # a processor of lerobot's; graftbench builds its own
        "README.md": "a model card, not read",
    }


def placeholders(repo_id: str, writer: str = "") -> dict[str, str]:
    return {rel: f"placeholder {rel}" for rel in standins.UNREAD.get(repo_id, ()) + standins.UNREAD.get(writer, ())}


def repo(home: Path, repo_type: str, repo_id: str, files: dict, refs=("main",), replace: bool = True) -> str:
    """One snapshot published into `home` in the hub cache layout (standins.publish); its commit."""
    staged = Path(home) / ".staging" / hashlib.sha1(f"{repo_id}{sorted(files)}{refs}".encode()).hexdigest()
    if staged.exists():
        shutil.rmtree(staged)
    for rel, content in files.items():
        (staged / rel).parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            (staged / rel).write_bytes(content)
        else:
            (staged / rel).write_text(content)
    commit = standins.publish(home, repo_type, repo_id, staged, refs, replace=replace)
    shutil.rmtree(staged)
    return commit


def encoder_repos(profile: dict) -> list[str]:
    return [e.repo_id for e in lock.remote_inputs(Profile.model_validate(profile)) if e.role.startswith("encoders.")]


def paper_repos(home: Path, profile: dict, *, spatial_main: str = "v2.0", pi05_config: str | None = None) -> None:
    """The paper profile's ten repositories, tiny. spatial: `main` at `spatial_main`, the v3.0
    dataset under a `v3.0` tag; object: v3.0 on `main`, no tag."""
    repo(home, "dataset", SPATIAL, legacy_files(spatial_main), ["main"])
    repo(home, "dataset", SPATIAL, dataset_files(), ["v3.0"], replace=False)
    repo(home, "dataset", OBJECT, dataset_files())
    repo(home, "model", SMOLVLA, checkpoint_files("smolvla", dtype="BF16"))
    repo(home, "model", PI05, checkpoint_files("pi05", pi05_config))
    vlm = {"config.json": "{}", "tokenizer.json": "{}", "tokenizer_config.json": "{}", "processor_config.json": "{}"}
    repo(home, "model", SMOLVLM, {**vlm, "chat_template.jinja": "{{ x }}", **placeholders(SMOLVLM)})
    tok = {"config.json": "{}", "tokenizer.json": "{}", "tokenizer_config.json": "{}"}
    repo(home, "model", PALIGEMMA, {**tok, **placeholders(PALIGEMMA)})
    for repo_id in encoder_repos(profile):
        weights = {"model.safetensors": safetensors_bytes({"w": ("F32", [2, 2])}), "config.json": "{}"}
        repo(home, "model", repo_id, {**weights, **placeholders(repo_id, "timm")})


def _method(bound):
    """A plain function (so that `HfApi().x(...)` passes the HfApi instance) calling `bound`."""

    def method(api, *args, **kwargs):
        return bound(api, *args, **kwargs)

    return method


class FakeHub:
    """`remote` (a folder in the hub cache layout) served as the hub through HfApi's methods.
    `calls` records every call in order, (method, repo_id, detail); `fail[(method, repo_id)]`
    (or `fail[(method, "*")]`) makes a call raise that exception instead."""

    def __init__(self, remote: Path, cache: Path, monkeypatch):
        from huggingface_hub import HfApi, constants

        self.remote, self.cache = Path(remote), Path(cache)
        self.calls: list[tuple[str, str, str]] = []
        self.fail: dict[tuple[str, str], Exception] = {}
        self.real_snapshot_download = HfApi.snapshot_download
        monkeypatch.setattr(constants, "HF_HUB_CACHE", str(cache))
        monkeypatch.setattr(constants, "HF_HUB_OFFLINE", False)
        for name in (
            "auth_check",
            "list_repo_refs",
            "list_repo_tree",
            "hf_hub_download",
            "snapshot_download",
            "parse_safetensors_file_metadata",
        ):
            monkeypatch.setattr(HfApi, name, _method(getattr(self, "_" + name)))

    # ---- bookkeeping -------------------------------------------------------------------------
    def _call(self, method: str, repo_id: str, detail: str = "") -> None:
        self.calls.append((method, repo_id, detail))
        for key in ((method, repo_id), (method, "*")):
            if key in self.fail:
                raise self.fail[key]

    def downloaded(self) -> list[tuple[str, str]]:
        """(repo_id, path) of every file fetched, in order."""
        return [(r, d) for m, r, d in self.calls if m in ("hf_hub_download", "download")]

    def _folder(self, repo_id: str, repo_type: str | None) -> Path:
        return standins.repo_folder(self.remote, repo_type or "model", repo_id)

    def _commit(self, repo_id, repo_type, revision) -> str:
        folder = self._folder(repo_id, repo_type)
        if not folder.is_dir():
            raise http_error(404, "RepoNotFound", api_url(repo_id, repo_type or "model", "tree/main"))
        revision = revision or "main"
        ref = folder / "refs" / revision
        commit = ref.read_text() if ref.is_file() else revision
        if not (folder / "snapshots" / commit).is_dir():
            raise http_error(404, "RevisionNotFound", api_url(repo_id, repo_type or "model", f"tree/{revision}"))
        return commit

    def _files(self, repo_id, repo_type, commit) -> dict[str, Path]:
        snap = self._folder(repo_id, repo_type) / "snapshots" / commit
        return {p.relative_to(snap).as_posix(): p for p in sorted(snap.rglob("*")) if p.is_file()}

    # ---- HfApi's methods ---------------------------------------------------------------------
    def _auth_check(self, api, repo_id, *, repo_type=None, token=None, write=False):
        self._call("auth_check", repo_id)
        if not self._folder(repo_id, repo_type).is_dir():
            raise http_error(404, "RepoNotFound", api_url(repo_id, repo_type or "model"))

    def _list_repo_refs(self, api, repo_id, *, repo_type=None, **kw):
        from huggingface_hub.hf_api import GitRefInfo, GitRefs

        self._call("list_repo_refs", repo_id)
        refs = self._folder(repo_id, repo_type) / "refs"
        named = {p.relative_to(refs).as_posix(): p.read_text() for p in refs.rglob("*") if p.is_file()}
        branches = [GitRefInfo(name=n, ref=f"refs/heads/{n}", target_commit=c) for n, c in named.items() if n == "main"]
        tags = [GitRefInfo(name=n, ref=f"refs/tags/{n}", target_commit=c) for n, c in named.items() if n != "main"]
        return GitRefs(branches=branches, converts=[], tags=tags)

    def _list_repo_tree(self, api, repo_id, path_in_repo=None, *, recursive=False, revision=None, repo_type=None, **kw):
        from huggingface_hub.hf_api import RepoFile

        self._call("list_repo_tree", repo_id, str(revision))
        commit = self._commit(repo_id, repo_type, revision)
        for rel, path in self._files(repo_id, repo_type, commit).items():
            data = path.read_bytes()
            lfs = rel.endswith((".safetensors", ".parquet", ".onnx", ".bin"))
            info = {"path": rel, "size": len(data), "oid": hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()}
            if lfs:
                info["lfs"] = {"size": len(data), "oid": hashlib.sha256(data).hexdigest(), "pointerSize": 134}
            yield RepoFile(**info)

    def _parse_safetensors_file_metadata(self, api, repo_id, filename, *, repo_type=None, revision=None, **kw):
        from huggingface_hub import parse_local_safetensors_file_metadata

        self._call("parse_safetensors_file_metadata", repo_id, filename)
        commit = self._commit(repo_id, repo_type, revision)
        return parse_local_safetensors_file_metadata(self._files(repo_id, repo_type, commit)[filename])

    def _hf_hub_download(self, api, repo_id, filename, *, repo_type=None, revision=None, **kw):
        self._call("hf_hub_download", repo_id, filename)
        commit = self._commit(repo_id, repo_type, revision)
        files = self._files(repo_id, repo_type, commit)
        if filename not in files:
            url = f"https://huggingface.co/{repo_id}/resolve/{revision}/{filename}"
            raise http_error(404, "EntryNotFound", url)
        return str(self._store(repo_id, repo_type, commit, revision, filename, files[filename]))

    def _snapshot_download(self, api, repo_id, *, repo_type=None, revision=None, allow_patterns=None, **kw):
        if kw.get("local_files_only"):  # the cache only: huggingface_hub's own code
            return self.real_snapshot_download(
                api, repo_id, repo_type=repo_type, revision=revision, allow_patterns=allow_patterns, **kw
            )
        from huggingface_hub._tree_cache import TreeCacheEntry, write_tree_cache
        from huggingface_hub.utils import filter_repo_objects

        self._call("snapshot_download", repo_id, str(revision))
        commit = self._commit(repo_id, repo_type, revision)
        files = self._files(repo_id, repo_type, commit)
        for rel in filter_repo_objects(list(files), allow_patterns=allow_patterns):
            self._call("download", repo_id, rel)
            self._store(repo_id, repo_type, commit, revision, rel, files[rel])
        storage = standins.repo_folder(self.cache.parent, repo_type or "model", repo_id)
        entries = {rel: TreeCacheEntry(size=p.stat().st_size, blob_id="0" * 40) for rel, p in files.items()}
        write_tree_cache(str(storage), commit, entries)  # as huggingface_hub does after listing a commit
        return str(storage / "snapshots" / commit)

    def _store(self, repo_id, repo_type, commit, revision, rel, source: Path) -> Path:
        """One file into the cache, as huggingface_hub lays it out (HF_HUB_CACHE = <cache>)."""
        storage = standins.repo_folder(self.cache.parent, repo_type or "model", repo_id)
        assert storage.parent == self.cache, (storage, self.cache)
        data = source.read_bytes()
        blob = storage / "blobs" / hashlib.sha256(data).hexdigest()
        blob.parent.mkdir(parents=True, exist_ok=True)
        blob.write_bytes(data)
        link = storage / "snapshots" / commit / rel
        link.parent.mkdir(parents=True, exist_ok=True)
        if not link.is_symlink():
            link.symlink_to(os.path.relpath(blob, link.parent))
        if revision and revision != commit:
            (storage / "refs" / revision).parent.mkdir(parents=True, exist_ok=True)
            (storage / "refs" / revision).write_text(commit)
        return link
