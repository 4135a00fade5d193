"""Digests: canonical JSON, files (memoised by path/size/mtime/inode), and a stage's own source code."""

from __future__ import annotations

import ast
import hashlib
import json
import sqlite3
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

CHUNK = 1 << 20


def canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False, default=str)


def sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def sha256_json(obj: Any) -> str:
    return sha256_text(canonical_json(obj))


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(CHUNK):
            h.update(block)
    return h.hexdigest()


class HashMemo:
    """sha256 of files, remembered by (path, size, mtime_ns, inode) so a no-op run re-reads nothing.

    Stored in SQLite so that concurrent graftbench processes can share it safely. Any change of
    size, mtime or inode (truncation, an edit, a replaced file) misses the memo and re-hashes.
    """

    def __init__(self, db_path: Path):
        db_path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(db_path, timeout=60, isolation_level=None, check_same_thread=False)
        # Switching to WAL needs a moment of exclusive access and does not wait on the busy
        # timeout, so two processes opening a new store at once retry here instead of failing.
        for attempt in range(100):
            try:
                self._db.execute("PRAGMA journal_mode=WAL")
                self._db.execute(
                    "CREATE TABLE IF NOT EXISTS memo " "(path TEXT PRIMARY KEY, size INT, mtime INT, ino INT, sha TEXT)"
                )
                break
            except sqlite3.OperationalError:
                if attempt == 99:
                    raise
                time.sleep(0.05)
        self._lock = threading.Lock()

    def digest(self, path: Path) -> str:
        path = Path(path).resolve()
        st = path.stat()
        with self._lock:
            row = self._db.execute("SELECT size, mtime, ino, sha FROM memo WHERE path=?", (str(path),)).fetchone()
        if row and row[:3] == (st.st_size, st.st_mtime_ns, st.st_ino):
            return row[3]
        sha = sha256_file(path)
        with self._lock:
            self._db.execute(
                "INSERT OR REPLACE INTO memo VALUES (?,?,?,?,?)",
                (str(path), st.st_size, st.st_mtime_ns, st.st_ino, sha),
            )
        return sha

    def derived(self, path: Path, kind: str, compute: Callable[[Path], str]) -> str:
        """A string computed from a file's content (its syntax-tree digest, its imports),
        remembered like its sha256: a no-op run parses no source file."""
        path = Path(path).resolve()
        st = path.stat()
        key = f"{kind}:{path}"
        with self._lock:
            row = self._db.execute("SELECT size, mtime, ino, sha FROM memo WHERE path=?", (key,)).fetchone()
        if row and row[:3] == (st.st_size, st.st_mtime_ns, st.st_ino):
            return row[3]
        value = compute(path)
        with self._lock:
            self._db.execute(
                "INSERT OR REPLACE INTO memo VALUES (?,?,?,?,?)", (key, st.st_size, st.st_mtime_ns, st.st_ino, value)
            )
        return value

    def remember(self, path: Path, sha: str) -> None:
        """Record a digest just computed elsewhere (e.g. for a file that was renamed into place)."""
        path = Path(path).resolve()
        st = path.stat()
        with self._lock:
            self._db.execute(
                "INSERT OR REPLACE INTO memo VALUES (?,?,?,?,?)",
                (str(path), st.st_size, st.st_mtime_ns, st.st_ino, sha),
            )

    def close(self) -> None:
        self._db.close()


def tree_digests(root: Path, memo: HashMemo | None = None) -> dict[str, str]:
    """{relative posix path: sha256} for every file under root (symlinks are followed)."""
    out = {}
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        out[path.relative_to(root).as_posix()] = memo.digest(path) if memo else sha256_file(path)
    return out


def glob_files(root: Path, patterns: Iterable[str]) -> list[Path]:
    files: set[Path] = set()
    for pattern in patterns:
        files.update(p for p in root.glob(pattern) if p.is_file())
    return sorted(files)


# ---- code digests ------------------------------------------------------------------------------
# A stage's code is its entry module plus every module of this package (and of the entry's own
# top-level package, e.g. the repository's stages/) that it imports, transitively, found by
# reading import statements (nothing is imported, so this is cheap).
# The engine package itself is excluded: it runs stages but does not shape their results; so is
# what pipeline.yaml lists under `outside_keys` (`excluded`), each with the reason it cannot.

PACKAGE = "graftbench"
CODE_DIGEST_VERSION = 1  # part of the memo's keys: a change of `source_digest` or `_imports` must bump it
EXCLUDED_PREFIXES = ("graftbench.engine",)


def _module_file(module: str, roots: list[Path]) -> Path | None:
    for root in roots:
        base = root / Path(*module.split("."))
        if (base / "__init__.py").is_file():
            return base / "__init__.py"
        if base.with_suffix(".py").is_file():
            return base.with_suffix(".py")
    return None


def _imports(module: str, file: Path, tops: set[str]) -> set[str]:
    tree = ast.parse(file.read_text(), filename=str(file))
    is_pkg = file.name == "__init__.py"
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = module.split(".")
                base_parts = parts if is_pkg else parts[:-1]
                base_parts = base_parts[: len(base_parts) - (node.level - 1)]
                base = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)  # "from pkg import module"
    return {m for m in found if m.split(".", 1)[0] in tops}


def module_closure(
    module: str, roots: list[Path], memo: HashMemo | None = None, excluded: tuple[str, ...] = ()
) -> dict[str, Path]:
    """{module name: file} for a module and the local modules it imports, transitively.

    Local means this package or the entry module's own top-level package (tests define stages
    in tests/), looked up under ``roots``; third-party imports are pinned by uv.lock instead.
    """
    tops = {PACKAGE, module.split(".", 1)[0]}
    todo, seen = [module], {}
    while todo:
        name = todo.pop()
        if name in seen or _outside(name, EXCLUDED_PREFIXES + tuple(excluded)):
            continue
        file = _module_file(name, roots)
        if file is None:
            continue
        seen[name] = file
        # importing a.b.c also runs a/__init__ and a/b/__init__
        parents = [".".join(name.split(".")[:i]) for i in range(1, name.count(".") + 1)]
        todo.extend(parents)
        if memo is None:
            todo.extend(_imports(name, file, tops))
        else:
            kind = f"imports/v{CODE_DIGEST_VERSION}[{name}|{','.join(sorted(tops))}]"
            found = memo.derived(file, kind, lambda f, name=name: json.dumps(sorted(_imports(name, f, tops))))
            todo.extend(json.loads(found))
    return seen


def _outside(name: str, excluded: tuple[str, ...]) -> bool:
    return any(name == e or name.startswith(e + ".") for e in excluded)


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if (
                body
                and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)
            ):
                node.body = body[1:] or [ast.Pass()]
    return tree


def source_digest(path: Path) -> str:
    """sha256 of a module's normalised syntax tree: comments, docstrings, blank lines and formatting
    do not count, so `ruff format` or a new comment leaves every cache key as it was."""
    tree = _strip_docstrings(ast.parse(Path(path).read_text(), filename=str(path)))
    return sha256_text(ast.dump(tree, annotate_fields=True, include_attributes=False))


def code_digests(
    module: str, roots: list[Path], memo: HashMemo | None = None, excluded: tuple[str, ...] = ()
) -> dict[str, str]:
    """{module: source_digest} of a stage's code; `memo` remembers each file's digest and imports."""
    closure = sorted(module_closure(module, roots, memo, excluded).items())
    if memo is None:
        return {name: source_digest(path) for name, path in closure}
    return {name: memo.derived(path, f"ast/v{CODE_DIGEST_VERSION}", source_digest) for name, path in closure}
