"""The doctor's report: every check for a profile on this machine (`diagnose`), printed by
`graftbench doctor` (`command`) or refused in one line before `graftbench run` (`preflight`).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .. import lock
from ..engine.errors import GraftbenchError
from .check import Check, shown_path
from .disk import downloads, hub_cache_check, store_check
from .hub_token import token_check
from .machine import Machine, cuda_unusable, gpu_need, machine_checks, probe_machine, released_peaks

if TYPE_CHECKING:
    from ..profile_schema import Backbone, Profile


@dataclasses.dataclass
class Report:
    profile: str
    checks: list[Check]
    machine: Machine | None
    unusable: Check | None  # the one line when CUDA cannot be used at all

    @property
    def failed(self) -> list[Check]:
        return [c for c in self.checks if c.failed]

    def as_dict(self) -> dict:
        return {
            "profile": self.profile,
            "ok": not self.failed,
            "cuda_usable": bool(self.machine and self.machine.cuda_usable),
            "checks": [dataclasses.asdict(c) for c in self.checks],
            "machine": dataclasses.asdict(self.machine) if self.machine else None,
        }


def profile_backbones(ws) -> dict[str, Backbone]:
    """{backbone: its settings} of the backbones the profile's matrix cells run."""
    names = {n.axes["backbone"] for nodes in ws.nodes.values() for n in nodes if n.axes and "backbone" in n.axes}
    return {n: cfg for n, cfg in ws.profile.typed.backbones.items() if n in names}


def precision_on_cuda(profile: Profile) -> str:
    setting = profile.train.precision
    return setting if isinstance(setting, str) else setting.cuda


def diagnose(ws, hub_cache: Path | None = None, machine: bool = True) -> Report:
    """Every check for profile `ws.profile` on this machine; `machine=False` leaves the GPU out
    (a submitting host that runs no job)."""
    from huggingface_hub import constants

    hub_cache = Path(hub_cache or constants.HF_HUB_CACHE)
    checks, found, unusable = [], None, None
    if machine:
        found = probe_machine()
        unusable = cuda_unusable(found)
        need = gpu_need(released_peaks(ws.root), profile_backbones(ws))
        checks += machine_checks(found, precision_on_cuda(ws.profile.typed), need)
    doc = lock.load(ws.root, ws.profile.name)
    dl = downloads(ws.profile.typed, doc, hub_cache)
    checks += [hub_cache_check(ws, dl, hub_cache), store_check(ws, dl, hub_cache, doc), token_check(ws, dl)]
    return Report(ws.profile.name, checks, found, unusable)


def command(ws, as_json: bool = False, out=None) -> int:
    """`graftbench doctor`: the report on stdout; any failure ends in one line (exit 1). Without
    usable CUDA that one line is all (with --json the report is printed first)."""
    out = out or sys.stdout
    report = diagnose(ws)
    if as_json:
        print(json.dumps(report.as_dict(), indent=1, default=str), file=out)
    if report.unusable:
        raise GraftbenchError(f"doctor: no usable CUDA: {report.unusable.detail} (fix: {report.unusable.fix})")
    if not as_json:
        for check in report.checks:
            print(check.line(), file=out)
    if report.failed:
        names = ", ".join(c.name for c in report.failed)
        raise GraftbenchError(
            f"doctor --profile {ws.profile.name}: {len(report.failed)} check(s) failed ({names}); each FAIL line says how to fix it"
        )
    return 0


def preflight(ws, options) -> None:
    """Before `graftbench run` does anything, for a profile with `executor.require_cuda: true`:
    the doctor's checks, refused in one line when one fails. A dry run checks nothing here; a
    SLURM submission checks disk and token on this host and leaves the GPU to the job's node."""
    if not (ws.profile.data.get("executor") or {}).get("require_cuda"):
        return
    if options.dry_run:
        return
    on_cluster = options.executor == "slurm"
    report = diagnose(ws, machine=not on_cluster)
    where = f"{shown_path(ws.profile_path)}: executor.require_cuda"
    if report.unusable:
        raise GraftbenchError(
            f"{where}: profile {ws.profile.name} needs a CUDA GPU: {report.unusable.detail} "
            f"(fix: {report.unusable.fix}; `--set executor.require_cuda=false` runs it on CPU anyway)"
        )
    if report.failed:
        raise GraftbenchError(
            f"{where}: this machine is not ready for profile {ws.profile.name}: "
            + "; ".join(c.sentence() for c in report.failed)
        )
    if not ws.quiet:
        for check in report.checks:
            print(f"doctor: {check.line()}", file=sys.stderr)
        if on_cluster:
            partition = ((ws.profile.data.get("executor") or {}).get("slurm") or {}).get("partition")
            print(
                "doctor: the GPU is checked where the jobs run: "
                f"srun{f' -p {partition}' if partition else ''} --gpus=1 .venv/bin/graftbench doctor --profile {ws.profile.name}",
                file=sys.stderr,
            )
