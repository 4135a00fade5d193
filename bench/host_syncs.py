"""Host syncs per optimizer step of the training loop, and the share of a step spent preparing data on
the host, before and after a change of `recipe.train.fit`, side by side, on the CPU.

    python bench/host_syncs.py [--before REV] [--tiny | --real] [--steps 3] [--backbones smolvla,pi05]

"before": `src/graftbench/recipe/train.py` at REV, imported from git as
`graftbench.recipe._train_before` (default REV: HEAD while the working tree's train.py differs from
it, else the commit before the file's newest change: `git log -n 2 -- <train.py>`'s second). "after":
the working tree's `graftbench.recipe.train`. Both run the same policy, frames and cached grids, with
the profile's micro-batch x accumulation (profiles/paper.yaml: SmolVLA 8 x 1, pi0.5 2 x 4).

Host syncs are counted without a GPU (`HostSyncs`, a TorchDispatchMode), on the tensors a CUDA run
would hold on the device: every aten op that then makes the host wait for it (`_local_scalar_dense` --
.item(), float(t), bool(t), int(t) -- nonzero, masked_select, the unique family, equal, allclose,
bincount, repeat_interleave without an output size, indexing with a boolean mask, a copy to the CPU),
the Python calls that read such a tensor without a dispatched copy on the CPU (.tolist(), .cpu(),
.numpy()), and the blocking host->device copies CUDA syncs the stream for (memcpy_and_sync:
`.to(device)` of a host tensor, `torch.tensor(data, device=...)`, `Tensor.new_tensor`). Which tensors
are host tensors is tracked (torch.from_numpy, torch.tensor and the factories without a device, the
preprocessor up to its DeviceProcessorStep, and every op on host tensors only): a read of one is no
sync (AdamW's step counters, lerobot's Beta sampling on the CPU, the tokenizer's prompt); the
DeviceProcessorStep's own copies are non_blocking on CUDA, from pageable memory (staged, no stream
sync), and are listed apart as `no sync`. fit's own `_synchronize` (torch.cuda.synchronize on CUDA, a no-op here) is
counted by wrapping it. Not seen: `.to("cpu")` back to the host (on the CPU it cannot be told from
`.to(device)`), and syncs inside C++ kernels that dispatch nothing.
Each sync is attributed to a region: `forward` (inside policy.forward), `backward` (inside
Tensor.backward), `optimizer` (inside Optimizer.step), `prep` (collate, the lerobot preprocessor, the
grid lookup; their tensors are host tensors until the preprocessor's device step, so a count there
needs reading its sites) and `recipe` (everything else fit does). Per step means over the steps after
the first (the first is warm-up); `per run` is what a whole run counted beyond that rate (the first
step's synchronize, the loss reads -- every LOSS_READ_EVERY steps, and at the end -- the last
synchronize).

Preparation share: seconds in collate + preprocessor + grid lookup per micro-batch x accumulation,
over the mean wall time of a step (the steps after the first), time.perf_counter around each. On a CPU
nothing is asynchronous, so the share is the host work a GPU run would have to hide (the "after" loop
prepares the next micro-batch while the device runs the current backward), not an overlap measured
here; and the denominator is a CPU step, far longer than a GPU one. The counts come from one pass with
the counter on, the times from a second pass without it (`--one-pass`: both from the counted pass).

Models: random weights. SmolVLA at real widths with 2 layers (the `real500m` local variant with
num_vlm_layers=2); pi0.5 as its tiny variant by default, since at real widths with 2 layers (`--real`:
a PI05Config at the released variants gemma_2b / gemma_300m, the Gemma depth cut to 2 by
backbones.pi05._released, a small local tokenizer standing in for the hub's PaliGemma one -- token ids
only, the prompt is padded to the config's 200 tokens either way) it builds in ~2.5 min and runs ~33 s
a micro-batch on one core, ~15 min for both loops, ~10 GB resident. `--tiny`: both tiny. The syncs
are the same code paths at any width; the times are not. Protocol P1 with a SigLIP-B/16 head on cached
grids (a GridCache over a temporary grid.npy of random grids); frames: a synthetic in-memory cache at
224 px.

Ends with one `RESULT` line; `host_syncs_{before,after}_<backbone>`: the recipe's own syncs per step
(region `recipe`); `run_syncs_after_<backbone>`: the "after" loop's per-run ones, for the run's
`steps`; `lerobot_syncs_<backbone>`: forward + backward syncs per step at lerobot's (and
transformers') own sites; `graft_syncs_<backbone>`: those at graftbench's (the grafted vision);
`prep_share_*`, `prep_ms_*`: as above.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import types
from collections import Counter
from pathlib import Path

import numpy as np
import torch
from torch.utils._python_dispatch import TorchDispatchMode

ROOT = Path(__file__).resolve().parents[1]
TRAIN = "src/graftbench/recipe/train.py"
BEFORE_MODULE = "graftbench.recipe._train_before"
CAMERAS = ("observation.images.image", "observation.images.wrist_image")
FRAMES = 80  # one episode; windows start at 0..31, chunk 50 (padded past the end, as the split's full_chunk)
SIZE = 224  # frames.size
CHUNK = 50
# profiles/paper.yaml: backbones.<name>.batch and pool_grid
PAPER = {"smolvla": {"micro": 8, "accumulation": 1, "grid": 8}, "pi05": {"micro": 2, "accumulation": 4, "grid": 16}}
TINY_GRID = 8  # the tiny towers' own token count (profiles/smoke.yaml pool_grid)
_STAT = {"mean": [0.0] * 8, "std": [1.0] * 8, "min": [-1.0] * 8, "max": [1.0] * 8, "q01": [-1.0] * 8, "q99": [1.0] * 8}
NORM_STATS = {"observation.state": _STAT, "action": {k: v[:7] for k, v in _STAT.items()}}
REGIONS = ("recipe", "prep", "forward", "backward", "optimizer")
# the default: real widths where that takes minutes here (SmolVLA, ~2 min for both loops, two passes);
# pi0.5 at real widths (2 layers) builds in ~2.5 min and takes ~33 s a micro-batch on one core (21 s
# forward, 12 s backward; 4 a step), ~10 GB resident: `--real`
DEFAULT_REAL = ("smolvla",)


# ---- the two loops ------------------------------------------------------------------------------


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout


def default_before() -> str:
    """HEAD while the working tree's train.py differs from HEAD's; else the commit before the file's
    newest change (the second of `git log -n 2 -- train.py`), so the bench outlives the commit."""
    if _git("show", f"HEAD:{TRAIN}") != (ROOT / TRAIN).read_text():
        return _git("rev-parse", "HEAD").strip()
    revs = _git("log", "-n", "2", "--format=%H", "--", TRAIN).split()
    if len(revs) < 2:
        raise SystemExit(f"host_syncs: {TRAIN} has no earlier version in git to compare with")
    return revs[1]


def load_before(rev: str):
    """train.py at `rev`, imported as `graftbench.recipe._train_before` (its relative imports resolve
    in the package: `from .cell import collate` is the working tree's cell)."""
    module = load_source(_git("show", f"{rev}:{TRAIN}"), BEFORE_MODULE)
    module.REVISION = rev
    return module


def load_source(source: str, name: str):
    """A version of train.py's `source` as the module `name` of graftbench.recipe."""
    import graftbench.recipe  # noqa: F401  (the parent package of the module built here)

    folder = Path(tempfile.mkdtemp(prefix="train-version-"))
    atexit.register(shutil.rmtree, folder, True)  # kept while the process runs: tracebacks read it
    path = folder / f"{name.rpartition('.')[2]}.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    module.__package__ = "graftbench.recipe"
    sys.modules[name] = module  # dataclasses look their module up while the class is made
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return module


def load_after():
    import graftbench.recipe.train as module

    module.REVISION = "working tree"
    return module


# ---- the counter --------------------------------------------------------------------------------

aten = torch.ops.aten
# each of these makes the host wait for the device on CUDA when its input is on the device (its
# result's size or value is read on the host)
ALWAYS = {
    aten._local_scalar_dense: "item",  # .item(), float(t), int(t), bool(t), is_nonzero; allclose on CUDA
    aten.nonzero: "nonzero",  # also torch.where(cond), argwhere
    aten.masked_select: "masked_select",
    aten._unique2: "unique",
    aten._unique: "unique",
    aten.unique_dim: "unique",
    aten.unique_consecutive: "unique",
    aten.unique_dim_consecutive: "unique",
    aten.equal: "equal",
    aten.is_nonzero: "item",
    aten.allclose: "allclose",
    aten.bincount: "bincount",
}
# torch factories: a tensor on the host unless given a device (on CUDA, the run's device)
FACTORIES = ("zeros", "ones", "empty", "full", "arange", "rand", "randn", "randint", "randperm", "linspace", "eye")
_MASK_DTYPES = (torch.bool, torch.uint8)
_TORCH_DIR = os.path.dirname(torch.__file__)
_HERE = os.path.abspath(__file__)
HOST = "_host_syncs_host"  # the attribute marking a tensor that a CUDA run would hold on the host


def _is_host(t) -> bool:
    return getattr(t, HOST, False)


def _set_host(t, host: bool) -> None:
    if host or getattr(t, HOST, False):
        setattr(t, HOST, host)


def _is_mask(t) -> bool:
    return isinstance(t, torch.Tensor) and t.dtype in _MASK_DTYPES


def _alias(t: torch.Tensor, host: bool) -> torch.Tensor:
    """What `.to(device)` / `.cpu()` returns on CUDA, a tensor apart from its source, where the CPU
    returns the source itself: a view of it, marked host or device."""
    out = t.view_as(t)
    setattr(out, HOST, host)
    return out


def _tensors(tree) -> list:
    from torch.utils._pytree import tree_leaves

    return [x for x in tree_leaves(tree) if isinstance(x, torch.Tensor)]


class HostSyncs(TorchDispatchMode):
    """Counts what would be a device->host sync on CUDA, by region and call site (see the module
    docstring). Which tensors a CUDA run would hold on the host is tracked: torch.from_numpy, and
    torch.tensor / the factories without a device, make host tensors; an op on host tensors only
    makes host tensors; the preprocessor's DeviceProcessorStep (which on the CPU moves nothing), a
    `.to(device)` and a `torch.tensor(..., device=...)` make device ones. A read of a host tensor
    (AdamW's step counters, lerobot's Beta sampling on the CPU, the tokenizer's prompt) is no sync;
    a blocking copy of one to the device is. `measuring` installs the wrappers that set the regions,
    time the host preparation and mark the optimizer steps."""

    def __init__(self, count: bool = True):
        super().__init__()
        self.count = count
        self.region = "recipe"
        self.host_phase = False  # in the preprocessor before its device step: every device is the host
        self.suspended = 0  # inside a counted Python-level read: its own ops are not counted again
        self.detail: Counter = Counter()  # (region, what, site) -> syncs
        self.info: Counter = Counter()  # (region, what, site) -> host<->device traffic that is no sync
        self.optimizers: list = []
        self.prep_s = 0.0
        self.prep_micro = 0  # preprocessor calls: micro-batches prepared
        self.prep_calls: dict[str, list[float]] = {}  # collate / preprocessor / grids -> each call's seconds
        self.marks: list[dict] = []  # one at the start of every step and one at the end of the last

    # -- the dispatch: count, and carry the host marks through every op
    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        inputs = _tensors((args, kwargs))
        # in the host phase every device is the host (pi0.5's normaliser runs before the device step)
        host = self.host_phase or (bool(inputs) and all(_is_host(t) for t in inputs))
        if not self.suspended and inputs and not host:
            what = self._sync(func, args, kwargs)
            if what:
                self.record(what)
        out = func(*args, **kwargs)
        if inputs:
            for t in _tensors(out):
                _set_host(t, host)
        return out

    def _sync(self, func, args, kwargs) -> str | None:
        packet = func.overloadpacket
        if packet is aten._local_scalar_dense and self.region == "optimizer" and self._host_step(args[0]):
            self.info[(self.region, "item of AdamW's step counter (on the CPU on CUDA too)", _site())] += 1
            return None
        if packet in ALWAYS:
            return ALWAYS[packet]
        if packet is aten.repeat_interleave and isinstance(args[0], torch.Tensor):
            return "repeat_interleave" if kwargs.get("output_size") is None else None
        if packet is aten.index and any(_is_mask(i) for i in (args[1] or ())):
            return "index[bool mask]"
        if packet in (aten.index_put_, aten.index_put, aten._index_put_impl_):
            values = args[2]  # a single value is a masked_fill: no sync
            if any(_is_mask(i) for i in (args[1] or ())) and isinstance(values, torch.Tensor) and values.numel() != 1:
                return "index_put[bool mask]"
        if packet is aten._to_copy:
            dst = kwargs.get("device")
            if dst is not None and torch.device(dst).type == "cpu" and args[0].device.type != "cpu":
                return "to(cpu)"
        if packet is aten.copy_ and args[0].device.type == "cpu" and args[1].device.type != "cpu":
            return "copy_(to cpu)"
        return None

    def _host_step(self, t: torch.Tensor) -> bool:
        return any(t is s.get("step") for opt in self.optimizers for s in opt.state.values())

    def record(self, what: str) -> None:
        if self.count:
            self.detail[(self.region, what, _site())] += 1

    def note(self, what: str) -> None:
        if self.count:
            self.info[(self.region, what, _site())] += 1

    def mark(self) -> None:
        self.marks.append(
            {
                "t": time.perf_counter(),
                "detail": Counter(self.detail),
                "prep_s": self.prep_s,
                "prep_micro": self.prep_micro,
            }
        )

    # -- the wrappers
    @contextlib.contextmanager
    def in_region(self, region: str):
        outer, self.region = self.region, region
        try:
            yield
        finally:
            self.region = outer

    def _regioned(self, fn, region: str):
        def wrapper(*args, **kwargs):
            with self.in_region(region):
                return fn(*args, **kwargs)

        return wrapper

    def _timed_prep(self, fn, kind: str, micro: bool = False):
        calls = self.prep_calls.setdefault(kind, [])

        def wrapper(*args, **kwargs):
            t = time.perf_counter()
            phase, self.host_phase = (
                self.host_phase,
                True,
            )  # collate, the grid lookup, the preprocessor up to its device step
            try:
                with self.in_region("prep"):
                    return fn(*args, **kwargs)
            finally:
                self.host_phase = phase
                calls.append(time.perf_counter() - t)
                self.prep_s += calls[-1]
                self.prep_micro += micro

        return wrapper

    def _device_step(self, call):
        """DeviceProcessorStep.__call__: on CUDA its tensors leave for the device (non_blocking, from
        pageable memory: staged, no stream sync); on the CPU it moves nothing, so mark them here."""
        counter = self

        def wrapper(step, transition):
            out = call(step, transition)
            for t in _tensors(out):
                if _is_host(t):
                    counter.note("to(device, non_blocking) in DeviceProcessorStep")
                    setattr(t, HOST, False)
            counter.host_phase = False
            return out

        return wrapper

    def _read(self, fn, what: str, to_host: bool = False):
        """A Tensor method reading the tensor to the host (.tolist, .cpu, .numpy): no dispatched copy
        on the CPU, a device->host copy (a sync) on CUDA."""
        counter = self

        def wrapper(self, *args, **kwargs):
            device = not _is_host(self)
            if device and not counter.suspended:
                counter.record(what)
            counter.suspended += 1
            try:
                out = fn(self, *args, **kwargs)
            finally:
                counter.suspended -= 1
            return _alias(out, True) if to_host and device and out is self else out

        return wrapper

    def _to(self, fn):
        """Tensor.to: a blocking copy of a host tensor to the device is a stream sync on CUDA
        (memcpy_and_sync); a non_blocking one from pageable memory is staged (counted apart); a
        dtype-only conversion stays where it is. `.to(x)` goes where x is; any other device named is
        taken as the run's (the CPU here: a copy back to the host by `.to("cpu")` is not seen)."""
        counter = self

        def wrapper(self, *args, **kwargs):
            target = kwargs.get("device", kwargs.get("other"))
            if target is None:
                target = next(
                    (a for a in args if isinstance(a, str | torch.device | torch.Tensor) or type(a) is int), None
                )
            if target is None or counter.host_phase:
                return fn(self, *args, **kwargs)
            to_host = _is_host(target) if isinstance(target, torch.Tensor) else False
            bools = [a for a in args if isinstance(a, bool)]
            non_blocking = kwargs.get("non_blocking", bools[0] if bools else False)
            if _is_host(self) and not to_host and not counter.suspended:
                if non_blocking:
                    counter.note("to(device, non_blocking) of a host tensor")
                else:
                    counter.record("to(device) of a host tensor, blocking")
            elif to_host and not _is_host(self) and not counter.suspended:
                counter.record("to(a host tensor's device)")
            out = fn(self, *args, **kwargs)
            if out is self and _is_host(self) != to_host:
                out = _alias(out, to_host)
            return out

        return wrapper

    def _factory(self, fn, name: str):
        """torch.tensor / as_tensor / from_numpy / the factories: where a CUDA run would hold the result."""
        counter = self

        def wrapper(*args, **kwargs):
            out = fn(*args, **kwargs)
            device = kwargs.get("device") is not None and not counter.host_phase and name != "from_numpy"
            if name in ("tensor", "as_tensor"):
                data = args[0] if args else kwargs.get("data")
                from_host = _is_host(data) if isinstance(data, torch.Tensor) else True
                if device and from_host and not counter.suspended:
                    counter.record(f"torch.{name}(data, device=...): a blocking copy")
                host = from_host and not device
            else:
                host = not device
            if isinstance(out, torch.Tensor):
                _set_host(out, host)
            return out

        return wrapper

    def _synchronize(self, fn):
        def wrapper(device):
            self.record("torch.cuda.synchronize")
            return fn(device)

        return wrapper

    def _new_tensor(self, fn):
        counter = self

        def wrapper(self, *args, **kwargs):
            out = fn(self, *args, **kwargs)
            device = not _is_host(self) and kwargs.get("device") is None and not counter.host_phase
            if device and not counter.suspended:
                counter.record("Tensor.new_tensor(data): a blocking copy")
            _set_host(out, not device)
            return out

        return wrapper

    @contextlib.contextmanager
    def counting(self):
        """The counter on: the dispatch mode, the wrappers of the Tensor methods and torch factories
        that track host tensors and count reads, DeviceProcessorStep's, and the regions of
        Tensor.backward and Optimizer.step (a step's start: `mark()`)."""
        from lerobot.processor import DeviceProcessorStep
        from torch.optim.optimizer import register_optimizer_step_post_hook, register_optimizer_step_pre_hook

        def pre_step(opt, args, kwargs):
            if opt not in self.optimizers:
                self.optimizers.append(opt)
            self._outer_region, self.region = self.region, "optimizer"

        def post_step(opt, args, kwargs):
            self.region = self._outer_region

        with _patches() as patch:
            patch(torch.Tensor, "backward", self._regioned(torch.Tensor.backward, "backward"))
            for name, what in (("tolist", "tolist"), ("cpu", "cpu()"), ("numpy", "numpy()")):
                patch(torch.Tensor, name, self._read(getattr(torch.Tensor, name), what, to_host=name == "cpu"))
            patch(torch.Tensor, "to", self._to(torch.Tensor.to))
            patch(torch.Tensor, "new_tensor", self._new_tensor(torch.Tensor.new_tensor))
            for name in ("tensor", "as_tensor", "from_numpy", *FACTORIES):
                patch(torch, name, self._factory(getattr(torch, name), name))
            patch(DeviceProcessorStep, "__call__", self._device_step(DeviceProcessorStep.__call__))
            handles = [register_optimizer_step_pre_hook(pre_step), register_optimizer_step_post_hook(post_step)]
            try:
                with self:
                    yield self
            finally:
                for h in handles:
                    h.remove()

    @contextlib.contextmanager
    def measuring(self, train_mod, policy, preprocessor, grids):
        """-> (preprocessor, grids, progress) to give `train_mod.fit`: the host preparation timed, the
        steps marked, and (when `self.count`) the counter on, policy.forward its region."""

        def progress(iterable, desc):
            for step in iterable:
                self.mark()
                yield step
            self.mark()

        with _patches() as patch, self.counting() if self.count else contextlib.nullcontext():
            patch(train_mod, "collate", self._timed_prep(train_mod.collate, "collate"))
            if self.count:
                patch(policy, "forward", self._regioned(policy.forward, "forward"))
                if hasattr(train_mod, "_synchronize"):  # a no-op on the CPU: count its calls
                    patch(train_mod, "_synchronize", self._synchronize(train_mod._synchronize))
            source = (
                None if grids is None else types.SimpleNamespace(per_camera=self._timed_prep(grids.per_camera, "grids"))
            )
            yield self._timed_prep(preprocessor, "preprocessor", micro=True), source, progress

    # -- the numbers
    def summary(self, accumulation: int) -> dict:
        """Per step (the steps after the first), per run (before the first step and after the last),
        and the preparation share."""
        marks = self.marks
        steps = len(marks) - 1
        first, last = (marks[1], marks[-1]) if steps >= 2 else (marks[0], marks[-1])
        n = steps - 1 if steps >= 2 else steps
        steady = last["detail"] - first["detail"]
        # once per run: what the whole run counted beyond the steady rate (set-up, the first step's
        # extra, the end)
        rate = {key: k / n for key, k in steady.items()}
        per_run = {key: k - rate.get(key, 0) * steps for key, k in self.detail.items()}
        per_run = {key: round(v, 6) for key, v in per_run.items() if abs(v) > 1e-9}
        regions = Counter()
        for (region, _, _), k in steady.items():
            regions[region] += k
        # each micro-batch's collate + grid lookup + preprocessor; the first (warm-up: lazy set-up in
        # the tokenizer and the normaliser) left out when there are others
        per_micro = [sum(c) for c in zip(*[v for v in self.prep_calls.values() if v], strict=False)]
        per_micro = per_micro[1:] if len(per_micro) > 1 else per_micro
        prep_per_micro = sum(per_micro) / max(len(per_micro), 1)
        step_s = (last["t"] - first["t"]) / n
        return {
            "steps_measured": n,
            "per_step": {r: regions[r] / n for r in REGIONS},
            "detail_per_step": {f"{r} | {w} | {s}": k / n for (r, w, s), k in sorted(steady.items())},
            "per_run": {f"{r} | {w} | {s}": k for (r, w, s), k in sorted(per_run.items())},
            "steps": steps,
            "info_per_step": {f"{r} | {w} | {s}": k / steps for (r, w, s), k in sorted(self.info.items())},
            "prep_ms_per_step": 1000 * prep_per_micro * accumulation,
            "step_ms": 1000 * step_s,
            "prep_share": prep_per_micro * accumulation / step_s if step_s else float("nan"),
        }


_MISSING = object()


@contextlib.contextmanager
def _patches():
    """-> patch(owner, name, value): set attributes, each put back (or removed) on the way out."""
    patched = []

    def patch(owner, name, value):
        patched.append((owner, name, owner.__dict__.get(name, _MISSING)))
        setattr(owner, name, value)

    try:
        yield patch
    finally:
        for owner, name, old in reversed(patched):
            if old is _MISSING:
                delattr(owner, name)
            else:
                setattr(owner, name, old)


def _site() -> str:
    """The innermost caller outside torch and this file: `package/file.py:line`."""
    frame = sys._getframe(2)
    while frame is not None:
        name = os.path.abspath(frame.f_code.co_filename)
        if not name.startswith(_TORCH_DIR) and name != _HERE and "contextlib" not in name:
            return f"{_short(name)}:{frame.f_lineno}"
        frame = frame.f_back
    return "?"


def _short(path: str) -> str:
    for marker in ("/site-packages/", "/src/", "/tests/"):
        if marker in path:
            return path.split(marker, 1)[1] if marker != "/tests/" else "tests/" + path.split(marker, 1)[1]
    return os.path.basename(path)


def measure(train_mod, built, windows, grids, micro: int, accumulation: int, steps: int, count: bool = True) -> dict:
    """`steps` optimizer steps of `train_mod.fit` on `built` with the counter on (`count`) or off."""
    recipe = train_mod.Recipe(
        steps=steps, lr=1e-4, micro=micro, accumulation=accumulation, weight_decay=1e-4, seed=42, precision="fp32"
    )
    counter = HostSyncs(count=count)
    with counter.measuring(train_mod, built.policy, built.preprocessor, grids) as (pre, source, progress):
        fitted = train_mod.fit(
            built.policy,
            pre,
            windows,
            recipe,
            "cpu",
            vision=built.vision,
            grids=source,
            progress=progress,
            log=lambda *a: None,
        )
    out = counter.summary(accumulation)
    out["losses"] = [round(x, 4) for x in fitted.losses]
    return out


# ---- models and data ----------------------------------------------------------------------------


def features():
    from graftbench.backbones.features import Features

    return Features(CAMERAS, state_dim=8, action_dim=7, chunk=CHUNK, image_size=SIZE)


def _encoder_tag(encoder: str) -> str:
    import yaml

    return yaml.safe_load((ROOT / "freeze.yaml").read_text())["protocol_constants"]["encoder_weights"][encoder]


def graft(backbone: str, tiny: bool, encoder: str) -> dict:
    return {
        "protocol": "P1",
        "encoder": encoder,
        "grid": TINY_GRID if tiny else PAPER[backbone]["grid"],
        "pretrained": False,  # random weights: the grids are cached (random) anyway
        "pretrained_tag": _encoder_tag(encoder),
        "input_size": SIZE,
        "seed": 42,
    }


def build(backbone: str, tiny: bool, encoder: str = "siglip_base"):
    """The P1 cell's Built policy: the tiny variant, or real widths with 2 layers (module docstring)."""
    from graftbench.backbones import build as build_backbone

    spec = graft(backbone, tiny, encoder)
    if tiny:
        return build_backbone(backbone, "tiny", spec, features(), NORM_STATS)
    torch.manual_seed(0)
    built = (_smolvla_real if backbone == "smolvla" else _pi05_real)(spec)
    built.device, built.precision = "cpu", "fp32"
    return built


def _smolvla_real(spec: dict):
    """smolvla.build for the `real500m` variant, with num_vlm_layers=2 on its SmolVLAConfig."""
    import io

    from lerobot.policies.smolvla import SmolVLAConfig, make_smolvla_pre_post_processors

    from graftbench.backbones.base import Built, GraftSpec
    from graftbench.backbones.features import norm_stats_tensors
    from graftbench.backbones.loading import construct
    from graftbench.backbones.smolvla import UNIFIED_RESOLUTION, GraftedSmolVLAPolicy, vlm_dir

    graft_spec = GraftSpec.from_dict(spec)
    common = features().policy_config("cpu", resize_imgs_with_padding=(UNIFIED_RESOLUTION, UNIFIED_RESOLUTION))
    local = SmolVLAConfig(vlm_model_name=str(vlm_dir("real500m")), load_vlm_weights=False, num_vlm_layers=2, **common)
    with contextlib.redirect_stdout(io.StringIO()):
        policy, config, _ = construct(GraftedSmolVLAPolicy, "real500m", local, common, graft_spec)
    pre, post = make_smolvla_pre_post_processors(config, dataset_stats=norm_stats_tensors(NORM_STATS))
    return Built(policy, pre, post, graft_spec, "fp32", None)


def _pi05_real(spec: dict):
    """A PI05Config at the released variants (gemma_2b VLM, gemma_300m expert), the Gemma depth cut to
    2 (backbones.pi05._released), random weights; a small local tokenizer stands in for the hub's."""
    import functools

    import lerobot.policies.pi05.processor_pi05 as pp
    from lerobot.policies.pi05 import PI05Config, make_pi05_pre_post_processors
    from transformers import AutoTokenizer

    from graftbench.backbones import pi05
    from graftbench.backbones.base import Built, GraftSpec
    from graftbench.backbones.features import norm_stats_tensors
    from graftbench.backbones.loading import construct
    from graftbench.backbones.pi05.tiny_patches import tokenizer_dir

    graft_spec = GraftSpec.from_dict(spec)
    common = features().policy_config("cpu", image_resolution=(pi05.RESOLUTION, pi05.RESOLUTION))
    with pi05._released(2):
        stock = pp.TokenizerProcessorStep
        pp.TokenizerProcessorStep = functools.partial(stock, tokenizer=AutoTokenizer.from_pretrained(tokenizer_dir()))
        try:
            config = PI05Config(
                paligemma_variant="gemma_2b", action_expert_variant="gemma_300m", dtype="float32", **common
            )
            policy, config, _ = construct(pi05.GraftedPI05Policy, "local", config, common, graft_spec)
            pre, post = make_pi05_pre_post_processors(config, dataset_stats=norm_stats_tensors(NORM_STATS))
        finally:
            pp.TokenizerProcessorStep = stock
    return Built(policy, pre, post, graft_spec, "fp32", None)


def frame_data(windows: int = 32):
    """A one-episode synthetic frame cache at 224 px (the FrameCache's attributes), its train windows."""
    from graftbench.recipe.cell import CellData

    rng = np.random.default_rng(0)
    cache = types.SimpleNamespace(
        images={cam: rng.integers(0, 256, (FRAMES, SIZE, SIZE, 3), dtype=np.uint8) for cam in CAMERAS},
        state=rng.uniform(-1, 1, (FRAMES, 8)).astype(np.float32),
        action=rng.uniform(-1, 1, (FRAMES, 7)).astype(np.float32),
        episodes=[{"episode_index": 0, "to": FRAMES}],
        episode_index=np.zeros(FRAMES, dtype=np.int64),
        task_index=np.zeros(FRAMES, dtype=np.int64),
        tasks=["pick up the black bowl between the plate and the ramekin and place it on the plate"],
    )
    return CellData(cache, np.arange(windows), np.arange(windows, windows + 4), NORM_STATS, CHUNK)


def grid_cache(built, frames: int, folder: Path):
    """A GridCache over random grids of the encoder's shape for `frames` frames (the features stage's
    layout: grid.npy, frames.npy, grid.json)."""
    from graftbench.recipe.grid_cache import GridCache

    with torch.no_grad():
        shape = tuple(built.vision.grid_features(torch.zeros(1, 3, SIZE, SIZE)).shape[1:])
    grids = np.lib.format.open_memmap(
        folder / "grid.npy", mode="w+", dtype=np.float32, shape=(frames, len(CAMERAS), *shape)
    )
    grids[:] = np.random.default_rng(1).standard_normal(grids.shape, dtype=np.float32)
    grids.flush()
    del grids
    np.save(folder / "frames.npy", np.arange(frames, dtype=np.int64))
    (folder / "grid.json").write_text(
        json.dumps({"cameras": list(CAMERAS), "grid_shape": list(shape), "frames": frames})
    )
    return GridCache(folder)


# ---- the run ------------------------------------------------------------------------------------


def run_backbone(backbone: str, loops: dict, tiny: bool, steps: int, encoder: str, one_pass: bool, log=print) -> dict:
    """Both loops on one cell of `backbone`: the counted pass, then (unless `one_pass`) the timed one."""
    t0 = time.perf_counter()
    built = build(backbone, tiny, encoder)
    build_s = time.perf_counter() - t0
    data = frame_data()
    batch = PAPER[backbone]
    out = {"build_s": build_s, "tiny": tiny}
    with tempfile.TemporaryDirectory(prefix="host-syncs-grids-") as folder:
        grids = grid_cache(built, FRAMES, Path(folder))
        windows = data.windows("train")
        for label, mod in loops.items():
            t = time.perf_counter()
            counted = measure(mod, built, windows, grids, batch["micro"], batch["accumulation"], steps)
            counted["counted_step_ms"] = counted["step_ms"]
            if not one_pass:
                timed = measure(mod, built, windows, grids, batch["micro"], batch["accumulation"], steps, count=False)
                counted.update({k: timed[k] for k in ("prep_ms_per_step", "step_ms", "prep_share")})
            counted["run_s"] = time.perf_counter() - t
            out[label] = counted
            log(f"{backbone} {label}: {counted['run_s']:.1f} s")
    return out


def report(backbone: str, r: dict, loops: dict, log=print) -> None:
    batch = PAPER[backbone]
    size = "tiny variant" if r["tiny"] else "real widths, 2 layers"
    log(
        f"\n== {backbone} ({size}): micro {batch['micro']} x accumulation {batch['accumulation']}, built in {r['build_s']:.1f} s"
    )
    for label, mod in loops.items():
        m = r[label]
        log(
            f"-- {label} ({mod.REVISION}): per step over {m['steps_measured']} step(s) after the first; per run of {m['steps']}"
        )
        log("   syncs by region: " + ", ".join(f"{k}={v:g}" for k, v in m["per_step"].items()))
        for key, v in m["detail_per_step"].items():
            log(f"     {v:g}/step  {key}")
        for key, v in m["per_run"].items():
            log(f"     per run: {v:g}  {key}")
        for key, v in m["info_per_step"].items():
            log(f"     no sync: {v:g}/step (over all steps)  {key}")
        log(
            f"   host prep {m['prep_ms_per_step']:.1f} ms of a {m['step_ms']:.0f} ms step: share {m['prep_share']:.4f}"
            f" (counted pass: {m['counted_step_ms']:.0f} ms a step; losses {m['losses']}; {m['run_s']:.1f} s)"
        )


def lerobot_split(m: dict) -> tuple[float, float]:
    """forward + backward syncs per step: (at lerobot's / transformers' sites, at graftbench's)."""
    theirs = ours = 0.0
    for key, v in m["detail_per_step"].items():
        region, _, site = key.split(" | ")
        if region in ("forward", "backward"):
            if site.startswith("graftbench/"):
                ours += v
            else:
                theirs += v
    return theirs, ours


def result_line(results: dict, steps: int, before_rev: str) -> str:
    fields = {}
    for backbone, r in results.items():
        for label in ("before", "after"):
            fields[f"host_syncs_{label}_{backbone}"] = f"{r[label]['per_step']['recipe']:g}"
        fields[f"run_syncs_after_{backbone}"] = f"{sum(r['after']['per_run'].values()):g}"
        theirs, ours = lerobot_split(r["after"])
        fields[f"lerobot_syncs_{backbone}"] = f"{theirs:g}"
        fields[f"graft_syncs_{backbone}"] = f"{ours:g}"
        fields[f"prep_syncs_{backbone}"] = f"{r['after']['per_step']['prep']:g}"
        for label in ("before", "after"):
            fields[f"prep_share_{label}_{backbone}"] = f"{r[label]['prep_share']:.4f}"
        for label in ("before", "after"):
            fields[f"prep_ms_{label}_{backbone}"] = f"{r[label]['prep_ms_per_step']:.1f}"
    sizes = {b: ("tiny", "tiny") if r["tiny"] else ("real", "2") for b, r in results.items()}
    if len(set(sizes.values())) == 1:
        fields["widths"], fields["layers"] = next(iter(sizes.values()))
    else:
        fields["widths"] = ",".join(f"{b}:{w}" for b, (w, _) in sizes.items())
        fields["layers"] = ",".join(f"{b}:{n}" for b, (_, n) in sizes.items())
    fields["steps"] = str(steps)
    fields["before"] = before_rev[:12]
    fields["prep_share"] = "host_work_a_gpu_run_must_hide(not_overlap_measured_on_cpu)"
    return "RESULT " + " ".join(f"{k}={v}" for k, v in fields.items())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", help="the git revision of the 'before' train.py (default: see the docstring)")
    size = ap.add_mutually_exclusive_group()
    size.add_argument("--tiny", action="store_true", help="both backbones' tiny variants")
    size.add_argument("--real", action="store_true", help="both at real widths with 2 layers (pi0.5: ~15 min, ~10 GB)")
    ap.add_argument("--steps", type=int, default=3, help="optimizer steps per loop (the first is not measured)")
    ap.add_argument("--backbones", default="smolvla,pi05")
    ap.add_argument("--encoder", default="siglip_base", help="the P1 head's encoder (its grid shape)")
    ap.add_argument("--one-pass", action="store_true", help="times from the counted pass (no second, uncounted one)")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    rev = args.before or default_before()
    loops = {"before": load_before(rev), "after": load_after()}
    results = {}
    for backbone in args.backbones.split(","):
        tiny = args.tiny or (not args.real and backbone not in DEFAULT_REAL)
        results[backbone] = run_backbone(backbone, loops, tiny, args.steps, args.encoder, args.one_pass)
        report(backbone, results[backbone], loops)
    print(f"\ntotal {time.perf_counter() - t0:.0f} s, before = {rev}, after = the working tree", flush=True)
    print(result_line(results, args.steps, rev), flush=True)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "src"))
    sys.exit(main())
