"""Execute and publish: one node under its per-key lock, in this process, a worker or a SLURM job.

`execute` takes the node's lock in the store, reuses what another process published meanwhile,
else calls the stage's entry with its `StageContext`, checks the declared outputs, writes the
manifest (components, stamps, execution facts) and publishes atomically. `publish_refs` then
points the profile's ref at the artifact and refreshes its published copies in results/<profile>/.
`run_node_job` is what a worker process or SLURM job calls: it rebuilds the workspace and refuses
a node whose key differs from the submitter's.
"""

from __future__ import annotations

import errno
import importlib
import os
import shutil
import sys
import time
import traceback
from pathlib import Path
from typing import TYPE_CHECKING

from . import registry
from .config import ConfigError, StageSpec
from .context import StageContext
from .errors import GraftbenchError, Interrupted, StageFailed, StoreError
from .progress import Discard
from .provenance import history, iso
from .stamp import environment_stamp, git_stamp, host_stamp, peak_gpu_mb, peak_rss_mb, reset_peak_gpu, reset_peak_rss
from .store import Manifest, _store_error

if TYPE_CHECKING:
    from .nodes import Node
    from .plan import PlanEntry
    from .workspace import Workspace


def execute(
    ws: Workspace, node: Node, entry: PlanEntry, done: dict[str, Manifest], force: bool = False, out=None
) -> Manifest:
    """Run one node under its lock and publish it; reuse instead if another process just did."""
    out = out or (Discard() if ws.quiet else sys.stderr)
    key = entry.key
    with ws.store.lock(key):
        if not force:
            existing = ws.store.manifest(key)
            if existing is not None and ws.store.verify(key)[0]:
                print(f"== {node.label}: published meanwhile by another process, reused", file=out)
                return existing
        work = ws.store.new_workdir(key)
        reset_peak_rss()
        reset_peak_gpu()
        started, cpu0 = time.time(), time.process_time()
        print(f">> {node.label}  [{key[:12]}]", file=out, flush=True)
        ctx = stage_context(ws, node, entry, done, work / "out")
        _call_stage(ws, node, entry, ctx, work)
        ended = time.time()
        execution = {
            "started": iso(started),
            "ended": iso(ended),
            "wall_s": round(ended - started, 3),
            "cpu_s": round(time.process_time() - cpu0, 3),
            "peak_rss_mb": peak_rss_mb(),
        }
        if (gpu := peak_gpu_mb()) is not None:
            execution["peak_gpu_mb"] = gpu
        manifest = ws.store.publish(key, work, _manifest(ws, node, entry, ctx, execution))
        shutil.rmtree(ws.store.root / "scratch" / key, ignore_errors=True)
        print(f"<< {node.label}  done in {ended - started:.1f}s", file=out, flush=True)
        return manifest


def stage_context(ws: Workspace, node: Node, entry: PlanEntry, done: dict[str, Manifest], out: Path) -> StageContext:
    """What the stage function receives: its params, its inputs, a folder to write into."""
    comps = entry.components
    return StageContext(
        stage=node.stage.name,
        cell=node.cell,
        cell_id=node.cell_id,
        params=ws.resolved_params(node),
        upstream=ws.upstream_artifacts(node, done),
        out=out,
        profile=ws.profile.name,
        profile_path=ws.profile_path,
        root=ws.root,
        exploratory=comps["exploratory"],
        freeze=ws.freeze.data,
        key=entry.key,
        store_root=ws.store.root,
        from_release=bool(comps.get("from_release")),
        history=history(ws, node, done) if node.stage.history else [],
        scratch=ws.store.root / "scratch" / entry.key,
        typed=ws.profile.typed,
    )


def _call_stage(ws: Workspace, node: Node, entry: PlanEntry, ctx: StageContext, work: Path) -> None:
    """The stage's entry, scoped to the registry entries it declared; any failure removes the work
    folder and becomes one StageFailed (or the store / interrupt error it really is)."""
    used = list(entry.components.get("registry") or {})
    wildcards = sorted({u.split(".", 1)[0] for u in node.stage.uses if u.split(".")[1] == "*"})
    try:
        fn = load_entry(node.stage, ws.root)
        with registry.scope(node.stage.name, used, wildcards, ws.registries):
            fn(ctx)
        missing = [o for o in node.stage.outputs if not (work / "out" / o).exists()]
        if missing:
            raise StageFailed(node.label, f"declared outputs not written: {missing}")
    except BaseException as exc:
        shutil.rmtree(work, ignore_errors=True)
        if isinstance(exc, KeyboardInterrupt):
            raise Interrupted(node.label) from None
        if isinstance(exc, StageFailed | StoreError | Interrupted | SystemExit):
            raise
        if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EACCES, errno.EROFS):
            raise _store_error(ws.store.root, exc) from None
        detail = (
            str(exc)
            if isinstance(exc, GraftbenchError)
            else "".join(traceback.format_exception_only(type(exc), exc)).strip()
        )
        raise StageFailed(node.label, detail) from exc


def _manifest(ws: Workspace, node: Node, entry: PlanEntry, ctx: StageContext, execution: dict) -> Manifest:
    """The node's record before its outputs are hashed (Store.publish adds them)."""
    comps = entry.components
    profile_path = ws.profile_path.relative_to(ws.root) if ws.profile_path.is_relative_to(ws.root) else ws.profile_path
    return Manifest(
        key=entry.key,
        stage=node.stage.name,
        cell=node.axes,  # the mapping: a manifest is JSON
        cell_id=node.cell_id,
        profile=ws.profile.name,
        profile_path=str(profile_path),
        components=comps,
        outputs={},
        exploratory=comps["exploratory"],
        freeze_digest=ws.freeze_digest,
        freeze_deviations=ws.deviations,
        git=git_stamp(ws.root),
        environment=environment_stamp(ws.root, ws.pipeline.stamp_libraries),
        settings=entry.settings,
        execution={
            **execution,
            "host": host_stamp(),
            "pid": os.getpid(),  # the worker process (a run's timeline puts each node on its worker)
            "overrides": dict(ws.overrides),
            "notes": ctx.notes,
            # settings in force that can change the last bits of the outputs on CPU
            "settings_may_change_bits": sorted(
                k for k in entry.settings if ws.pipeline.settings[k].get("may_change_bits")
            ),
        },
    )


def publish_refs(ws: Workspace, node: Node, key: str) -> Path:
    """Point the profile's ref at this artifact and refresh its published copies; returns the
    artifact's output folder (for results/<profile>/artifacts.json).

    On a no-op run nothing changes, so nothing is written (refs are fsynced files)."""
    ref = ws.store.read_ref(ws.profile.name, node.stage.name, node.cell_id)
    unchanged = ref is not None and ref["key"] == key
    if not unchanged:
        ws.store.write_ref(ws.profile.name, node.stage.name, node.cell_id, key)
    for rel in node.stage.publish:
        src = ws.store.out_dir(key) / rel
        if not src.exists():
            continue
        dest = ws.results_dir / (rel if node.cell_id is None else Path(node.stage.name) / node.cell_id / rel)
        if unchanged and dest.exists() and dest.stat().st_size == src.stat().st_size:
            continue
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
        shutil.copyfile(src, tmp)  # a copy, not the bytes in memory: a report PDF can be large
        os.replace(tmp, dest)
    return ws.store.out_dir(key)


def run_node_job(
    root: str, profile: str, store_root: str, exploratory: bool, overrides: list, label: str, key: str, force: bool
) -> Manifest:
    """Entry point of one worker process or SLURM job: rebuild the workspace, check the key, run."""
    from .plan import Planner
    from .workspace import Workspace

    ws = Workspace(Path(root), profile, Path(store_root), exploratory, overrides=overrides)
    planner = Planner(ws)
    node = ws.node(label)
    done = planner.fresh_upstream(node.stage.name)  # the fresh upstream artifacts, as the submitter saw them
    entry = planner.assess(node, done)
    if entry.components is None:
        why = [
            f"{e.node.label}: {e.state}, {e.reason}"
            for e in planner.plan([node.stage.name])
            if e.node.label not in done
        ]
        raise StageFailed(label, f"inputs not available on the worker: {entry.reason} ({'; '.join(why[:2])})")
    if entry.key != key:
        raise StageFailed(
            label, "the worker computed a different cache key (code or config differs from the submitter's)"
        )
    return execute(ws, node, entry, done, force=force)


def load_entry(spec: StageSpec, root: Path):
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
