"""Replay recorded runs through the progress line, offline: how good was its time left?

    python bench/eta_replay.py                      # every recording in bench/eta_runs/
    python bench/eta_replay.py --verbose RUN.json   # one, every replayed line printed
    python bench/eta_replay.py record --store STORE --profile P --out bench/eta_runs/NAME.json \\
        --probe PROBE.json --note "how it ran"     # a finished run of a store, as a recording

A recording (bench/eta_runs/*.json) holds what one `graftbench run --profile P` from an empty store
did: each node's start and end (from the store's manifests: engine/trace.py reads the same), the
workers, and the speed probe (engine/speed.py) of the machine it ran on, taken beside the run. The
replay computes the first estimates such a run starts from with the current stages/estimates.py at
that machine's probed speed, feeds the recorded starts and ends to
graftbench.engine.progress.Progress on a hand-moved clock, and compares the time left after each
finished node with the time the run really had left. Nothing runs: a change to the estimates or
the line can be judged on recorded runs of two machine speeds in seconds.

Each recording says what its machine did (`machine`: `steady`, one speed throughout -- nothing
else ran, or a CPU quota or taskset slowed it uniformly -- or `loaded`, other jobs came and went),
and may list `variants`: replays whose first guesses are wrong on purpose (the probe's rates
scaled, or a quota hidden), which the line must correct from the nodes alone; a variant's
machine is printed with a `*`.

Printed per recording: the line's error at the first line past 10%, 25% and 50% of the estimated
work, the largest error over every line past 10% while at least 10% of the run was left (as
bench/smoke_matrix.py scores a live run: a 5 s tail cannot be 15% right), whether the truth was
inside the range the line showed while it showed one, and its first line. Ends with one line
`RESULT key=value ...`: the worst error at 10% over every replay and the worst after 10%; the same
two over the steady recordings as they ran (`steady_*`: the issue's target); the worst at 10% over
the variants; and each replay's error at 10%.
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import shutil
import sys
import tempfile
from datetime import datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "bench" / "eta_runs"
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT))
from smoke_matrix import ETA_FLOOR, ETA_FROM  # noqa: E402

MARKS = (0.10, 0.25, 0.50)
# what the machine did during a recording: `steady`, one speed throughout (nothing else ran; a CPU
# quota or taskset slows it uniformly), the case the target is set for; `loaded`, other
# jobs came and went beside it, which no line that learns from finished nodes foresees
MACHINES = ("steady", "loaded")


def workspace(profile: str):
    """The profile's workspace over an empty store that is removed when this process exits."""
    from graftbench.engine.workspace import Workspace

    store = tempfile.mkdtemp(prefix="graftbench-replay-")
    atexit.register(shutil.rmtree, store, True)
    return Workspace(ROOT, profile, store_root=Path(store))


def first_estimates(ws, speed, labels: set[str]) -> tuple[dict, dict, dict]:
    """({label: seconds}, {label: cores}, {label: {key: seconds}}) of the recorded nodes as a run
    from an empty store first guesses them: each stage's estimate function (typed cell, typed
    profile) at the recording machine's speed, the cores each occupies (engine/speed.py
    `Speed.demand`) and what a worker process does once for it (`Work.once`)."""
    from graftbench.engine import speed as speed_mod
    from graftbench.engine.nodes import load_object

    seconds, cores, once = {}, {}, {}
    for name in ws.pipeline.order():
        spec = ws.pipeline.stages[name]
        fn = load_object(spec.estimate, ws.root, f"stages.{name}.estimate") if spec.estimate else None
        for node in ws.nodes[name]:
            if node.label in labels:
                guess = speed_mod.first_guess(fn, node.cell, ws.profile.typed, None, speed=speed) if fn else None
                guess = guess or speed_mod.Guess(30.0)
                seconds[node.label], cores[node.label], once[node.label] = guess.seconds, guess.cores, guess.once
    return seconds, cores, once


def replay(run: dict, verbose: bool = False, variant: dict | None = None) -> dict:
    """The line's errors over one recording; a `variant` ({"name", "why", and "cores" or "rates"})
    replaces the probe's usable cores, or multiplies its rates, before the first guesses."""
    from graftbench.engine.progress import Discard, Progress
    from graftbench.engine.speed import Speed

    ws = workspace(run["profile"])
    probe = run["probe"]
    variant = variant or {}
    cores = float(variant.get("cores", probe.get("cores", 1)))
    rates = {kind: rate * variant.get("rates", 1.0) for kind, rate in probe["rates"].items()}
    speed = Speed(rates, probe.get("host", ""), probe.get("measured", ""), cores)
    nodes = run["nodes"]
    labels = {n["label"] for n in nodes}
    estimates, demand, once = first_estimates(ws, speed, labels)
    order = [n for name in ws.pipeline.order() for n in ws.nodes[name] if n.label in labels]
    reads = {n.label: [u.label for up in n.stage.needs for u in ws.upstream(n, up)] for n in order}
    events = sorted([(n["started"], 0, n["label"]) for n in nodes] + [(n["ended"], 1, n["label"]) for n in nodes])
    start, end = events[0][0], max(n["ended"] for n in nodes)
    now = [start]
    progress = Progress(
        estimates,
        workers=run["workers"],
        out=Discard(),
        clock=lambda: now[0],
        basis="",
        cores=speed.cores,
        demand=demand,
        once=once,
    )
    progress.follow(reads)
    running: list[str] = []
    lines = []
    for t, kind, label in events:
        now[0] = t
        if kind == 0:
            running.append(label)
            progress.started(list(running))
            continue
        running.remove(label)
        progress.finished(label)
        left = progress.left_s() if progress.estimates else 0.0
        spread = progress.spread() if progress.estimates else 0.0
        lines.append((t - start, progress.share_done(), left, end - t, spread, progress.line()))
    wall = end - start

    def err(left, truth):
        return abs(left - truth) / truth if truth > 0 else 0.0

    body = [x for x in lines if x[1] >= ETA_FROM and x[3] >= ETA_FLOOR * wall]
    at = {}
    for mark in MARKS:
        hit = next((x for x in lines if x[1] >= mark and x[3] > 0), None)
        at[mark] = err(hit[2], hit[3]) if hit else None
    ranged = [x for x in lines if x[4] > 0.1 and x[3] > 0]  # lines that showed a range
    inside = [x for x in ranged if x[2] / (1 + x[4]) <= x[3] <= x[2] * (1 + x[4])]
    if verbose:
        for t, share, left, truth, _spread, text in lines:
            print(
                f"  {t:7.1f} s {share:4.0%}  left {left:7.1f} s  truly {truth:7.1f} s  {err(left, truth):5.1%}  | {text}"
            )
    first = lines[0]
    return {
        "at": at,
        "worst": max((err(x[2], x[3]) for x in body), default=0.0),
        "within_15": sum(err(x[2], x[3]) <= 0.15 for x in body) / len(body) if body else 1.0,
        "range_lines": len(ranged),
        "range_hits": len(inside),
        "first_err": err(first[2], first[3]),
        "estimated_s": sum(estimates.values()),
        "wall_s": wall,
        "cores": cores,
        "probe_matmul": rates["matmul"],
        "machine": run.get("machine", "loaded") + ("*" if variant else ""),
        "lines": len(lines),
    }


def record(store: Path, profile: str, probe: Path, note: str, workers: int, machine: str) -> dict:
    """A finished run of `store` as a recording: each node's start and end, relative to the first start."""
    nodes = []
    for path in sorted((store / "objects").glob("*/manifest.json")):
        m = json.loads(path.read_text())
        if m.get("profile") not in (None, profile):
            continue
        ex = m["execution"]
        label = f"{m['stage']}[{m['cell_id']}]" if m.get("cell_id") else m["stage"]
        nodes.append(
            {
                "label": label,
                "started": datetime.fromisoformat(ex["started"]).timestamp(),
                "ended": datetime.fromisoformat(ex["ended"]).timestamp(),
                "wall_s": ex["wall_s"],
                "cpu_s": ex.get("cpu_s"),  # the node's own CPU time: wall over it is the machine's load
            }
        )
    t0 = min(n["started"] for n in nodes)
    for n in nodes:
        # the manifests' ISO times are whole seconds; the node's own wall_s is finer: keep the end
        # and put the start wall_s before it
        n["ended"] = round(n["ended"] - t0, 3)
        n["started"] = round(max(0.0, n["ended"] - n["wall_s"]), 3)
        del n["wall_s"]
    nodes.sort(key=lambda n: (n["started"], n["label"]))
    return {
        "profile": profile,
        "workers": workers,
        "machine": machine,
        "probe": json.loads(probe.read_text()),
        # the cores without the run's CPU quota, if it had one (a variant may replay with them)
        "affinity_cores": len(os.sched_getaffinity(0)),
        "note": note,
        "nodes": nodes,
    }


def _replays(paths: list[Path]):
    """(name, recording, variant) to replay: each recording as it ran, and once more per
    entry of its `variants`, whose first guesses are wrong on purpose -- the probe's rates times
    `rates` (a machine that much faster than the guesses assume, as when they were measured
    elsewhere and nothing probed this one), or its usable cores replaced by `cores` (a CPU quota the
    line is not told of) -- so the line must learn the machine from the nodes that finish."""
    for path in paths:
        run = json.loads(path.read_text())
        yield path.stem, run, None
        for variant in run.get("variants", ()):
            yield f"{path.stem}-{variant['name']}", run, variant


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "record":
        ap = argparse.ArgumentParser(prog="eta_replay.py record")
        ap.add_argument("--store", required=True, type=Path)
        ap.add_argument("--profile", required=True)
        ap.add_argument(
            "--probe", required=True, type=Path, help="the machine's probe (a store's machine/probe-*.json)"
        )
        ap.add_argument("--workers", type=int, default=2)
        ap.add_argument("--note", default="")
        ap.add_argument(
            "--machine",
            choices=MACHINES,
            default="steady",
            help="steady: nothing else ran (a CPU quota or taskset is steady); loaded: other jobs came and went",
        )
        ap.add_argument("--out", required=True, type=Path)
        a = ap.parse_args(sys.argv[2:])
        a.out.write_text(json.dumps(record(a.store, a.profile, a.probe, a.note, a.workers, a.machine), indent=1) + "\n")
        print(f"wrote {a.out}")
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", type=Path, help="recordings (default: bench/eta_runs/*.json)")
    ap.add_argument("--verbose", action="store_true", help="print every replayed line")
    a = ap.parse_args()
    paths = a.runs or sorted(RUNS.glob("*.json"))
    results = {}
    print(
        f"{'recording':<28} {'profile':<10} {'machine':<7} {'probe':>6} {'cores':>5} {'wall':>7} {'est':>7} {'at10':>6} {'at25':>6} {'at50':>6} "
        f"{'worst':>6} {'<=15%':>6} {'in range':>9} first"
    )
    pct = lambda x: "-" if x is None else f"{x:.1%}"  # noqa: E731
    for name, run, variant in _replays(paths):
        r = replay(run, a.verbose, variant)
        results[name] = r
        print(
            f"{name:<28} {run['profile']:<10} {r['machine']:<7} {r['probe_matmul']:>6.0f} {r['cores']:>5.2g} {r['wall_s']:>6.0f}s "
            f"{r['estimated_s']:>6.0f}s {pct(r['at'][0.10]):>6} {pct(r['at'][0.25]):>6} {pct(r['at'][0.50]):>6} "
            f"{pct(r['worst']):>6} {r['within_15']:>6.0%} {r['range_hits']:>4}/{r['range_lines']:<4} {pct(r['first_err'])}"
        )

    def worst(key: str, machine: str | None = None) -> float:
        # machine: None every replay, "steady" the steady recordings as they ran, "*" the variants
        picked = [r for r in results.values() if machine in (None, r["machine"], r["machine"][-1:])]
        values = [r["at"][0.10] if key == "at_10" else r["worst"] for r in picked]
        return max((v for v in values if v is not None), default=0.0)

    print(
        "RESULT "
        + f"runs={len(results)} worst_at_10={worst('at_10'):.3f} worst_after_10={worst('after_10'):.3f} "
        + f"steady_worst_at_10={worst('at_10', 'steady'):.3f} steady_worst_after_10={worst('after_10', 'steady'):.3f} "
        + f"variants_worst_at_10={worst('at_10', '*'):.3f} "
        + " ".join(f"{name}_at_10={r['at'][0.10]:.3f}" for name, r in results.items() if r["at"][0.10] is not None)
    )


if __name__ == "__main__":
    main()
