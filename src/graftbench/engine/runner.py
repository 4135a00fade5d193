"""Planning and running the DAG: one cache key per node (stage or matrix cell), run what is stale.

A node's key is the sha256 of its *components*:
  params   the resolved profile values it declares (canonical JSON)
  files    sha256 of each declared file
  code     sha256 of each package module its entry point imports, transitively
  inputs   the output digest of each upstream artifact (content, not key: an upstream re-run that
           reproduces the same bytes leaves downstream fresh)
  freeze   the digest of freeze.yaml, and whether the node is exploratory
The components are kept in the manifest, so `status` can say which of them changed.
"""
from __future__ import annotations

import dataclasses
import importlib
import json
import os
import shutil
import sys
import time
import traceback
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterable

from . import matrix as mx
from .config import (ConfigError, Freeze, Pipeline, Profile, StageSpec, check_bindings, fill, load_freeze,
                     load_pipeline, load_profile, placeholders)
from .context import StageContext
from .errors import StageFailed
from .hashing import code_digests, glob_files, sha256_json
from .stamp import git_stamp, host_stamp, library_versions
from .store import Store, manifest_inputs_digest, write_json_atomic

FRESH, STALE, MISSING, CORRUPT = "fresh", "stale", "missing", "corrupt"


@dataclasses.dataclass
class Node:
    stage: StageSpec
    cell: dict | None = None
    cell_id: str | None = None
    exploratory: bool = False

    @property
    def label(self) -> str:
        return f"{self.stage.name}[{self.cell_id}]" if self.cell_id else self.stage.name


@dataclasses.dataclass
class NodeStatus:
    node: Node
    state: str
    reason: str = ""
    key: str | None = None


def find_root(start: Path | None = None) -> Path:
    here = (start or Path.cwd()).resolve()
    for d in [here, *here.parents]:
        if (d / "pipeline.yaml").is_file():
            return d
    raise ConfigError(str(here), "", "no pipeline.yaml here or in any parent folder",
                      "run graftbench inside the repository, or pass --root")


def resolve_profile_path(root: Path, profile: str) -> Path:
    candidate = Path(profile)
    if candidate.suffix in (".yaml", ".yml"):
        return candidate if candidate.is_absolute() else (Path.cwd() / candidate)
    path = root / "profiles" / f"{profile}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (root / "profiles").glob("*.yaml"))
        raise ConfigError(path, "", f"no profile named '{profile}'", f"profiles are {known}")
    return path


class Workspace:
    """The loaded pipeline, profile and freeze list of one repository, and its artifact store."""

    def __init__(self, root: Path, profile: str = "smoke", store_root: Path | None = None,
                 exploratory: bool = False, results_root: Path | None = None):
        self.root = Path(root).resolve()
        self.pipeline: Pipeline = load_pipeline(self.root / "pipeline.yaml")
        self.freeze: Freeze = load_freeze(self.root / "freeze.yaml")
        self.profile_path = resolve_profile_path(self.root, profile)
        self.profile: Profile = load_profile(self.profile_path, self.pipeline)
        self.deviations = check_bindings(self.freeze, self.profile)
        self.freeze_digest = sha256_json(self.freeze.data)
        self.exploratory = exploratory
        env_store = os.environ.get("GRAFTBENCH_STORE")
        self.store = Store(store_root or (Path(env_store) if env_store else self.root / ".graftbench" / "store"))
        env_results = os.environ.get("GRAFTBENCH_RESULTS")
        results_root = results_root or (Path(env_results) if env_results else self.root / "results")
        self.results_dir = Path(results_root) / self.profile.name
        self.nodes: dict[str, list[Node]] = {name: self._expand(spec) for name, spec in self.pipeline.stages.items()}
        self._code: dict[str, dict] = {}
        self._index: dict[str, str] = {}  # node label -> store folder, written once per run

    # ---- structure ---------------------------------------------------------------------------
    def _expand(self, spec: StageSpec) -> list[Node]:
        if spec.matrix is None:
            for p in spec.params:
                if placeholders(p):
                    raise ConfigError(self.pipeline.path, f"stages.{spec.name}.params",
                                      f"'{p}' uses a cell placeholder but the stage has no matrix")
            return [Node(spec)]
        blocks = self.profile.get(f"matrix.{spec.matrix}")
        cells = mx.expand(blocks, self.freeze, self.profile_path, spec.matrix, self.exploratory)
        for cell, _ in cells:
            for p in spec.params:
                missing = [a for a in placeholders(p) if a not in cell]
                if missing:
                    raise ConfigError(self.pipeline.path, f"stages.{spec.name}.params",
                                      f"'{p}' needs axis {missing[0]} but cell {mx.cell_id(cell)} has none")
        return [Node(spec, cell, mx.cell_id(cell), expl) for cell, expl in cells]

    def node(self, label: str) -> Node:
        for nodes in self.nodes.values():
            for n in nodes:
                if n.label == label:
                    return n
        raise KeyError(label)

    def upstream(self, node: Node, up: str) -> list[Node]:
        """The nodes of stage `up` this node reads: the upstream cells that agree with this cell
        on every axis both have (so train[suite=s,encoder=e,...] reads features[encoder=e,suite=s]
        and evaluate[c] reads train[c]); a node without a cell, or without shared axes, reads all."""
        ups = self.nodes[up]
        if node.cell is None:
            return ups
        return [u for u in ups if u.cell is None or
                all(u.cell[a] == node.cell[a] for a in set(u.cell) & set(node.cell))]

    def code(self, spec: StageSpec) -> dict:
        if spec.name not in self._code:
            roots = [self.root / "src", self.root]
            self._code[spec.name] = code_digests(spec.module, roots)
            if not self._code[spec.name]:
                raise ConfigError(self.pipeline.path, f"stages.{spec.name}.entry",
                                  f"module '{spec.module}' not found under src/ or the repository root")
        return self._code[spec.name]

    # ---- keys --------------------------------------------------------------------------------
    def components(self, node: Node, done: dict[str, dict]) -> tuple[dict | None, str]:
        """Key components of a node, or (None, why) when an upstream artifact is not available."""
        inputs: dict = {}
        exploratory = node.exploratory
        for up in node.stage.needs:
            ups = self.upstream(node, up)
            missing = [u.label for u in ups if u.label not in done]
            if missing:
                return None, f"upstream {missing[0]} is not fresh" + (f" (+{len(missing) - 1} more)" if len(missing) > 1 else "")
            digests = {u.cell_id or "_": manifest_inputs_digest(done[u.label]) for u in ups}
            inputs[up] = digests["_"] if list(digests) == ["_"] else digests
            exploratory = exploratory or any(done[u.label].get("exploratory") for u in ups)
        params = {}
        for p in node.stage.params:
            key = fill(p, node.cell)
            params[key] = self.profile.get(key, f"{key} (read by stage '{node.stage.name}')")
        files = {f.relative_to(self.root).as_posix(): self.store.memo.digest(f)
                 for f in glob_files(self.root, node.stage.files)}
        comps = {"stage": node.stage.name, "cell": node.cell, "params": params, "files": files,
                 "code": self.code(node.stage), "inputs": inputs, "freeze": self.freeze_digest,
                 "exploratory": exploratory}
        return comps, ""

    # ---- status ------------------------------------------------------------------------------
    def plan(self, stages: Iterable[str] | None = None) -> list[NodeStatus]:
        names = self.pipeline.upstream_closure(list(stages)) if stages else self.pipeline.order()
        done: dict[str, dict] = {}
        rows = []
        for name in names:
            for node in self.nodes[name]:
                rows.append(self._status(node, done))
        return rows

    def _status(self, node: Node, done: dict[str, dict]) -> NodeStatus:
        comps, why = self.components(node, done)
        ref = self.store.read_ref(self.profile.name, node.stage.name, node.cell_id)
        if comps is None:
            return NodeStatus(node, STALE if ref else MISSING, why)
        key = sha256_json(comps)
        manifest = self.store.manifest(key)
        if manifest is not None:
            ok, detail = self.store.verify(key)
            if ok:
                done[node.label] = manifest
                return NodeStatus(node, FRESH, "", key)
            return NodeStatus(node, CORRUPT, f"artifact {key[:12]} fails verification: {detail}", key)
        old = self.store.manifest(ref["key"]) if ref else None
        if old is None:
            return NodeStatus(node, MISSING, "never run" if not ref else "previous artifact is gone", key)
        return NodeStatus(node, STALE, "; ".join(explain(old["components"], comps)) or "key changed", key)

    # ---- running -----------------------------------------------------------------------------
    def run(self, stages: list[str] | None = None, force: bool = False, only: str | None = None,
            dry_run: bool = False, executor: str = "local", workers: int | None = None,
            out=None) -> "RunReport":
        from .executors import make_executor
        out = out or sys.stderr
        self.store.clean_tmp()
        only_sel = mx.parse_only(only)
        for k in only_sel:
            if not any(k in (n.cell or {}) for ns in self.nodes.values() for n in ns):
                raise ConfigError("--only", k, "no matrix cell has this axis")
        names = self.pipeline.upstream_closure(stages) if stages else self.pipeline.order()
        forced = set(stages or names) if force else set()
        report = RunReport()
        done: dict[str, dict] = {}
        runner = make_executor(executor, self, workers)
        for name in names:
            spec = self.pipeline.stages[name]
            if spec.planned:
                print(f"-- {name}: declared in pipeline.yaml but not implemented yet (planned); "
                      f"the DAG stops here", file=out)
                report.planned.append(name)
                break
            todo: list[tuple[Node, dict, str]] = []
            for node in self.nodes[name]:
                if not mx.matches(node.cell, only_sel) and node.stage.matrix is not None:
                    self._status(node, done)  # not selected: its artifact is used if fresh
                    continue
                comps, why = self.components(node, done)
                if comps is None:
                    print(f"-- {node.label}: skipped, {why}", file=out)
                    report.skipped.append(node.label)
                    continue
                key = sha256_json(comps)
                if name not in forced:
                    manifest = self.store.manifest(key)
                    if manifest is not None:
                        ok, detail = self.store.verify(key)
                        if ok:
                            done[node.label] = manifest
                            self._after(node, key)
                            report.reused.append(node.label)
                            continue
                        print(f"!! {node.label}: artifact {key[:12]} fails verification ({detail}); recomputing",
                              file=out)
                        report.corrupt.append(node.label)
                if dry_run:
                    print(f"would run {node.label}  [{key[:12]}]", file=out)
                    report.would_run.append(node.label)
                    continue
                todo.append((node, comps, key))
            if todo:
                results = runner.run_nodes(todo, done, force=name in forced, out=out)
                for (node, comps, key), (manifest, error) in zip(todo, results):
                    if error is None:
                        done[node.label] = manifest
                        self._after(node, key)
                        report.ran.append(node.label)
                    else:
                        report.failed[node.label] = error
        self._collect(done, names)
        self._write_index()
        return report

    def _collect(self, done: dict[str, dict], ran_stages: list[str]) -> None:
        """results/<profile>/<file>: the JSON lines of every fresh cell of the stages collecting it.

        A view across artifacts (each line is one cell's own file, unmodified), rewritten
        atomically after every run so it always matches the store.
        """
        targets: dict[str, list[str]] = {}
        for spec in self.pipeline.stages.values():
            if spec.name not in ran_stages:
                continue  # a run that did not consider this stage leaves its view as it was
            for item in spec.collect:
                src, dest = item.split(":", 1) if ":" in item else (item, item + "l")
                targets.setdefault(dest, []).append(f"{spec.name}:{src}")
        for dest, sources in targets.items():
            lines = []
            for source in sources:
                stage, rel = source.split(":", 1)
                for node in self.nodes[stage]:
                    manifest = done.get(node.label)
                    path = self.store.out_dir(manifest["key"]) / rel if manifest else None
                    if path is not None and path.is_file():
                        lines.extend(line for line in path.read_text().splitlines() if line.strip())
            if not lines and not (self.results_dir / dest).exists():
                continue
            self.results_dir.mkdir(parents=True, exist_ok=True)
            tmp = self.results_dir / f".{dest}.{os.getpid()}.tmp"
            tmp.write_text("".join(line + "\n" for line in lines))
            os.replace(tmp, self.results_dir / dest)

    def execute(self, node: Node, comps: dict, key: str, done: dict[str, dict], force: bool = False,
                out=None) -> dict:
        """Run one node under its lock and publish it; reuse instead if another process just did."""
        out = out or sys.stderr
        with self.store.lock(key):
            if not force:
                existing = self.store.manifest(key)
                if existing is not None and self.store.verify(key)[0]:
                    print(f"== {node.label}: published meanwhile by another process, reused", file=out)
                    return existing
            work = self.store.new_workdir(key)
            started = time.time()
            print(f">> {node.label}  [{key[:12]}]", file=out, flush=True)
            stamp = self.stamp(key, comps["exploratory"])
            ctx = StageContext(
                stage=node.stage.name, cell=node.cell, cell_id=node.cell_id, params=comps["params"],
                inputs=self._input_dirs(node, done), input_cells=self._input_cells(node), out=work / "out",
                profile=self.profile.name, profile_path=self.profile_path, root=self.root,
                exploratory=comps["exploratory"], freeze=self.freeze.data, stamp=stamp,
                scratch=self.store.root / "scratch" / key)
            try:
                fn = _load_entry(node.stage, self.root)
                fn(ctx)
                missing = [o for o in node.stage.outputs if not (work / "out" / o).exists()]
                if missing:
                    raise StageFailed(node.label, f"declared outputs not written: {missing}")
            except BaseException as exc:
                shutil.rmtree(work, ignore_errors=True)
                if isinstance(exc, StageFailed):
                    raise
                if isinstance(exc, (KeyboardInterrupt, SystemExit)):
                    raise
                detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
                raise StageFailed(node.label, detail) from exc
            ended = time.time()
            manifest = {
                **stamp, "stage": node.stage.name, "cell": node.cell, "cell_id": node.cell_id,
                "profile_path": str(self.profile_path.relative_to(self.root)
                                    if self.profile_path.is_relative_to(self.root) else self.profile_path),
                "components": comps, "freeze_deviations": self.deviations,
                "libraries": library_versions(), "host": host_stamp(),
                "started": _iso(started), "ended": _iso(ended), "duration_s": round(ended - started, 3),
            }
            manifest = self.store.publish(key, work, manifest)
            shutil.rmtree(self.store.root / "scratch" / key, ignore_errors=True)
            print(f"<< {node.label}  done in {ended - started:.1f}s", file=out, flush=True)
            return manifest

    def stamp(self, key: str, exploratory: bool) -> dict:
        return {"key": key, "git": git_stamp(self.root), "freeze_digest": self.freeze_digest,
                "profile": self.profile.name, "exploratory": exploratory}

    def _input_dirs(self, node: Node, done: dict[str, dict]) -> dict:
        """upstream -> its output folder; {cell_id: folder} when reading a whole matrix stage."""
        out: dict = {}
        for up in node.stage.needs:
            dirs = {u.cell_id: self.store.out_dir(done[u.label]["key"]) for u in self.upstream(node, up)}
            cellwise = node.stage.matrix is not None and self.pipeline.stages[up].matrix == node.stage.matrix
            out[up] = next(iter(dirs.values())) if (None in dirs or (cellwise and len(dirs) == 1)) else dirs
        return out

    def _input_cells(self, node: Node) -> dict:
        return {up: {u.cell_id: u.cell for u in self.upstream(node, up)}
                for up in node.stage.needs if self.pipeline.stages[up].matrix is not None}

    def _after(self, node: Node, key: str) -> None:
        """Point the profile's ref at this artifact and refresh its published copies.

        On a no-op run nothing changes, so nothing is written (refs are fsynced files)."""
        ref = self.store.read_ref(self.profile.name, node.stage.name, node.cell_id)
        unchanged = ref is not None and ref["key"] == key
        if not unchanged:
            self.store.write_ref(self.profile.name, node.stage.name, node.cell_id, key)
        for rel in node.stage.publish:
            src = self.store.out_dir(key) / rel
            if not src.exists():
                continue
            dest = self.results_dir / (rel if node.cell_id is None else Path(node.stage.name) / node.cell_id / rel)
            if unchanged and dest.exists() and dest.stat().st_size == src.stat().st_size:
                continue
            dest.parent.mkdir(parents=True, exist_ok=True)
            tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
            shutil.copyfile(src, tmp)
            os.replace(tmp, dest)
        self._index[node.label] = str(self.store.out_dir(key))

    def _write_index(self) -> None:
        """results/<profile>/artifacts.json: node -> store folder, merged with what was there."""
        if not self._index:
            return
        path = self.results_dir / "artifacts.json"
        try:
            data = json.loads(path.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            data = {}
        if any(data.get(k) != v for k, v in self._index.items()):
            write_json_atomic(path, {**data, **self._index})


@dataclasses.dataclass
class RunReport:
    ran: list[str] = dataclasses.field(default_factory=list)
    reused: list[str] = dataclasses.field(default_factory=list)
    skipped: list[str] = dataclasses.field(default_factory=list)
    corrupt: list[str] = dataclasses.field(default_factory=list)
    would_run: list[str] = dataclasses.field(default_factory=list)
    planned: list[str] = dataclasses.field(default_factory=list)
    failed: dict[str, str] = dataclasses.field(default_factory=dict)

    def summary(self) -> str:
        s = f"ran {len(self.ran)}, reused {len(self.reused)}, failed {len(self.failed)}, skipped {len(self.skipped)}"
        if self.would_run:
            s += f", would run {len(self.would_run)}"
        if self.corrupt:
            s += f", recomputed after failed verification {len(self.corrupt)}"
        return s


def explain(old: dict, new: dict) -> list[str]:
    """Human reasons why a node's key changed, from its previous and current components."""
    reasons = []
    for kind, label in (("params", "param"), ("files", "file"), ("code", "code"), ("inputs", "input")):
        a, b = old.get(kind) or {}, new.get(kind) or {}
        for k in sorted(set(a) | set(b)):
            if k not in a:
                reasons.append(f"{label} {k} added")
            elif k not in b:
                reasons.append(f"{label} {k} removed")
            elif a[k] != b[k]:
                if kind == "params":
                    reasons.extend(f"param {k}{sub} changed" for sub in _param_diff(a[k], b[k]))
                else:
                    reasons.append(f"{label} {k} changed")
    if old.get("freeze") != new.get("freeze"):
        reasons.append("freeze.yaml changed")
    if old.get("exploratory") != new.get("exploratory"):
        reasons.append("exploratory flag changed")
    return reasons


def _param_diff(a, b, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                out.extend(_param_diff(a.get(k), b.get(k), f"{prefix}.{k}"))
        return out
    return [prefix]


def _load_entry(spec: StageSpec, root: Path):
    module, func = spec.entry.split(":")
    for path in (str(root / "src"), str(root)):  # entries resolve inside the repository first
        if path not in sys.path:
            sys.path.insert(0, path)
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        raise ConfigError("pipeline.yaml", f"stages.{spec.name}.entry", f"cannot import '{module}': {exc}") from None
    if not hasattr(mod, func):
        raise ConfigError("pipeline.yaml", f"stages.{spec.name}.entry", f"'{module}' has no function '{func}'")
    return getattr(mod, func)


def _iso(t: float) -> str:
    return datetime.fromtimestamp(t, timezone.utc).isoformat(timespec="seconds")
