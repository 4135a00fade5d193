"""Atomic file writes: a reader sees the old file or the new one, never half of either.

Every writer of a file that another process (or a re-run after a kill) may read goes through
here: the bytes go to a temporary file beside the target, are fsynced, and are renamed over it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


def write_bytes_atomic(path: Path, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: Path, text: str) -> None:
    write_bytes_atomic(path, text.encode())


def write_json_atomic(path: Path, obj: Any, indent: int | None = 1) -> None:
    """JSON with sorted keys (the same object always gives the same bytes)."""
    write_text_atomic(path, json.dumps(obj, indent=indent, sort_keys=True, default=str) + "\n")


def copy_file_atomic(src: Path, dest: Path) -> None:
    write_bytes_atomic(dest, Path(src).read_bytes())
