"""A profile's whole DAG from an empty store: `graftbench run --profile P` to report.pdf.

Every stage (on smoke: fetch, split, frames, 8 feature caches, the 4 tiny bases -- shipped, so
checked and copied, not trained -- 70 train and 70 evaluate cells, controls, latency, stats,
resources, the PDF; on the tour, 17 cells) runs in a fresh temporary store with the profile's
local workers (2 on smoke and tour: one per core, one thread each). Prints the node time per stage
(from the store's manifests), the smoke signal (controls.json: on each backbone the spatial suite's
zero-image and shuffled-image cells clearly worse than SigLIP P1, and the object suite's shuffle
gap much smaller than the spatial one; thresholds below; a profile is held to the controls it
runs), how good the progress line's time left was (below), and ends with
`RESULT smoke_matrix_s=... cells=... signal=ok|lost ... eta_err=...` (targets: 300 s for the tour,
1,500 s for smoke, on 2 cores).

The time left: every progress line the run prints after the first `ETA_FROM` of its estimated work
(the line's "N% of the work") is compared with the time the run then really had left, measured
here. `eta_err` is the largest relative error over those lines while at least `ETA_FLOOR` of the
run's wall time was left (a 5 s tail cannot be 15% right); `eta_err_all` includes the tail,
`eta_first` is the first line's error.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

# the smoke signal's criterion and thresholds live in the library (the report page shows it too)
from graftbench.stats.smoke_signal import MIN_SHUFFLE_GAP, MIN_ZERO_GAP, OBJECT_SHUFFLE_SHARE, signal  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = {"tour": 300.0, "smoke": 1500.0}  # issue 24: the tour in 5 minutes, smoke in 25
ETA_FROM, ETA_FLOOR = 0.10, 0.10
LINE = re.compile(r"^\[(\d+)/(\d+) nodes\] (\d+)% of the work, \S+ elapsed, ~(?:(\d+)h)?(?:(\d+)m)?(?:(\d+)s)? left")


def planned(profile: str) -> tuple[str, set[tuple[str, str, str]]]:
    """The profile's name (a profile may be given as a file) and the (backbone, suite, protocol) of
    every evaluate cell of it."""
    from graftbench.engine.workspace import Workspace

    ws = Workspace(ROOT, profile, store_root=Path(tempfile.mkdtemp(prefix="graftbench-plan-")))
    return ws.profile.name, {(n.cell.backbone, n.cell.suite, n.cell.protocol) for n in ws.nodes["evaluate"]}


def eta_errors(lines: list[tuple[float, str]], end: float) -> dict:
    """How far each progress line's time left was from the truth (see the module docstring)."""
    seen = []
    for t, text in lines:
        m = LINE.match(text)
        if m:
            h, mi, sec = (int(x or 0) for x in m.group(4, 5, 6))
            seen.append((t, int(m.group(3)) / 100, h * 3600 + mi * 60 + sec))
    if not seen:
        return {"eta_err": None, "eta_err_all": None, "eta_first": None, "eta_lines": 0}

    def err(t, left):
        truth = end - t
        return abs(left - truth) / truth if truth > 0 else 0.0

    after = [(t, left) for t, share, left in seen if share >= ETA_FROM]
    body = [(t, left) for t, left in after if end - t >= ETA_FLOOR * end]
    return {
        "eta_err": max((err(t, left) for t, left in body), default=None),
        "eta_err_all": max((err(t, left) for t, left in after), default=None),
        "eta_first": err(seen[0][0], seen[0][2]),
        "eta_lines": len(after),
        "trace": [(round(t, 1), share, left, round(end - t, 1)) for t, share, left in seen],
    }


def run_with_progress(cmd: list[str], env: dict) -> tuple[float, int, list[tuple[float, str]], str]:
    """Run `cmd`, timestamping every stderr line as it arrives: (wall, returncode, lines, tail)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True, bufsize=1)
    lines: list[tuple[float, str]] = []

    def read():
        for text in proc.stderr:
            lines.append((time.perf_counter() - t0, text.rstrip("\n")))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    proc.wait()
    reader.join()
    wall = time.perf_counter() - t0
    return wall, proc.returncode, lines, "\n".join(text for _, text in lines[-40:])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="smoke")
    ap.add_argument("--workers", type=int, help="local workers (default: the profile's)")
    ap.add_argument("--store", help="store to fill (default: a fresh temporary folder)")
    ap.add_argument(
        "--report-only", action="store_true", help="do not run: summarise --store (its last run record's wall time)"
    )
    a = ap.parse_args()
    store = Path(a.store or tempfile.mkdtemp(prefix="graftbench-bench-"))
    results = store / "results"
    env = dict(os.environ, GRAFTBENCH_RESULTS=str(results))
    # not --quiet: the progress lines are read (in a pipe, one line per finished node)
    cmd = [sys.executable, "-m", "graftbench.cli", "run", "--profile", a.profile, "--store", str(store)]
    if a.workers:
        cmd += ["--workers", str(a.workers)]
    eta: dict = {"eta_err": None, "eta_err_all": None, "eta_first": None, "eta_lines": 0}
    if a.report_only:
        record = sorted((store / "runs" / planned(a.profile)[0]).glob("*.json"))[-1]
        wall = json.loads(record.read_text())["wall_s"]
    else:
        wall, code, lines, tail = run_with_progress(cmd, env)
        if code != 0:
            sys.exit(f"graftbench run failed:\n{tail[-3000:]}")
        eta = eta_errors(lines, wall)
        (store / "progress-lines.json").write_text(json.dumps(eta.pop("trace", []), indent=0))
    per_stage: dict[str, list[float]] = defaultdict(list)
    cpu: dict[str, float] = defaultdict(float)
    for manifest in (store / "objects").glob("*/manifest.json"):
        m = json.loads(manifest.read_text())
        per_stage[m["stage"]].append(m["execution"]["wall_s"])
        cpu[m["stage"]] += m["execution"].get("cpu_s") or 0.0
    for stage, times in sorted(per_stage.items(), key=lambda kv: -sum(kv[1])):
        print(
            f"{stage:<10} {len(times):>3} node(s)  {sum(times):8.1f} s summed  (max {max(times):.1f} s)  "
            f"cpu {cpu[stage]:8.1f} s"
        )
    summed = sum(sum(t) for t in per_stage.values())
    cpu_s = sum(cpu.values())
    print(f"node time summed {summed:.1f} s over {a.workers or 'the profile'} worker(s): wall {wall:.1f} s")
    # CPU seconds of the node processes (child processes, such as the synthetic generators and
    # latexmk, not counted): their sum over the cores bounds the wall time from below, whatever
    # else the machine was running meanwhile
    cores = os.cpu_count() or 1
    print(f"node CPU time {cpu_s:.1f} s: at least {cpu_s / cores:.1f} s of wall time on {cores} cores")
    name, ran = planned(a.profile)
    ok, lines = signal(json.loads((results / name / "controls.json").read_text()), ran)
    print("smoke signal (gap = control / SigLIP P1 - 1, val_mse, seed 42):")
    for line in lines:
        print("  " + line)
    if eta["eta_lines"]:
        print(
            f"time left, after {ETA_FROM:.0%} of the estimated work ({eta['eta_lines']} lines): largest error "
            f"{eta['eta_err']:.1%} while >= {ETA_FLOOR:.0%} of the run was left, {eta['eta_err_all']:.1%} with the "
            f"tail; first line {eta['eta_first']:.1%} off (every line: {store / 'progress-lines.json'})"
        )
    report = results / name / "report.pdf"
    cells = len(per_stage.get("evaluate", []))

    def pct(x):
        return "n/a" if x is None else f"{x:.3f}"

    print(
        f"RESULT smoke_matrix_s={wall:.1f} cells={cells} node_s={summed:.1f} node_cpu_s={cpu_s:.1f} "
        f"cpu_bound_s={cpu_s / cores:.1f} signal={'ok' if ok else 'lost'} "
        f"report={'yes' if report.is_file() else 'no'} workers={a.workers or 'profile'} cpus={os.cpu_count()} "
        f"target_s={TARGET_S.get(name, 0):.0f} eta_err={pct(eta['eta_err'])} "
        f"eta_err_all={pct(eta['eta_err_all'])} eta_first={pct(eta['eta_first'])}"
    )


if __name__ == "__main__":
    main()
