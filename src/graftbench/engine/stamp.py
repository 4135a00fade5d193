"""Provenance stamped into every artifact: commit, tag, dirty flag (and a digest of the
uncommitted diff), the environment (library versions, Python, the uv.lock digest, torch's CUDA and
cuDNN, the GPU and its driver, determinism settings, the container image), host."""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import platform
import socket
import subprocess
import sys
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo), else what the platform module says."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


@functools.lru_cache(maxsize=8)
def git_stamp(root: Path) -> dict:
    """{commit, describe, dirty, diff_sha256}; `describe` is the nearest tag (``git describe --tags
    --always``); `diff_sha256` digests the uncommitted change of tracked files when dirty, so two
    dirty runs can tell whether they ran the same edit."""
    commit = _git(root, "rev-parse", "HEAD")
    if commit is None and os.environ.get("GRAFTBENCH_COMMIT"):
        # a copy without .git (the container image): the commit/tag it was built from, stamped at build time
        return {
            "commit": os.environ["GRAFTBENCH_COMMIT"],
            "describe": os.environ.get("GRAFTBENCH_DESCRIBE"),
            "dirty": None,
            "diff_sha256": None,
        }
    status = _git(root, "status", "--porcelain", "--untracked-files=no")
    dirty = bool(status) if status is not None else None
    diff = _git(root, "diff", "HEAD", "--binary") if dirty else None
    return {
        "commit": commit,
        "describe": _git(root, "describe", "--tags", "--always", "--dirty") if commit else None,
        "dirty": dirty,
        "diff_sha256": hashlib.sha256(diff.encode()).hexdigest() if diff else None,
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


@functools.lru_cache(maxsize=4)
def _file_sha256(path: Path) -> str | None:
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None


def environment_stamp(root: Path, names: tuple[str, ...]) -> dict:
    """What the node ran under. torch's CUDA/cuDNN, the GPU and the determinism settings are read
    only if the stage imported torch (a stage that did not cannot depend on them)."""
    env = {
        "libraries": library_versions(names),
        "python": platform.python_version(),
        "uv_lock_sha256": _file_sha256(Path(root) / "uv.lock"),
        "container_image": os.environ.get("GRAFTBENCH_IMAGE")
        or ("unknown image (in a container)" if Path("/.dockerenv").exists() else None),
    }
    torch = sys.modules.get("torch")
    if torch is not None:
        env["torch"] = {
            "version": torch.__version__,
            "cuda": torch.version.cuda,
            "cudnn": torch.backends.cudnn.version() if torch.backends.cudnn.is_available() else None,
            "gpu": _gpu(torch),
        }
        env["determinism"] = {
            "deterministic_algorithms": torch.are_deterministic_algorithms_enabled(),
            "cudnn_deterministic": torch.backends.cudnn.deterministic,
            "cudnn_benchmark": torch.backends.cudnn.benchmark,
            "cublas_workspace_config": os.environ.get("CUBLAS_WORKSPACE_CONFIG"),
        }
    return env


def _gpu(torch) -> dict | None:
    if not torch.cuda.is_available():
        return None
    return {
        "name": torch.cuda.get_device_name(0),
        "capability": list(torch.cuda.get_device_capability(0)),
        "driver": _nvidia_driver(),
    }


@functools.lru_cache(maxsize=1)
def _nvidia_driver() -> str | None:
    try:
        out = subprocess.run(
            ["nvidia-smi", "--query-gpu=driver_version", "--format=csv,noheader"],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip().splitlines()[0] if out.returncode == 0 and out.stdout.strip() else None


def environment_digest(env: dict) -> str:
    """One digest per environment, for grouping results rows (host names are not part of it)."""
    import json

    return hashlib.sha256(json.dumps(env, sort_keys=True, default=str).encode()).hexdigest()


def host_stamp() -> dict:
    return {"hostname": socket.gethostname(), "platform": platform.platform()}


def reset_peak_rss() -> None:
    """Start this process's peak-memory count afresh (Linux: clear_refs 5 resets VmHWM), so a
    worker that runs many nodes reports each node's own peak, not the largest so far."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


def _cuda_in_use():
    """torch.cuda when this process has initialised CUDA, else None (the engine imports no torch:
    a stage that used the GPU has imported it already)."""
    torch = sys.modules.get("torch")
    cuda = getattr(torch, "cuda", None)
    return cuda if cuda is not None and cuda.is_available() and cuda.is_initialized() else None


def reset_peak_gpu() -> None:
    """Start the GPU's peak-memory count afresh for the next node, after returning the cached
    blocks the last node left (one worker runs many nodes: without this every node after a
    pi0.5 node would report pi0.5's peak, and hold its cache)."""
    cuda = _cuda_in_use()
    if cuda is not None:
        import gc

        gc.collect()
        cuda.empty_cache()
        cuda.reset_peak_memory_stats()


def peak_gpu_mb() -> float | None:
    """Peak GPU memory allocated since `reset_peak_gpu` (None: this process has not used CUDA)."""
    cuda = _cuda_in_use()
    return None if cuda is None else round(cuda.max_memory_allocated() / 2**20, 1)


def peak_rss_mb() -> float:
    """Peak resident memory since `reset_peak_rss` (VmHWM), else of the whole process (getrusage)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return round(int(line.split()[1]) / 1024, 1)
    except OSError:
        pass
    import resource

    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
