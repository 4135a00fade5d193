"""Dataset manifests under data_hashes/: every file of a dataset revision with its size and sha256.

A manifest is the ground truth a fetched or generated copy must match exactly: a changed, missing
or extra file is an error that names the file and both digests, and nothing is cached.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..atomic import write_text_atomic
from ..engine.errors import GraftbenchError
from ..engine.hashing import sha256_file

# Files that are not part of a dataset's content (hub bookkeeping, OS litter).
IGNORED = (".cache/", ".gitattributes", ".DS_Store")


class DataIntegrityError(GraftbenchError):
    pass


def scan(root: Path) -> dict[str, dict]:
    files = {}
    for path in sorted(p for p in Path(root).rglob("*") if p.is_file()):
        rel = path.relative_to(root).as_posix()
        if rel.startswith(IGNORED) or rel in IGNORED:
            continue
        files[rel] = {"size": path.stat().st_size, "sha256": sha256_file(path)}
    return files


def write_manifest(root: Path, out: Path | None = None, name: str | None = None, extra: dict | None = None) -> Path:
    root = Path(root)
    if not root.is_dir():
        raise DataIntegrityError(f"{root}: not a folder")
    name = name or root.name
    out = out or Path("data_hashes") / f"{name}.json"
    doc = {"name": name, **(extra or {}), "files": scan(root)}
    write_text_atomic(out, json.dumps(doc, indent=1, sort_keys=True) + "\n")
    return out


def load_manifest(path: Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise DataIntegrityError(
            f"{path}: dataset manifest missing; write it from a trusted copy with `graftbench hash-data DIR --out {path}`"
        )
    doc = json.loads(path.read_text())
    if "files" not in doc or not isinstance(doc["files"], dict):
        raise DataIntegrityError(f"{path}: field 'files' missing or not a mapping (path -> size, sha256)")
    return doc


def verify_against(root: Path, manifest_path: Path) -> dict:
    """Check a dataset folder against its manifest; return the manifest or raise naming the file."""
    doc = load_manifest(manifest_path)
    expected = doc["files"]
    actual = scan(root)
    for rel, want in sorted(expected.items()):
        have = actual.get(rel)
        if have is None:
            raise DataIntegrityError(f"{root}/{rel}: missing (listed in {manifest_path})")
        if have["sha256"] != want["sha256"] or have["size"] != want["size"]:
            raise DataIntegrityError(
                f"{root}/{rel}: sha256 {have['sha256']} ({have['size']} B) != expected {want['sha256']} "
                f"({want['size']} B) in {manifest_path}; the copy is corrupt or a different revision "
                f"(if the generator changed on purpose, rewrite the manifest with `graftbench hash-data`)"
            )
    extra = sorted(set(actual) - set(expected))
    if extra:
        raise DataIntegrityError(
            f"{root}/{extra[0]}: not listed in {manifest_path} (+{len(extra) - 1} more extra files)"
        )
    return doc
