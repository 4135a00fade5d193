"""Locally generated model folders (tiny VLM configs, tokenizers), made once per content digest.

Under $GRAFTBENCH_CACHE (default ~/.cache/graftbench); written to a temp folder and renamed into
place, so concurrent processes never see a half-written one, and a saved checkpoint that names a
folder can be reloaded by another process.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any


def cache_root() -> Path:
    return Path(os.environ.get("GRAFTBENCH_CACHE", Path.home() / ".cache" / "graftbench"))


def generated_dir(prefix: str, material: Any, marker: str, write: Callable[[Path], None]) -> Path:
    """`cache_root()/<prefix>-<digest of material>`, created by `write(folder)` if `marker` is absent."""
    digest = hashlib.sha256(json.dumps(material, sort_keys=True, default=str).encode()).hexdigest()[:16]
    final = cache_root() / f"{prefix}-{digest}"
    if (final / marker).is_file():
        return final
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}-"))
    write(tmp)
    try:
        os.rename(tmp, final)
    except OSError:  # another process won the race; its folder is identical
        shutil.rmtree(tmp, ignore_errors=True)
    return final
