"""The whole smoke DAG from an empty store: `graftbench run --profile smoke` to report.pdf.

Every stage (fetch, split, frames, 8 feature caches, 4 tiny bases, 70 train and 70 evaluate
cells, controls, latency, stats, resources, the PDF) runs in a fresh temporary store with the
profile's local workers (2 on the smoke profile: one per core, one thread each). Prints the node
time per stage (from the store's manifests), the smoke signal (controls.json: on each backbone
the spatial suite's zero-image and shuffled-image cells clearly worse than SigLIP P1, and the
object suite's shuffle gap much smaller than the spatial one; thresholds below), and ends with
`RESULT smoke_matrix_s=... cells=... signal=ok|lost ...` (target: smoke_matrix_s <= 480 on 2 cores).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 480.0


# "clearly worse" and "much smaller", as numbers: the smoke profile's settings gave zero-image gaps
# of +27-29% and shuffled-image gaps of +7-38% on spatial, object shuffle gaps of -0.2 to -1.5%
# (docs/smoke-signal.md); a run whose spatial zero gap fell to +7% passed a looser test unnoticed
MIN_ZERO_GAP, MIN_SHUFFLE_GAP, OBJECT_SHUFFLE_SHARE = 0.10, 0.05, 0.5


def signal(controls: dict) -> tuple[bool, list[str]]:
    """(criterion holds, one line per backbone) from controls.json's gaps: on spatial the zero-image
    gap at least MIN_ZERO_GAP and the shuffled-image gap at least MIN_SHUFFLE_GAP, on object a
    shuffle gap below OBJECT_SHUFFLE_SHARE of the spatial one."""
    gaps, ok, lines = controls["gaps"], True, []
    for backbone in sorted({key.split("/")[0] for key in gaps}):
        spatial, obj = gaps.get(f"{backbone}/spatial", {}), gaps.get(f"{backbone}/object", {})
        zs, ss, so = spatial.get("vision_gap"), spatial.get("shuffle_gap"), obj.get("shuffle_gap")
        holds = (
            None not in (zs, ss, so) and zs >= MIN_ZERO_GAP and ss >= MIN_SHUFFLE_GAP and so < OBJECT_SHUFFLE_SHARE * ss
        )
        ok = ok and holds
        shown = [f"{g:+.1%}" if g is not None else "n/a" for g in (zs, ss, so)]
        lines.append(
            f"{backbone}: spatial zero {shown[0]}, shuffled {shown[1]}; object shuffled {shown[2]}"
            f" -> {'holds' if holds else 'LOST'}"
        )
    return ok, lines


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
    cmd = [sys.executable, "-m", "graftbench.cli", "run", "--profile", a.profile, "--store", str(store), "--quiet"]
    if a.workers:
        cmd += ["--workers", str(a.workers)]
    if a.report_only:
        record = sorted((store / "runs" / a.profile).glob("*.json"))[-1]
        wall = json.loads(record.read_text())["wall_s"]
    else:
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            sys.exit(f"graftbench run failed:\n{proc.stderr[-3000:]}")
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
    ok, lines = signal(json.loads((results / a.profile / "controls.json").read_text()))
    print("smoke signal (gap = control / SigLIP P1 - 1, val_mse, seed 42):")
    for line in lines:
        print("  " + line)
    report = results / a.profile / "report.pdf"
    cells = len(per_stage.get("evaluate", []))
    print(
        f"RESULT smoke_matrix_s={wall:.1f} cells={cells} node_s={summed:.1f} node_cpu_s={cpu_s:.1f} "
        f"cpu_bound_s={cpu_s / cores:.1f} signal={'ok' if ok else 'lost'} "
        f"report={'yes' if report.is_file() else 'no'} workers={a.workers or 'profile'} cpus={os.cpu_count()} "
        f"target_s={TARGET_S:.0f}"
    )


if __name__ == "__main__":
    main()
