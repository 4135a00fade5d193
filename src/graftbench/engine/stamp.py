"""Provenance stamped into every artifact: commit, tag, dirty flag, library versions, host."""
from __future__ import annotations

import functools
import importlib.metadata
import os
import platform
import socket
import subprocess
from pathlib import Path

def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


@functools.lru_cache(maxsize=8)
def git_stamp(root: Path) -> dict:
    """{commit, describe, dirty}; `describe` is the nearest tag (``git describe --tags --always``)."""
    commit = _git(root, "rev-parse", "HEAD")
    if commit is None and os.environ.get("GRAFTBENCH_COMMIT"):
        # a copy without .git (the container image): the commit/tag it was built from, stamped at build time
        return {"commit": os.environ["GRAFTBENCH_COMMIT"], "describe": os.environ.get("GRAFTBENCH_DESCRIBE"),
                "dirty": None}
    status = _git(root, "status", "--porcelain", "--untracked-files=no")
    return {
        "commit": commit,
        "describe": _git(root, "describe", "--tags", "--always", "--dirty") if commit else None,
        "dirty": bool(status) if status is not None else None,
    }


@functools.lru_cache(maxsize=4)
def library_versions(names: tuple[str, ...]) -> dict:
    """Versions of the distributions pipeline.yaml names (`stamp_libraries`), from installed
    metadata (no import: torch alone takes seconds to import), and Python's."""
    out = {}
    for name in names:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    out["python"] = platform.python_version()
    return out


def host_stamp() -> dict:
    return {"hostname": socket.gethostname(), "platform": platform.platform()}
