"""The hub-cache layout a stand-in is published in: huggingface_hub's
`<type>s--<org>--<name>/{blobs/, refs/<ref>, snapshots/<commit>/}`, snapshot files being relative
symlinks into blobs/, under a commit that is a digest of the snapshot's files.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from .repos import UNREAD


def standin_commit(files: dict[str, str]) -> str:
    """The stand-in's 40-hex commit: sha1 of its sorted (path, sha256) list."""
    import hashlib

    listing = "".join(f"{rel}\0{sha}\n" for rel, sha in sorted(files.items()))
    return hashlib.sha1(("graftbench stand-in\n" + listing).encode()).hexdigest()


def repo_folder(hf_home: Path, repo_type: str, repo_id: str) -> Path:
    return Path(hf_home) / "hub" / f"{repo_type}s--{repo_id.replace('/', '--')}"


def publish(hf_home: Path, repo_type: str, repo_id: str, staged: Path, refs=("main",), replace: bool = True) -> str:
    """Move a staged folder into the cache as one snapshot (blobs named by sha256, relative
    symlinks, refs/<ref> for each of `refs`: a branch or a tag, huggingface_hub caches both the
    same way); returns its commit. With `replace`, any earlier snapshot of the repository is
    removed first; without, the snapshot is added beside the others (a repository whose `main`
    and `v3.0` tag differ)."""
    from ..engine.hashing import sha256_file

    files = {
        p.relative_to(staged).as_posix(): sha256_file(p)
        for p in sorted(staged.rglob("*"))
        if p.is_file() and not any(part.startswith(".") for part in p.relative_to(staged).parts)
    }
    commit = standin_commit(files)
    repo = repo_folder(hf_home, repo_type, repo_id)
    if replace and repo.exists():
        shutil.rmtree(repo)
    (repo / "blobs").mkdir(parents=True, exist_ok=True)
    for rel, sha in files.items():
        blob = repo / "blobs" / sha
        if not blob.exists():
            os.replace(staged / rel, blob)
        link = repo / "snapshots" / commit / rel
        if link.is_symlink():
            continue
        link.parent.mkdir(parents=True, exist_ok=True)
        link.symlink_to(os.path.relpath(blob, link.parent))
    for ref in refs:
        (repo / "refs" / ref).parent.mkdir(parents=True, exist_ok=True)
        (repo / "refs" / ref).write_text(commit)  # huggingface_hub writes the bare sha, no newline
    return commit


def add_placeholders(folder: Path, repo_id: str, writer: str) -> None:
    for rel in UNREAD.get(repo_id, ()) + UNREAD.get(writer, ()):
        path = Path(folder) / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        note = f"stand-in placeholder for {repo_id}/{rel}: the real repository has this file; graftbench never reads it"
        path.write_text(json.dumps({"placeholder": note}) + "\n" if rel.endswith(".json") else note + "\n")
