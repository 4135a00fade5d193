"""No-op run time of the fully cached smoke DAG (target: < 2 s).

Runs `graftbench run --profile smoke` once to fill the cache (minutes on a fresh store), then
times REPEATS more runs as separate processes, the way a person would type them: interpreter
start, config loading, cache-key computation and output verification (memoised) included.
Ends with `RESULT noop_s=<median seconds> ...`.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(args: list[str]) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "graftbench.cli", "run", *args], cwd=ROOT, capture_output=True, text=True
    )
    elapsed = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.exit(f"graftbench run failed:\n{proc.stderr[-2000:]}")
    return elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="smoke")
    ap.add_argument("--store", help="artifact store (default: the repository's)")
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    args = ["--profile", a.profile] + (["--store", a.store] if a.store else [])
    warm = run(args)
    print(f"fill/refresh the cache: {warm:.2f} s")
    times = [run(args) for _ in range(a.repeats)]
    for i, t in enumerate(times):
        print(f"no-op run {i + 1}: {t:.3f} s")
    med = statistics.median(times)
    print(f"RESULT noop_s={med:.3f} noop_max_s={max(times):.3f} repeats={a.repeats} target_s=2.0")


if __name__ == "__main__":
    main()
