"""Where nodes run: in this process (`local`) or as SLURM array jobs through submitit (`slurm`).

Both call the same `Workspace.execute`, which takes the node's lock in the shared store and
publishes atomically, so a SLURM job and a local run can never corrupt each other's results.
"""

from __future__ import annotations

import sys

from .errors import ConfigError, GraftbenchError, Interrupted, StageFailed


def make_executor(name: str, ws, job, workers: int | None = None):
    """`job` is the module-level function a worker calls with `job_args` (picklable by name, so
    this module never imports the runner)."""
    if name == "local":
        return LocalExecutor(ws, job, workers)
    if name == "slurm":
        return SlurmExecutor(ws, job)
    raise ConfigError("--executor", name, "unknown executor", "use 'local' or 'slurm'")


def job_args(ws, entry, force: bool) -> tuple:
    return (
        str(ws.root),
        str(ws.profile_path),
        str(ws.store.root),
        ws.exploratory,
        ws.overrides,
        entry.node.label,
        entry.key,
        force,
    )


class LocalExecutor:
    """On this machine: sequential in this process, or `workers` processes side by side.

    workers = `executor.local.workers` of the profile, else one per visible CUDA device (each
    worker then sees only its own GPU), else 1. A CPU profile may ask for more than one worker
    when each stage runs single-threaded (`train.threads: 1`): on 2 cores two cells then run at
    once. Workers rebuild the workspace and re-check each node's key, exactly like SLURM jobs.
    """

    def __init__(self, ws, job, workers: int | None = None):
        self.ws, self.job = ws, job
        settings = dict(ws.profile.data.get("executor", {}).get("local", {}) or {})
        self.requested = workers or settings.get("workers")
        self.gpus: list[str] | None = None  # found on first use: a no-op run never imports torch
        self.workers = 1

    def run_nodes(self, todo, done, force=False, out=None, progress=None):
        out = out or sys.stderr
        progress = progress or _NoProgress()
        if self.gpus is None:
            self.gpus = _visible_gpus()
            self.workers = int(self.requested or max(1, len(self.gpus)))
            progress.workers = self.workers
        if self.workers == 1 or len(todo) == 1:
            return [self._one(entry, done, force, out, progress) for entry in todo]
        return self._parallel(todo, force, out, progress)

    def _one(self, entry, done, force, out, progress):
        progress.started([entry.node.label])
        try:
            result = self.ws.execute(entry.node, entry, done, force=force, out=out), None
        except StageFailed as exc:
            print(f"!! {exc}", file=out)
            result = None, str(exc)
        progress.finished(entry.node.label, failed=result[1] is not None)
        return result

    def _parallel(self, todo, force, out, progress):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = mp.get_context("spawn")  # no forked torch state, same as a fresh SLURM job
        slots = ctx.Queue()
        for i in range(self.workers):
            slots.put(self.gpus[i % len(self.gpus)] if self.gpus else None)
        ws = self.ws
        results: list = [None] * len(todo)
        pool = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_claim_device, initargs=(slots,))
        futures = {pool.submit(self.job, *job_args(ws, entry, force)): i for i, entry in enumerate(todo)}
        order = list(futures)
        progress.started([todo[futures[f]].node.label for f in order[: self.workers]])
        try:
            for future in as_completed(futures):
                i = futures[future]
                try:
                    results[i] = (future.result(), None)
                except Exception as exc:  # the worker's StageFailed (or a crash) names the node
                    if isinstance(exc, GraftbenchError) and not isinstance(exc, StageFailed):
                        raise  # a store or input problem: the same for every cell, stop here
                    print(f"!! {todo[i].node.label}: {exc}", file=out)
                    results[i] = (None, str(exc))
                progress.finished(todo[i].node.label, failed=results[i][1] is not None)
                progress.started([todo[futures[f]].node.label for f in order if not f.done()][: self.workers])
        except KeyboardInterrupt:
            running = [todo[i].node.label for f, i in futures.items() if not f.done()]
            pool.shutdown(wait=False, cancel_futures=True)
            raise Interrupted(", ".join(running[: self.workers]) or "a parallel wave") from None
        pool.shutdown(wait=True)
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


def _worker_error(exc: Exception) -> str:
    """The worker's own exception line out of submitit's wrapper (trace, then log paths)."""
    lines = [line.strip() for line in str(exc).splitlines()]
    cut = next((i for i, line in enumerate(lines) if line.startswith("You can check")), len(lines))
    body = [line for line in lines[:cut] if line and not set(line) <= {"-"}]
    return body[-1] if body else type(exc).__name__


class SlurmExecutor:
    """One array job per wave of ready nodes; a failed node is retried once, then reported by name."""

    def __init__(self, ws, job):
        import submitit  # noqa: F401  (fail early with a clear import error)

        self.ws, self.job = ws, job
        self.settings = dict(ws.profile.data.get("executor", {}).get("slurm", {}) or {})

    def _executor(self):
        import submitit

        folder = self.ws.store.root / "slurm" / "%j"
        ex = submitit.AutoExecutor(folder=str(folder), cluster="slurm")
        s = self.settings
        params = {
            "timeout_min": int(s.get("timeout_min", 60)),
            "slurm_partition": s.get("partition"),
            "mem_gb": s.get("mem_gb"),
            "cpus_per_task": s.get("cpus_per_task"),
            "gpus_per_node": s.get("gpus_per_node"),
            "slurm_array_parallelism": s.get("array_parallelism"),
        }
        ex.update_parameters(
            name=f"graftbench-{self.ws.profile.name}", **{k: v for k, v in params.items() if v is not None}
        )
        return ex

    def run_nodes(self, todo, done, force=False, out=None, progress=None):
        out = out or sys.stderr
        progress = progress or _NoProgress()
        results: dict[int, tuple] = {}
        pending = list(range(len(todo)))
        for attempt in (1, 2):
            if not pending:
                break
            ex = self._executor()
            jobs = []
            with ex.batch():
                for i in pending:
                    jobs.append((i, ex.submit(self.job, *job_args(self.ws, todo[i], force))))
            print(
                f"submitted {len(jobs)} job(s) to SLURM (attempt {attempt}): "
                f"{jobs[0][1].job_id.split('_')[0] if jobs else ''}",
                file=out,
                flush=True,
            )
            failed = []
            progress.started([todo[i].node.label for i, _ in jobs])
            for i, job in jobs:
                try:
                    results[i] = (job.result(), None)
                    print(f"<< {todo[i].node.label}: job {job.job_id} done", file=out)
                except Exception as exc:  # submitit wraps the worker's exception
                    msg = _worker_error(exc)
                    print(f"!! {todo[i].node.label}: job {job.job_id} failed (attempt {attempt}): {msg}", file=out)
                    results[i] = (None, f"job {job.job_id}: {msg}")
                    failed.append(i)
                if i not in failed or attempt == 2:
                    progress.finished(todo[i].node.label, failed=results[i][1] is not None)
            pending = failed
        return [results[i] for i in range(len(todo))]


class _NoProgress:
    """Stands in when the caller shows no progress line."""

    workers = 1

    def started(self, labels) -> None:
        pass

    def finished(self, label, failed=False) -> None:
        pass
