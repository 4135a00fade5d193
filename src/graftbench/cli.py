"""The `graftbench` command line. Kept free of heavy imports so that a no-op run is instant."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .engine.errors import FreezeViolation, GraftbenchError


def _workspace(args):
    from .engine.runner import Workspace, find_root
    root = Path(args.root).resolve() if args.root else find_root()
    return Workspace(root, args.profile or "smoke", Path(args.store) if args.store else None,
                     exploratory=getattr(args, "exploratory", False),
                     results_root=Path(args.results) if args.results else None)


def cmd_run(args) -> int:
    t0 = time.perf_counter()
    ws = _workspace(args)
    for name in args.stages:
        if name not in ws.pipeline.stages:
            raise GraftbenchError(f"unknown stage '{name}'; stages are {list(ws.pipeline.stages)}")
    if ws.deviations:
        devs = ", ".join(f"{d['constant']}={d['profile']} (frozen {d['frozen']})" for d in ws.deviations)
        print(f"profile {ws.profile.name}: declared deviations from freeze.yaml: {devs}", file=sys.stderr)
    report = ws.run(args.stages or None, force=args.force, only=args.only, dry_run=args.dry_run,
                    executor=args.executor, workers=args.workers)
    print(f"{ws.profile.name}: {report.summary()} in {time.perf_counter() - t0:.2f}s", file=sys.stderr)
    for label, err in report.failed.items():
        print(f"FAILED {label}: {err}", file=sys.stderr)
    return 1 if report.failed else 0


def cmd_status(args) -> int:
    ws = _workspace(args)
    rows = ws.plan(args.stages or None)
    if args.json:
        print(json.dumps([{"node": r.node.label, "stage": r.node.stage.name, "cell": r.node.cell, "state": r.state,
                           "reason": r.reason, "key": r.key} for r in rows], indent=1))
        return 0
    width = max((len(r.node.label) for r in rows), default=10)
    for r in rows:
        planned = " (planned: not implemented yet)" if r.node.stage.planned else ""
        print(f"{r.node.label:<{width}}  {r.state:<8} {r.reason}{planned}")
    counts = {}
    for r in rows:
        counts[r.state] = counts.get(r.state, 0) + 1
    print(", ".join(f"{n} {s}" for s, n in sorted(counts.items())), file=sys.stderr)
    return 0


def cmd_dag(args) -> int:
    ws = _workspace(args)
    for name in ws.pipeline.order():
        spec = ws.pipeline.stages[name]
        cells = ws.nodes[name]
        fan = f"  x{len(cells)} cells (matrix '{spec.matrix}')" if spec.matrix else ""
        needs = f" <- {', '.join(spec.needs)}" if spec.needs else ""
        planned = "  [planned]" if spec.planned else ""
        print(f"{name}{needs}{fan}{planned}")
        if spec.description:
            print(f"    {spec.description}")
    return 0


def cmd_verify(args) -> int:
    """Released claims (paper/released.yaml) and/or the profile's artifacts; exit 1 on any failure."""
    rows = []
    if args.only in (None, "claims"):
        from .stats.released import verify
        rows += [r.as_dict() for r in verify()]
    if args.only in (None, "artifacts"):
        from .engine.verify import verify_store
        ws = _workspace(args)
        rows += [{"id": r["id"], "where": r["where"], "released": "-", "recomputed": r["detail"], "tolerance": "-",
                  "status": r["status"]} for r in verify_store(ws)]
    if args.only == "results" or (args.only is None and args.profile):
        rows += _results_rows(_workspace(args))
    failed = [r for r in rows if r["status"] != "pass"]
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        w = max((len(r["id"]) for r in rows), default=10)
        print(f"{'status':<6} {'id':<{w}}  {'released':>10}  {'recomputed':>12}  {'tolerance':>10}  where")
        for r in rows:
            print(f"{r['status']:<6} {r['id']:<{w}}  {r['released']:>10}  {r['recomputed']:>12}  {r['tolerance']:>10}  "
                  f"{r['where']}" + (f"\n{'':<6} {'':<{w}}  note: {r['note']}" if r.get("note") else ""))
        print(f"{len(rows) - len(failed)} passed, {len(failed)} failed")
    return 1 if failed else 0


def _results_rows(ws) -> list[dict]:
    """results/<profile>/runs.jsonl against the released cells and top-1s; stamps; data digests."""
    from .stats import compare as cmp
    rows = cmp.load_rows(ws.results_dir / "runs.jsonl")
    out = cmp.compare(rows, cmp.released_values(), ws.profile.name) + cmp.stamp_rows(rows, ws.freeze_digest, ws.profile.name)
    ref = ws.store.read_ref(ws.profile.name, "fetch", "_")
    if ref is None:
        out.append({"id": "data:fetch", "where": "fetch", "released": "-", "recomputed": "no fetch artifact",
                    "tolerance": "-", "status": "fail"})
    else:
        out += cmp.data_checks(ws.store.out_dir(ref["key"]) / "datasets.json", ws.root)
    return out


def cmd_inspect(args) -> int:
    from .inspect_run import write_rrd
    ws = _workspace(args)
    print(write_rrd(ws, args.run, args.episode, Path(args.out) if args.out else None))
    return 0


def cmd_hash_data(args) -> int:
    from .data.hashes import write_manifest
    extra = json.loads(args.extra) if args.extra else {}
    if args.repo_id:
        extra.update(repo_id=args.repo_id, revision=args.revision)
    path = write_manifest(Path(args.dir), Path(args.out) if args.out else None, name=args.name, extra=extra)
    print(path)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="graftbench", description=(
        "Reproduce the frozen-backbone grafting study: a DAG of cached, stamped stages (pipeline.yaml)."))
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--profile", help="profile name under profiles/ or a YAML path (default: smoke)")
    common.add_argument("--root", help="repository root (default: the folder holding pipeline.yaml)")
    common.add_argument("--store", help="artifact store (default: $GRAFTBENCH_STORE or .graftbench/store)")
    common.add_argument("--results", help="stable result paths root (default: $GRAFTBENCH_RESULTS or results/)")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", parents=[common], help="run what is stale, up to and including STAGE(s)")
    r.add_argument("stages", nargs="*", metavar="STAGE")
    r.add_argument("--force", action="store_true", help="re-run the named stages (all, if none named) even if fresh")
    r.add_argument("--only", help="only matrix cells matching key=val[,key=val]; 'a|b' for alternatives")
    r.add_argument("--dry-run", action="store_true", help="print what would run, run nothing")
    r.add_argument("--executor", choices=["local", "slurm"], default="local")
    r.add_argument("--workers", type=int, help="local executor: cells run side by side (default: the profile's "
                   "executor.local.workers, else one per visible GPU, else 1)")
    r.add_argument("--exploratory", action="store_true",
                   help="allow matrix cells outside freeze.yaml; they are labelled exploratory downstream")
    r.set_defaults(func=cmd_run)

    s = sub.add_parser("status", parents=[common], help="each stage/cell: fresh, stale (and why), missing, corrupt")
    s.add_argument("stages", nargs="*", metavar="STAGE")
    s.add_argument("--json", action="store_true")
    s.add_argument("--exploratory", action="store_true")
    s.set_defaults(func=cmd_status)

    d = sub.add_parser("dag", parents=[common], help="the stage graph as text")
    d.set_defaults(func=cmd_dag)

    v = sub.add_parser("verify", parents=[common],
                       help="recompute the paper's derived numbers; re-hash the profile's artifacts and check their stamps")
    v.add_argument("--json", action="store_true", help="rows as a JSON list (id, where, released, recomputed, tolerance, status)")
    v.add_argument("--only", choices=["claims", "artifacts", "results"],
                   help="one check: the paper's claims, the store's artifacts, or (with --profile) the profile's "
                        "results against the released numbers, their stamps and data digests")
    v.set_defaults(func=cmd_verify)

    i = sub.add_parser("inspect", parents=[common], help="write one run as a Rerun .rrd (no viewer needed)")
    i.add_argument("run", help="cell id, node label or cache-key prefix of an evaluated run")
    i.add_argument("--episode", type=int, help="validation episode to show (default: the first)")
    i.add_argument("--out", help="output .rrd (default: results/<profile>/inspect/...)")
    i.set_defaults(func=cmd_inspect)

    h = sub.add_parser("hash-data", help="write a data_hashes manifest (path, size, sha256) for a dataset folder")
    h.add_argument("dir")
    h.add_argument("--out", help="manifest path (default: data_hashes/<name>.json)")
    h.add_argument("--name", help="manifest name (default: the folder name)")
    h.add_argument("--repo-id", help="hub dataset the copy was downloaded from (recorded, checked by fetch)")
    h.add_argument("--revision", help="the dataset commit sha of that copy")
    h.add_argument("--extra", help="JSON object recorded in the manifest (synthetic suites: generator, params)")
    h.set_defaults(func=cmd_hash_data)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except FreezeViolation as exc:
        print(f"graftbench: refused: {exc}", file=sys.stderr)
        return 3
    except GraftbenchError as exc:
        print(f"graftbench: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
