"""Where nodes run: in this process (`local`) or as SLURM array jobs through submitit (`slurm`).

Both call the same `execute` (engine/execute.py, through `Workspace.execute` or `run_node_job`),
which takes the node's lock in the shared store and publishes atomically, so a SLURM job and a
local run can never corrupt each other's results.

The scheduler (engine/schedule.py) works across stages (a node is submitted as soon as every node
it reads has settled) and talks to an executor through three calls: `free()` (how many more nodes
it takes now), `submit(entry, done, force)` and `wait()` (the (entry, manifest, error) of at least
one finished node). `close()` ends its workers.
"""

from __future__ import annotations

import sys

from .errors import ConfigError, GraftbenchError, Interrupted, StageFailed


def make_executor(name: str, ws, job, run_here, workers: int | None = None, out=None, progress=None):
    """`job` is the module-level function a worker calls with `job_args` (picklable by name);
    `run_here(entry, done, force, out)` runs a node in this process. Both come from the scheduler,
    so this module imports neither it nor the execution."""
    if name == "local":
        return LocalExecutor(ws, job, run_here, workers, out, progress)
    if name == "slurm":
        return SlurmExecutor(ws, job, out, progress)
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


class _NoProgress:
    workers = 1

    def started(self, labels):
        pass

    def finished(self, label, failed=False):
        pass


class LocalExecutor:
    """On this machine: sequential in this process, or `workers` processes side by side.

    workers = `executor.local.workers` of the profile, else one per visible CUDA device (each
    worker then sees only its own GPU), else 1. A CPU profile may ask for more than one worker
    when each stage runs single-threaded (`train.threads: 1`): on 2 cores two cells then run at
    once. The worker processes live for the whole run (a fresh process would spend seconds
    importing torch and lerobot per node); each job rebuilds the workspace and re-checks the
    node's key, exactly like a SLURM job.
    """

    def __init__(self, ws, job, run_here, workers: int | None = None, out=None, progress=None):
        self.ws, self.job, self.run_here = ws, job, run_here
        self.out = out or sys.stderr
        self.progress = progress or _NoProgress()
        settings = dict(ws.profile.data.get("executor", {}).get("local", {}) or {})
        self.requested = workers or settings.get("workers")
        self.gpus: list[str] | None = None  # found on first use: a no-op run never imports torch
        self.workers = 1
        self.pool = None
        self.queued: list[tuple] = []  # sequential mode: (entry, done, force) to run in wait()
        self.futures: dict = {}  # parallel mode: future -> entry

    def _start(self) -> None:
        if self.gpus is None:
            self.gpus = _visible_gpus()
            self.workers = int(self.requested or max(1, len(self.gpus)))
            self.progress.workers = self.workers

    def free(self) -> int:
        self._start()
        return self.workers - len(self.futures) - len(self.queued)

    def running(self) -> list[str]:
        return [e.node.label for e in self.futures.values()] + [q[0].node.label for q in self.queued]

    def submit(self, entry, done, force: bool, alone: bool = False) -> None:
        """`alone`: nothing else runs or is ready, so every other node waits for this one; it then
        runs in this process, as with one worker (no worker to start, and a kill of this process
        stops it)."""
        self._start()
        if self.workers == 1 or (alone and not self.futures):
            self.queued.append((entry, done, force))
            return
        if self.pool is None:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            ctx = mp.get_context("spawn")  # no forked torch state, same as a fresh SLURM job
            slots = ctx.Queue()
            for i in range(self.workers):
                slots.put(self.gpus[i % len(self.gpus)] if self.gpus else None)
            self.pool = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_claim_device, initargs=(slots,))
        self.futures[self.pool.submit(self.job, *job_args(self.ws, entry, force))] = entry
        self.progress.started(self.running())

    def wait(self) -> list[tuple]:
        if self.queued:
            entry, done, force = self.queued.pop(0)
            self.progress.started([entry.node.label])
            try:
                result = (entry, self.run_here(entry, done, force, self.out), None)
            except StageFailed as exc:
                print(f"!! {exc}", file=self.out)
                result = (entry, None, str(exc))
            self.progress.finished(entry.node.label, failed=result[2] is not None)
            return [result]
        from concurrent.futures import FIRST_COMPLETED
        from concurrent.futures import wait as wait_futures

        try:
            finished, _ = wait_futures(list(self.futures), return_when=FIRST_COMPLETED)
        except KeyboardInterrupt:
            running = self.running()
            self.close(cancel=True)
            raise Interrupted(", ".join(running) or "a parallel run") from None
        results = []
        for future in finished:
            entry = self.futures.pop(future)
            try:
                results.append((entry, future.result(), None))
            except Exception as exc:  # the worker's StageFailed (or a crash) names the node
                if isinstance(exc, GraftbenchError) and not isinstance(exc, StageFailed):
                    self.close(cancel=True)
                    raise  # a store or input problem: the same for every cell, stop here
                print(f"!! {entry.node.label}: {exc}", file=self.out)
                results.append((entry, None, str(exc)))
            self.progress.finished(entry.node.label, failed=results[-1][2] is not None)
        self.progress.started(self.running())
        return results

    def close(self, cancel: bool = False) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=not cancel, cancel_futures=cancel)
            self.pool = None
        self.futures.clear()
        self.queued.clear()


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
    """Worker initialiser: pin this process to one GPU (or none) before torch touches CUDA, and
    die with the submitting process (Linux), so that killing `graftbench run` never leaves a
    worker computing on: its node publishes nothing, and its checkpoints let a re-run resume."""
    import os

    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # not Linux: a killed run's workers finish their node; the per-key lock keeps it safe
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
    """One array job per wave of ready nodes (every node ready when the previous wave ended); a
    failed node is retried once, then reported by name."""

    def __init__(self, ws, job, out=None, progress=None):
        import submitit  # noqa: F401  (fail early with a clear import error)

        self.ws, self.job = ws, job
        self.out = out or sys.stderr
        self.progress = progress or _NoProgress()
        self.settings = dict(ws.profile.data.get("executor", {}).get("slurm", {}) or {})
        self.pending: list[tuple] = []  # (entry, force)

    def free(self) -> int:
        return sys.maxsize  # the cluster queues what it cannot run yet

    def running(self) -> list[str]:
        return [e.node.label for e, _ in self.pending]

    def submit(self, entry, done, force: bool, alone: bool = False) -> None:
        self.pending.append((entry, force))

    def close(self, cancel: bool = False) -> None:
        self.pending.clear()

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

    def wait(self) -> list[tuple]:
        wave, self.pending = self.pending, []
        results: dict[int, tuple] = {}
        todo = list(range(len(wave)))
        for attempt in (1, 2):
            if not todo:
                break
            ex = self._executor()
            jobs = []
            with ex.batch():
                for i in todo:
                    entry, force = wave[i]
                    jobs.append((i, ex.submit(self.job, *job_args(self.ws, entry, force))))
            print(
                f"submitted {len(jobs)} job(s) to SLURM (attempt {attempt}): "
                f"{jobs[0][1].job_id.split('_')[0] if jobs else ''}",
                file=self.out,
                flush=True,
            )
            failed = []
            self.progress.started([wave[i][0].node.label for i, _ in jobs])
            for i, job in jobs:
                label = wave[i][0].node.label
                try:
                    results[i] = (wave[i][0], job.result(), None)
                    print(f"<< {label}: job {job.job_id} done", file=self.out)
                except KeyboardInterrupt:
                    raise Interrupted(f"SLURM wave {jobs[0][1].job_id.split('_')[0]} (jobs keep running)") from None
                except Exception as exc:  # submitit wraps the worker's exception
                    msg = _worker_error(exc)
                    print(f"!! {label}: job {job.job_id} failed (attempt {attempt}): {msg}", file=self.out)
                    results[i] = (wave[i][0], None, f"job {job.job_id}: {msg}")
                    failed.append(i)
                if i not in failed or attempt == 2:
                    self.progress.finished(label, failed=results[i][2] is not None)
            todo = failed
        return [results[i] for i in range(len(wave))]
