"""How fast this machine does the generic kinds of work that first-run estimates are made of.

A stage's `estimate` function (pipeline.yaml) returns a `Work`: how much of each kind of work a
node does at the profile's sizes -- dense fp32 (or bf16) matrix products in GFLOP, convolutions in
GFLOP, memory traffic in GB, interpreter work (imports, data loading, Python loops) in millions of
`python` probe operations, and seconds that no machine speeds up (a child process's start, a
download). `Speed.seconds(work)` divides each kind by what this machine was measured to do.

The probe (`probe()`) measures each kind for under half a second on one thread: a 512x512 fp32 matrix
product, a bf16 one, a 3x3 convolution of 64 channels at 56x56, a 64 MB tensor copy, a Python
loop of dict and list operations. Each is the fastest of short repetitions, timed by the thread's
CPU clock: the machine's own speed, which a CPU quota's throttling does not slow (the quota is
`usable_cores`, which the progress line shares among the workers). A shared machine's load is
not the machine (a probe cached while other jobs ran would slow every later estimate); the
progress line learns it from the nodes that finish. It is cached per
machine in the store (`<store>/machine/probe-<digest>.json`, the digest of the host name, the CPU
model, the cores this process may use (`usable_cores`: its CPU affinity, and a CPU quota of its
cgroup) and the versions of Python, torch and numpy) and in the
user's cache folder (~/.cache/graftbench), so `graftbench run` probes a machine once;
`refresh=True` probes again. Nothing here knows the study: which kinds a node does,
and how much, is the estimate function's business (stages/estimates/).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import socket
import time
from pathlib import Path
from typing import NamedTuple

from .stamp import cpu_model

KINDS = ("matmul", "matmul_bf16", "conv", "copy", "python")
UNITS = {"matmul": "GFLOP/s", "matmul_bf16": "GFLOP/s", "conv": "GFLOP/s", "copy": "GB/s", "python": "Mop/s"}
PROBE_VERSION = 3  # a change of what the probe measures re-probes every machine


@dataclasses.dataclass(frozen=True)
class Work:
    """What a node does, by kind: GFLOP of fp32 / bf16 matrix products and of convolutions, GB of
    memory traffic, millions of `python` probe operations, and fixed seconds."""

    matmul: float = 0.0
    matmul_bf16: float = 0.0
    conv: float = 0.0
    copy: float = 0.0
    python: float = 0.0
    fixed_s: float = 0.0
    threads: int = 1  # intra-op threads of the node's arithmetic (matmul, conv)
    # child processes the node runs side by side, each on a core of its own (the work above is the
    # longest one's): what the node takes of the machine while it runs, beside the other nodes
    processes: int = 1
    # work a worker process does once, for whichever of its nodes needs it first, by what it is:
    # ((key, Work), ...), e.g. an import, or a checkpoint's sha256 that the process memoises. Not
    # in `Speed.seconds`: the progress line charges it to the first nodes that hold the key
    once: tuple = ()

    def __add__(self, other: Work) -> Work:
        summed = {f: getattr(self, f) + getattr(other, f) for f in _AMOUNTS}
        once = tuple({**dict(self.once), **dict(other.once)}.items())
        return Work(
            **summed,
            threads=max(self.threads, other.threads),
            processes=max(self.processes, other.processes),
            once=once,
        )

    def __mul__(self, k: float) -> Work:
        # k times the node's own work; what a process does once stays once
        scaled = {f: getattr(self, f) * k for f in _AMOUNTS}
        return Work(**scaled, threads=self.threads, processes=self.processes, once=self.once)

    __rmul__ = __mul__

    def on(self, threads: int) -> Work:
        """The same work, its arithmetic spread over `threads` intra-op threads."""
        return dataclasses.replace(self, threads=max(1, int(threads)))

    def side_by_side(self, processes: int) -> Work:
        """The same work, the longest of `processes` child processes that run at once."""
        return dataclasses.replace(self, processes=max(1, int(processes)))

    def first_in_process(self, key: str, work: Work) -> Work:
        """This work, and `work` done by whichever node of a worker process needs `key` first."""
        return dataclasses.replace(self, once=tuple({**dict(self.once), key: work}.items()))


def demand(work, cores: float) -> float:
    """The cores `work` occupies while it runs on a machine of `cores`, as `Speed.seconds` assumed
    them: its threads (no more than the machine's whole cores), or its child processes. A plain
    number of seconds: one."""
    if not isinstance(work, Work):
        return 1.0
    return float(max(work.processes, min(work.threads, max(1, int(cores)))))


_AMOUNTS = ("matmul", "matmul_bf16", "conv", "copy", "python", "fixed_s")
# what a second intra-op thread adds to matrix products and convolutions: measured on 2 cores,
# a SigLIP-B forward at batch 16 ran 1.7x faster on 2 threads than on one (2^0.8 = 1.74)
THREAD_EXPONENT = 0.8


@dataclasses.dataclass(frozen=True)
class Speed:
    """What one machine does per second of each kind of work (one thread), and where it was measured."""

    rates: dict  # kind -> units per second (UNITS)
    host: str = ""
    measured: str = ""  # ISO time of the probe
    cores: float = 1  # usable_cores(): fractional under a CPU quota

    def seconds(self, work) -> float:
        """Seconds `work` takes here: a `Work`, or a plain number of seconds (taken as given)."""
        if not isinstance(work, Work):
            return float(work)
        parallel = min(work.threads, max(1, self.cores)) ** THREAD_EXPONENT
        arithmetic = sum(getattr(work, kind) / self.rates[kind] for kind in ("matmul", "matmul_bf16", "conv"))
        serial = work.copy / self.rates["copy"] + work.python / self.rates["python"]
        return work.fixed_s + arithmetic / parallel + serial

    def demand(self, work) -> float:
        return demand(work, self.cores)

    def describe(self) -> str:
        r = self.rates
        return (
            f"fp32 matmul {r['matmul']:.0f} GFLOP/s, conv {r['conv']:.0f} GFLOP/s, copy {r['copy']:.1f} GB/s, "
            f"python {r['python']:.0f} Mop/s (one thread)"
        )


def machine_digest() -> str:
    """What the cache of a probe is keyed by: this host, its CPU and the libraries the work runs in."""
    import importlib.metadata

    def version(name: str) -> str | None:
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            return None

    facts = {
        "host": socket.gethostname(),
        "cpu": cpu_model(),
        "cores": usable_cores(),
        "python": platform.python_version(),
        "torch": version("torch"),
        "numpy": version("numpy"),
        "probe": PROBE_VERSION,
    }
    return hashlib.sha256(json.dumps(facts, sort_keys=True).encode()).hexdigest()[:16]


_CACHE: dict[str, Speed] = {}
_LAST: list[Speed] = []  # the speed this process's estimates last assumed (the progress line prints it)


def user_cache() -> Path:
    """The per-user cache folder the probe is also kept in (a fresh store need not probe again)."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "graftbench"


def machine(store_root: Path | None, refresh: bool = False) -> Speed:
    """This machine's speed: the probe cached in the store, else in the user's cache folder, else a
    new probe (about 2 s), cached in both."""
    digest = machine_digest()
    name = f"probe-{digest}.json"
    paths = [Path(store_root) / "machine" / name] if store_root is not None else []
    paths.append(user_cache() / name)
    speed = None if refresh else _CACHE.get(digest)
    for path in [] if refresh or speed is not None else paths:
        try:
            data = json.loads(path.read_text())
            speed = Speed(data["rates"], data.get("host", ""), data.get("measured", ""), data.get("cores", 1))
            break
        except (OSError, ValueError, KeyError):
            continue
    if speed is None:
        speed = probe()
    for path in paths:
        if not path.is_file() or refresh:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(f".tmp{os.getpid()}")
                tmp.write_text(json.dumps(dataclasses.asdict(speed), indent=1, sort_keys=True) + "\n")
                tmp.replace(path)
            except OSError:
                pass  # a read-only store or home: the probe is kept where it could be written
    _CACHE[digest] = speed
    _LAST[:] = [speed]
    return speed


def last() -> Speed | None:
    """The speed the estimates of this process last assumed (None: none was needed)."""
    return _LAST[0] if _LAST else None


_REFERENCE: list[dict] = []  # the probe readings the estimate module's constants were fitted at


class Guess(NamedTuple):
    """A node's first guess: seconds at this machine's speed, the cores it occupies meanwhile, and
    {key: seconds} of what a worker process does once (`Work.once`)."""

    seconds: float
    cores: float = 1.0
    once: dict | None = None


def first_guess(fn, cell, cfg, store_root: Path | None, speed: Speed | None = None) -> Guess:
    """A node's first guess from its stage's estimate function: the `Work` it returns divided by
    this machine's speed (`speed`, else the store's cached probe), and the cores that work
    occupies (`Speed.demand`); a number it returns is taken as seconds on one core. An estimate
    module may name the probe readings its constants were fitted at (`REFERENCE`), for the
    progress line."""
    import sys

    work = fn(cell, cfg)
    if not isinstance(work, Work):
        return Guess(float(work))
    reference = getattr(sys.modules.get(getattr(fn, "__module__", "")), "REFERENCE", None)
    if isinstance(reference, dict):
        _REFERENCE[:] = [reference]
    if speed is not None:
        _LAST[:] = [speed]
    else:
        speed = machine(store_root)
    once = {key: speed.seconds(part) for key, part in work.once}
    return Guess(speed.seconds(work), speed.demand(work), once)


def first_estimate(fn, cell, cfg, store_root: Path | None, speed: Speed | None = None) -> float:
    """The seconds of `first_guess`."""
    return first_guess(fn, cell, cfg, store_root, speed).seconds


def basis() -> str | None:
    """One line on what the first estimates assume: this machine's probed speed, and the speed of
    the machine the estimate constants were fitted on."""
    speed = last()
    if speed is None:
        return None
    line = f"time left: first guesses at this machine's speed ({speed.describe()}"
    if speed.cores:
        line += f", {_cores_text(speed.cores)}"
    line += ")"
    if _REFERENCE:
        ref = _REFERENCE[0]
        line += f"; the estimates were fitted at {ref.get('matmul', 0):.0f} GFLOP/s fp32 matmul, python {ref.get('python', 0):.0f} Mop/s"
    return line


def probe(seconds_per_kind: float = 0.4) -> Speed:
    """Measure every kind on one thread (see the module docstring)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with torch.no_grad():
            a, b = torch.randn(512, 512), torch.randn(512, 512)
            matmul = _rate(lambda: torch.mm(a, b), 2 * 512**3 / 1e9, seconds_per_kind)
            a16, b16 = torch.randn(128, 128).bfloat16(), torch.randn(128, 128).bfloat16()
            matmul_bf16 = _rate(lambda: torch.mm(a16, b16), 2 * 128**3 / 1e9, seconds_per_kind / 2)
            x, w = torch.randn(1, 64, 56, 56), torch.randn(64, 64, 3, 3)
            conv = _rate(
                lambda: torch.nn.functional.conv2d(x, w, padding=1), 2 * 56 * 56 * 64 * 64 * 9 / 1e9, seconds_per_kind
            )
            big = torch.empty(16 * 2**20)  # 64 MB of fp32
            big.uniform_()
            out = torch.empty_like(big)
            copy = _rate(lambda: out.copy_(big), 2 * big.numel() * 4 / 1e9, seconds_per_kind)  # read + write
    finally:
        torch.set_num_threads(threads)
    python = _rate(_python_op, 0.1, seconds_per_kind)  # 0.1 Mop per call
    return Speed(
        {"matmul": matmul, "matmul_bf16": matmul_bf16, "conv": conv, "copy": copy, "python": python},
        socket.gethostname(),
        time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        usable_cores(),
    )


def _cores_text(cores: float) -> str:
    if cores != int(cores):
        return f"{cores:.2f} cores (a CPU quota)"
    return f"{int(cores)} core{'s' if cores != 1 else ''}"


def usable_cores(cgroup_root: Path = Path("/sys/fs/cgroup"), proc_self: Path = Path("/proc/self")) -> float:
    """The cores this process's work may use: its CPU affinity (`taskset`, a SLURM cpuset) and,
    below that, the CPU quota of its cgroup or of any cgroup above it (`docker --cpus`, Kubernetes
    limits, `systemd-run -p CPUQuota=`, SLURM with ConstrainCores): quota / period, a fraction.

    The probe's short repetitions run between a quota's throttled periods, so it reads the core's
    own speed whatever the quota; the quota is what stretches a run (workers share
    `usable_cores`, engine/progress.py). Both cgroup versions: v2's `cpu.max` ("max 100000" or
    "70000 100000"), v1's `cpu.cfs_quota_us` / `cpu.cfs_period_us` (-1: none)."""
    cores = float(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))
    for quota in _cgroup_quotas(cgroup_root, proc_self):
        cores = min(cores, quota)
    return round(max(cores, 0.01), 2)


def _cgroup_quotas(cgroup_root: Path, proc_self: Path) -> list[float]:
    """The CPU quotas (in cores) of this process's cgroup and its ancestors, both versions."""
    try:
        lines = (proc_self / "cgroup").read_text().splitlines()
    except OSError:
        return []
    quotas = []
    for line in lines:
        hierarchy, _, rest = line.partition(":")
        controllers, _, path = rest.partition(":")
        if hierarchy == "0" and not controllers:  # v2: mounted at the root, or at unified/ beside v1
            mounts = [cgroup_root, cgroup_root / "unified"]
            read = _quota_v2
        elif "cpu" in controllers.split(","):
            mounts = [cgroup_root / controllers, cgroup_root / "cpu"]
            read = _quota_v1
        else:
            continue
        mount = next((m for m in mounts if m.is_dir()), None)
        if mount is None:
            continue
        folder = mount / path.lstrip("/")
        while True:
            quota = read(folder)
            if quota is not None:
                quotas.append(quota)
            if folder == mount:
                break
            folder = folder.parent
    return quotas


def _quota_v2(folder: Path) -> float | None:
    try:
        quota, period = (folder / "cpu.max").read_text().split()
        return None if quota == "max" else int(quota) / int(period)
    except (OSError, ValueError):
        return None


def _quota_v1(folder: Path) -> float | None:
    try:
        quota = int((folder / "cpu.cfs_quota_us").read_text())
        period = int((folder / "cpu.cfs_period_us").read_text())
    except (OSError, ValueError):
        return None
    return quota / period if quota > 0 and period > 0 else None


def _python_op() -> None:
    """A tenth of a million basic interpreter operations: what imports, collation and loops are made of."""
    d: dict = {}
    acc = []
    for i in range(10_000):  # 10 operations per turn
        d[i & 1023] = i
        acc.append(d.get(i & 511, 0) + i)
        if len(acc) > 64:
            acc.clear()


def _rate(fn, units_per_call: float, seconds: float) -> float:
    """Units per second of `fn`: the fastest of repetitions of at least 5 ms each, over `seconds`,
    each timed by this thread's CPU clock (`time.thread_time`), not the wall's. A shared machine's
    other work slows some repetitions, short ones less often, and the machine's own speed is the
    fastest; a CPU quota's throttled periods and the scheduler's preemptions stop the thread's
    clock, so neither slows a reading. (The probe of tour-quota, bench/eta_runs/, timed by the wall
    under a 0.8-core quota, read the interpreter at 27 Mop/s against 49-54 on this machine otherwise;
    what slowed it was not found.)"""
    fn()  # warm-up (allocation, kernels chosen)
    t = time.thread_time()
    fn()
    once = max(time.thread_time() - t, 1e-6)
    calls = max(1, int(0.005 / once))
    rates = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end or len(rates) < 5:
        t = time.thread_time()
        for _ in range(calls):
            fn()
        rates.append(units_per_call * calls / max(time.thread_time() - t, 1e-9))
    return max(rates)
