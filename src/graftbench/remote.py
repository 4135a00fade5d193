"""Remote inputs loaded at their locked commit, their files checked: what every stage that reads
one goes through.

`pinned(root, profile)` is the context a stage runs its loaders in. While a lock
(`data_hashes/<profile>.lock.json`, written by `graftbench lock`) is pinned, `folder(repo_id)`
returns the repository's snapshot at the locked commit -- `huggingface_hub.snapshot_download(
repo_id, revision=<commit>, allow_patterns=<the lock's>)`, from the local hub cache without any
network call when every locked file is there -- after checking the files the code reads against
the lock (sha256; a drifted or missing file, or an unlisted one the code could read, is named
with both digests; the rest of a fuller download, e.g. a whole repository with its onnx/ folder,
is ignored), and `timm_revision(hf_hub_id)` gives timm the locked commit of a weights repository.
A locked commit missing from the cache is downloaded (only the locked files) after an access
check and a free-disk check, or refused in one line when the hub cannot be reached; a repository
the lock does not name, or a tag or branch where a commit belongs, is refused in one line naming
the lock file and the fix. Outside `pinned` (profiles without remote inputs, tests) nothing changes.

The loaders that consult it: `backbones.loading.released_checkpoint` (the checkpoint), SmolVLA's
`vlm_model_name` and pi0.5's tokenizer (what the checkpoints load in turn), `graft.encoders.
build_encoder` (timm weights) and the fetch stage (datasets). Digests are memoised in-process by
(path, size, mtime, inode), so the cells of one run hash a 7 GB checkpoint once;
`graftbench verify` re-hashes from scratch.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from . import lock as lockfile
from .engine.errors import ConfigError

_ACTIVE: list[dict] = []  # the pinned lock context stack: {doc, path, command, profile, folders}
_DIGESTS: dict[tuple, str] = {}


@contextlib.contextmanager
def pinned(root: Path, profile: str):
    """Pin the profile's lock (if it has one) for the loaders called inside the block."""
    doc = lockfile.load(root, profile)
    if doc is None:
        yield None
        return
    with pinned_doc(doc, lockfile.lock_path(root, profile), f"graftbench lock --profile {profile}", profile) as ctx:
        yield ctx


@contextlib.contextmanager
def pinned_doc(doc: dict, path, command: str, profile: str | None = None):
    """Pin a lock document held elsewhere than a profile's lock file (an exported policy's
    config.json carries the entries of what it loads): `path` and `command` name it in errors."""
    ctx = {"doc": doc, "path": path, "command": command, "profile": profile, "folders": {}}
    _ACTIVE.append(ctx)
    try:
        yield ctx
    finally:
        _ACTIVE.remove(ctx)


def active() -> bool:
    return bool(_ACTIVE)


def is_locked(repo_id: str) -> bool:
    return bool(_ACTIVE) and repo_id in _ACTIVE[-1]["doc"]["inputs"]


def entry(repo_id: str) -> dict:
    """The lock's entry of `repo_id` (revision checked to be a 40-hex commit)."""
    ctx = _ACTIVE[-1]
    found = ctx["doc"]["inputs"].get(repo_id)
    if found is None:
        raise ConfigError(str(ctx["path"]), repo_id, "not locked, but a stage loads it", f"re-lock: `{ctx['command']}`")
    revision = str(found.get("revision"))
    if not lockfile.COMMIT.fullmatch(revision):
        raise ConfigError(
            str(ctx["path"]),
            f"{repo_id}.revision",
            f"{revision!r} is not a 40-hex commit (a tag or branch can move)",
            f"run `{ctx['command']}`",
        )
    return found


def revision(repo_id: str) -> str:
    return entry(repo_id)["revision"]


def folder(repo_id: str) -> Path:
    """The locked snapshot of `repo_id`, its files checked against the lock."""
    ctx = _ACTIVE[-1]
    if repo_id in ctx["folders"]:
        return ctx["folders"][repo_id]
    found = entry(repo_id)
    snap = _snapshot(repo_id, found["repo_type"], found["revision"], ctx)
    check_files(ctx, repo_id, snap)
    ctx["folders"][repo_id] = snap
    return snap


def timm_revision(hf_hub_id: str) -> str | None:
    """The locked commit of a timm weights repository, its files checked (None outside `pinned`
    or for a repository the lock does not name: timm then resolves it as usual)."""
    if not is_locked(hf_hub_id):
        return None
    folder(hf_hub_id)
    return revision(hf_hub_id)


def _snapshot(repo_id: str, repo_type: str, commit: str, ctx: dict) -> Path:
    """The locked snapshot: from the cache when every locked file is there (a commit is immutable:
    no network call at all), else downloaded -- only the files the lock lists (its allow_patterns),
    after an access check and a free-disk check -- each failure one line (graftbench.hub.errors)."""
    from huggingface_hub import HfApi, constants
    from huggingface_hub.errors import LocalEntryNotFoundError

    from . import hub

    locked = ctx["doc"]["inputs"][repo_id]
    patterns = locked["allow_patterns"]
    api = HfApi()
    try:  # allow_patterns: huggingface_hub checks completeness against its cached tree listing
        snap = Path(
            api.snapshot_download(
                repo_id, repo_type=repo_type, revision=commit, allow_patterns=patterns, local_files_only=True
            )
        )
    except LocalEntryNotFoundError as exc:  # no snapshot of the commit, or an incomplete one
        snap = Path(exc.snapshot_path) if getattr(exc, "snapshot_path", None) else None
    missing = [rel for rel in locked["files"] if snap is None or not (snap / rel).is_file()]
    if not missing:
        return snap
    cache = Path(constants.HF_HUB_CACHE)
    fetch = hub.download_command(repo_id, repo_type, commit, patterns)
    if constants.HF_HUB_OFFLINE:
        raise ConfigError(
            str(cache),
            repo_id,
            f"the locked commit {commit[:12]} is not in this hub cache ({len(missing)} of its locked files missing, "
            f"first {missing[0]}) and HF_HUB_OFFLINE=1 is set",
            f"download it where the hub is reachable ({fetch}) and point HF_HOME at that cache; "
            f"for the rehearsal profile write the stand-ins: `graftbench standins $HF_HOME`",
        )
    needed = sum(locked["files"][rel]["size"] for rel in missing)
    again = f"graftbench run --profile {ctx['profile']}"
    with hub.errors(repo_id, repo_type, commit, again, cache):
        api.auth_check(repo_id, repo_type=repo_type)  # gated or gone: one line before any byte
        hub.ensure_space(cache, needed, f"{repo_id}@{commit[:12]} ({len(missing)} files)")
        return Path(api.snapshot_download(repo_id, repo_type=repo_type, revision=commit, allow_patterns=patterns))


def check_files(ctx: dict, repo_id: str, snap: Path) -> None:
    """The files the code reads against the lock: each locked file's sha256 (memoised); a file the
    lock does not list is refused only if the code could read it (graftbench.lock.compare_files)."""
    lockfile.compare_files(
        ctx["doc"]["inputs"][repo_id],
        repo_id,
        snap,
        f"re-download the locked revision, or re-lock deliberately (`{ctx['command']}`)",
        digest=_digest,
    )


def _digest(path: Path) -> str:
    from .engine.hashing import sha256_file

    real = Path(os.path.realpath(path))
    st = real.stat()
    key = (str(real), st.st_size, st.st_mtime_ns, st.st_ino)
    if key not in _DIGESTS:
        _DIGESTS[key] = sha256_file(real)
    return _DIGESTS[key]
