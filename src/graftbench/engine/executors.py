"""Where nodes run: in this process (`local`) or as SLURM array jobs through submitit (`slurm`).

Both call the same `Workspace.execute`, which takes the node's lock in the shared store and
publishes atomically, so a SLURM job and a local run can never corrupt each other's results.
"""
from __future__ import annotations

import sys
from pathlib import Path

from .errors import ConfigError, StageFailed


def make_executor(name: str, ws, workers: int | None = None):
    if name == "local":
        return LocalExecutor(ws, workers)
    if name == "slurm":
        return SlurmExecutor(ws)
    raise ConfigError("--executor", name, "unknown executor", "use 'local' or 'slurm'")


class LocalExecutor:
    """On this machine: sequential in this process, or `workers` processes side by side.

    workers = `executor.local.workers` of the profile, else one per visible CUDA device (each
    worker then sees only its own GPU), else 1. A CPU profile may ask for more than one worker
    when each stage runs single-threaded (`train.threads: 1`): on 2 cores two cells then run at
    once. Workers rebuild the workspace and re-check each node's key, exactly like SLURM jobs.
    """

    def __init__(self, ws, workers: int | None = None):
        self.ws = ws
        settings = dict(ws.profile.data.get("executor", {}).get("local", {}) or {})
        self.requested = workers or settings.get("workers")
        self.gpus: list[str] | None = None  # found on first use: a no-op run never imports torch
        self.workers = 1

    def run_nodes(self, todo, done, force=False, out=None):
        out = out or sys.stderr
        if self.gpus is None:
            self.gpus = _visible_gpus()
            self.workers = int(self.requested or max(1, len(self.gpus)))
        if self.workers == 1 or len(todo) == 1:
            return [self._one(node, comps, key, done, force, out) for node, comps, key in todo]
        return self._parallel(todo, force, out)

    def _one(self, node, comps, key, done, force, out):
        try:
            return self.ws.execute(node, comps, key, done, force=force, out=out), None
        except StageFailed as exc:
            print(f"!! {exc}", file=out)
            return None, str(exc)

    def _parallel(self, todo, force, out):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor
        ctx = mp.get_context("spawn")  # no forked torch state, same as a fresh SLURM job
        slots = ctx.Queue()
        for i in range(self.workers):
            slots.put(self.gpus[i % len(self.gpus)] if self.gpus else None)
        ws = self.ws
        results: list = [None] * len(todo)
        with ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_claim_device, initargs=(slots,)) as pool:
            futures = {pool.submit(run_node_job, str(ws.root), str(ws.profile_path), str(ws.store.root),
                                   ws.exploratory, node.label, key, force): i
                       for i, (node, comps, key) in enumerate(todo)}
            for future, i in futures.items():
                try:
                    results[i] = (future.result(), None)
                except Exception as exc:  # the worker's StageFailed (or a crash) names the node
                    print(f"!! {todo[i][0].label}: {exc}", file=out)
                    results[i] = (None, str(exc))
        return results


def _visible_gpus() -> list[str]:
    import os
    env = os.environ.get("CUDA_VISIBLE_DEVICES")
    if env is not None:
        return [d for d in env.split(",") if d.strip()]
    try:
        import torch
        return [str(i) for i in range(torch.cuda.device_count())]
    except Exception:
        return []


def _claim_device(slots) -> None:
    """Worker initialiser: pin this process to one GPU (or none) before torch touches CUDA."""
    import os
    device = slots.get()
    if device is not None:
        os.environ["CUDA_VISIBLE_DEVICES"] = device


def run_node_job(root: str, profile: str, store_root: str, exploratory: bool, label: str, key: str,
                 force: bool) -> dict:
    """Entry point of one SLURM job: rebuild the workspace, check the key, run the node."""
    from .runner import Workspace
    ws = Workspace(Path(root), profile, Path(store_root), exploratory)
    node = ws.node(label)
    done: dict[str, dict] = {}  # the fresh upstream artifacts, as the submitter saw them
    for name in ws.pipeline.upstream_closure([node.stage.name]):
        for n in ws.nodes[name]:
            if n.stage.name != node.stage.name:
                ws._status(n, done)
    comps, why = ws.components(node, done)
    if comps is None:
        raise StageFailed(label, f"inputs not available on the worker: {why}")
    from .hashing import sha256_json
    if sha256_json(comps) != key:
        raise StageFailed(label, "the worker computed a different cache key (code or config differs from the submitter's)")
    return ws.execute(node, comps, key, done, force=force)


def _worker_error(exc: Exception) -> str:
    """The worker's own exception line out of submitit's wrapper (trace, then log paths)."""
    lines = [line.strip() for line in str(exc).splitlines()]
    cut = next((i for i, line in enumerate(lines) if line.startswith("You can check")), len(lines))
    body = [line for line in lines[:cut] if line and not set(line) <= {"-"}]
    return body[-1] if body else type(exc).__name__


class SlurmExecutor:
    """One array job per wave of ready nodes; a failed node is retried once, then reported by name."""

    def __init__(self, ws):
        import submitit  # noqa: F401  (fail early with a clear import error)
        self.ws = ws
        self.settings = dict(ws.profile.data.get("executor", {}).get("slurm", {}) or {})

    def _executor(self):
        import submitit
        folder = self.ws.store.root / "slurm" / "%j"
        ex = submitit.AutoExecutor(folder=str(folder), cluster="slurm")
        s = self.settings
        params = {"timeout_min": int(s.get("timeout_min", 60)), "slurm_partition": s.get("partition"),
                  "mem_gb": s.get("mem_gb"), "cpus_per_task": s.get("cpus_per_task"),
                  "gpus_per_node": s.get("gpus_per_node"), "slurm_array_parallelism": s.get("array_parallelism")}
        ex.update_parameters(name=f"graftbench-{self.ws.profile.name}",
                             **{k: v for k, v in params.items() if v is not None})
        return ex

    def run_nodes(self, todo, done, force=False, out=None):
        out = out or sys.stderr
        results: dict[int, tuple] = {}
        pending = list(range(len(todo)))
        for attempt in (1, 2):
            if not pending:
                break
            ex = self._executor()
            jobs = []
            with ex.batch():
                for i in pending:
                    node, comps, key = todo[i]
                    jobs.append((i, ex.submit(run_node_job, str(self.ws.root), str(self.ws.profile_path),
                                              str(self.ws.store.root), self.ws.exploratory, node.label, key, force)))
            print(f"submitted {len(jobs)} job(s) to SLURM (attempt {attempt}): "
                  f"{jobs[0][1].job_id.split('_')[0] if jobs else ''}", file=out, flush=True)
            failed = []
            for i, job in jobs:
                try:
                    results[i] = (job.result(), None)
                    print(f"<< {todo[i][0].label}: job {job.job_id} done", file=out)
                except Exception as exc:  # submitit wraps the worker's exception
                    msg = _worker_error(exc)
                    print(f"!! {todo[i][0].label}: job {job.job_id} failed (attempt {attempt}): {msg}", file=out)
                    results[i] = (None, f"job {job.job_id}: {msg}")
                    failed.append(i)
            pending = failed
        return [results[i] for i in range(len(todo))]
