"""The lock file, once written: where it lives, reading it, the check before every run, and
comparing a snapshot on disk with its entry."""

from __future__ import annotations

import json
import re
from pathlib import Path

from ..engine.errors import ConfigError
from ..engine.hashing import sha256_file
from .inputs import remote_inputs

FORMAT = 2  # 2: allow_patterns, resolved_from, per-file safetensors dtypes, checkpoint configs
COMMIT = re.compile(r"[0-9a-f]{40}")


def lock_path(root: Path, profile: str) -> Path:
    return Path(root) / "data_hashes" / f"{profile}.lock.json"


def is_standin(locked: dict) -> bool:
    """True if a lock entry is a stand-in: `graftbench lock --from-cache` marks the commits that
    `graftbench standins` recorded in that cache (HF_HOME/standins.json); a hub lock never does."""
    return locked.get("standin") is True


def load(root: Path, name: str) -> dict | None:
    """The profile's lock (None if it has none); a lock of another format is refused."""
    path = lock_path(root, name)
    if not path.is_file():
        return None
    doc = json.loads(path.read_text())
    if doc.get("format") != FORMAT:
        raise ConfigError(
            str(path),
            "format",
            f"written by lock format {doc.get('format')}; this graftbench reads format {FORMAT}",
            f"re-lock: `graftbench lock --profile {name}` (with `--from-cache HF_HOME` for a local hub cache)",
        )
    return doc


def preflight(ws, options) -> None:
    """Before `graftbench run` does anything: a profile with remote inputs must be locked, each
    at a 40-hex commit (a tag or branch is refused)."""
    inputs = remote_inputs(ws.profile.typed)
    if not inputs:
        return
    command = f"graftbench lock --profile {ws.profile.name}"
    doc = load(ws.root, ws.profile.name)
    path = lock_path(ws.root, ws.profile.name)
    if doc is None:
        raise ConfigError(
            str(path),
            "",
            f"profile {ws.profile.name} has {len(inputs)} remote inputs and no lock",
            f"on a machine with hub access run `{command}` (or `{command} --from-cache HF_HOME`) "
            f"and commit {path.name}",
        )
    for entry in inputs:
        locked = doc["inputs"].get(entry.repo_id)
        if locked is None:
            raise ConfigError(str(path), entry.repo_id, f"not locked ({entry.role} reads it)", f"run `{command}`")
        if not COMMIT.fullmatch(str(locked.get("revision"))):
            raise ConfigError(
                str(path),
                f"{entry.repo_id}.revision",
                f"{locked.get('revision')!r} is not a 40-hex commit (a tag or branch can move)",
                f"run `{command}`",
            )


def compare_files(locked: dict, repo_id: str, folder: Path, fix: str, digest=sha256_file) -> None:
    """A snapshot against its lock entry. Every locked file must be there with its sha256. A file
    the lock does not list is refused only if the code could read it (it matches the entry's
    allow_patterns, e.g. a tokenizer.model beside tokenizer.json); the rest of a fuller download
    (weight shards, onnx/, READMEs) is ignored: nothing reads it."""
    from .. import hub

    folder = Path(folder)
    files = locked["files"]
    present = [
        p.relative_to(folder).as_posix()
        for p in folder.rglob("*")
        if p.is_file() and not any(part.startswith(".") for part in p.relative_to(folder).parts)
    ]
    readable = set(hub.select(present, locked["allow_patterns"]))
    for rel in sorted(set(files) | readable):
        want = files.get(rel)
        path = folder / rel
        got = digest(path) if path.is_file() else None
        if want is None or got is None or want["sha256"] != got:
            raise ConfigError(
                str(path),
                repo_id,
                f"locked sha256 {want['sha256'] if want else 'none (not in the lock, and the code may read it)'}, "
                f"found {got or 'missing'}",
                fix,
            )


def verify_files(doc: dict, repo_id: str, folder: Path) -> None:
    """A downloaded snapshot against its lock: a drifted, missing or readable extra file is named
    with both digests."""
    compare_files(doc["inputs"][repo_id], repo_id, folder, "re-download the locked revision, or re-lock deliberately")
