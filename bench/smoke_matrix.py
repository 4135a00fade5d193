"""Whole smoke matrix wall time, from an empty store: `graftbench run evaluate --profile smoke`.

Every stage up to evaluate (fetch, split, frames, 8 feature caches, 4 tiny bases, 70 train and
70 evaluate cells) runs in a fresh temporary store, with the profile's local workers (2 on the
smoke profile: one per core, one thread each). Prints the wall time per stage (from the store's
manifests) and ends with `RESULT smoke_matrix_s=... cells=...`.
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="smoke")
    ap.add_argument("--workers", type=int, help="local workers (default: the profile's)")
    ap.add_argument("--store", help="store to fill (default: a fresh temporary folder)")
    a = ap.parse_args()
    store = Path(a.store or tempfile.mkdtemp(prefix="graftbench-bench-"))
    env = dict(os.environ, GRAFTBENCH_RESULTS=str(store / "results"))
    cmd = [sys.executable, "-m", "graftbench.cli", "run", "evaluate", "--profile", a.profile, "--store", str(store)]
    if a.workers:
        cmd += ["--workers", str(a.workers)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.exit(f"graftbench run failed:\n{proc.stderr[-3000:]}")
    per_stage: dict[str, list[float]] = defaultdict(list)
    for manifest in (store / "objects").glob("*/manifest.json"):
        m = json.loads(manifest.read_text())
        per_stage[m["stage"]].append(m["execution"]["wall_s"])
    for stage, times in sorted(per_stage.items(), key=lambda kv: -sum(kv[1])):
        print(f"{stage:<10} {len(times):>3} node(s)  {sum(times):8.1f} s summed  (max {max(times):.1f} s)")
    cells = len(per_stage.get("evaluate", []))
    print(f"RESULT smoke_matrix_s={wall:.1f} cells={cells} workers={a.workers or 'profile'} cpus={os.cpu_count()}")


if __name__ == "__main__":
    main()
