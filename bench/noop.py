"""No-op run time of the fully cached smoke DAG (target <= 2 s), and of a run after an edit to
the stats code (target <= 30 s, re-running stats and at most what reads its outputs).

Runs `graftbench run --profile smoke` once to fill the cache (minutes on a fresh store), then
times REPEATS more runs of the whole DAG as separate processes, the way a person would type them:
interpreter start, config loading, cache-key computation and output verification (memoised)
included. Then it appends one statement to a stats module (a real code change: the stage's code
digest changes), times one run and lists what it ran, and restores the file (the store still
holds the original nodes, so the DAG is fresh again). Ends with
`RESULT noop_s=<median> noop_max_s=... stats_edit_s=... stats_edit_ran=<stages>`.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EDITED = ROOT / "src" / "graftbench" / "stats" / "tables.py"
EDIT = "\n_BENCH_EDIT = 1  # appended by bench/noop.py, removed when it ends\n"


def run(args: list[str]) -> tuple[float, dict]:
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "graftbench.cli", "run", "--json", *args], cwd=ROOT, capture_output=True, text=True
    )
    elapsed = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.exit(f"graftbench run failed:\n{proc.stderr[-2000:]}")
    return elapsed, json.loads(proc.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="smoke")
    ap.add_argument("--store", help="artifact store (default: the repository's)")
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    args = ["--profile", a.profile] + (["--store", a.store] if a.store else [])
    warm, _ = run(args)
    print(f"fill/refresh the cache: {warm:.2f} s")
    times = []
    for i in range(a.repeats):
        t, report = run(args)
        times.append(t)
        print(f"no-op run {i + 1}: {t:.3f} s (ran {len(report['ran'])} node(s))")
    original = EDITED.read_text()
    try:
        EDITED.write_text(original + EDIT)
        edit_s, report = run(args)
    finally:
        EDITED.write_text(original)
    ran = sorted({label.split("[")[0] for label in report["ran"]})
    print(f"after an edit to {EDITED.relative_to(ROOT)}: {edit_s:.2f} s, ran {report['ran']}")
    restored, report = run(args)
    print(f"file restored: {restored:.2f} s, ran {len(report['ran'])} node(s)")
    med = statistics.median(times)
    print(
        f"RESULT noop_s={med:.3f} noop_max_s={max(times):.3f} repeats={a.repeats} target_s=2.0 "
        f"stats_edit_s={edit_s:.2f} stats_edit_ran={','.join(ran) or 'none'} stats_edit_target_s=30"
    )


if __name__ == "__main__":
    main()
