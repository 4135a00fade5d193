"""What each verb of the command line does: thin over the engine's jobs (schedule.run, Planner,
verify, trace, diff, bundle) and the study's own modules (lock, doctor, standins, inspect)."""

from __future__ import annotations

import argparse
import difflib
import json
import os
import sys
import time
from pathlib import Path

from ..engine import schedule
from ..engine.errors import ConfigError
from ..engine.nodes import RunOptions
from ..engine.plan import Planner


def _root(args) -> Path:
    from ..engine.workspace import find_root

    return Path(args.root).resolve() if args.root else find_root()


def _workspace(args):
    from ..engine.workspace import Workspace

    return Workspace(
        _root(args),
        args.profile or "smoke",
        Path(args.store) if args.store else None,
        exploratory=getattr(args, "exploratory", False),
        results_root=Path(args.results) if args.results else None,
        overrides=getattr(args, "overrides", None) or None,
    )


def _check_stages(ws, names: list[str]) -> None:
    known = list(ws.pipeline.stages)
    for name in names:
        if name not in ws.pipeline.stages:
            close = difflib.get_close_matches(name, known, n=1)
            raise ConfigError(
                "STAGE",
                "",
                f"unknown stage '{name}'" + (f"; did you mean '{close[0]}'?" if close else ""),
                f"the stages of {ws.pipeline.path.name} are {', '.join(known)}",
            )


def cmd_run(args) -> int:
    from ..engine.progress import Discard

    t0 = time.perf_counter()
    if args.quiet or args.json:
        os.environ["GRAFTBENCH_QUIET"] = "1"  # local workers and SLURM jobs inherit it
    ws = _workspace(args)
    _check_stages(ws, args.stages)
    say = (lambda *a: None) if ws.quiet else (lambda msg: print(msg, file=sys.stderr))
    if ws.deviations:
        devs = ", ".join(f"{d['constant']}={d['profile']} (frozen {d['frozen']})" for d in ws.deviations)
        say(f"profile {ws.profile.name}: declared deviations from freeze.yaml: {devs}")
    report = schedule.run(
        ws,
        args.stages or None,
        force=args.force,
        only=args.only,
        dry_run=args.dry_run,
        executor=args.executor,
        workers=args.workers,
        out=Discard() if ws.quiet else None,
        heads=Path(args.heads) if args.heads else None,
    )
    wall = time.perf_counter() - t0
    if args.json:
        print(
            json.dumps(
                {"profile": ws.profile.name, "wall_s": round(wall, 3), **report.as_dict(), "results": _produced(ws)},
                indent=1,
                sort_keys=True,
            )
        )
        return 1 if report.failed else 0
    print(f"{ws.profile.name}: {report.summary()} in {wall:.2f}s", file=sys.stderr)
    for label, err in report.failed.items():
        print(f"FAILED {label}: {err}", file=sys.stderr)
    if not args.dry_run and not report.failed and not args.quiet:
        _what_next(ws)
    return 1 if report.failed else 0


def _produced(ws) -> list[str]:
    """The published files of this profile (results/<profile>/...), as paths to show."""
    if not ws.results_dir.is_dir():
        return []
    return sorted(str(_shown(p)) for p in ws.results_dir.rglob("*") if p.is_file() and not p.name.startswith("."))


def _shown(path: Path) -> Path:
    try:
        return path.resolve().relative_to(Path.cwd().resolve())
    except ValueError:
        return path


def _what_next(ws) -> None:
    """End of a run: what it produced, where, and the commands a newcomer runs next."""
    top = [p for p in sorted(ws.results_dir.glob("*")) if p.is_file() and not p.name.startswith(".")]
    if not top:
        return
    names = ", ".join(p.name for p in top)
    print(f"results in {_shown(ws.results_dir)}/: {names}", file=sys.stderr)
    profile = f" --profile {ws.profile.name}"
    nexts = [f"graftbench verify{profile}", f"graftbench trace{profile}"]
    collecting = [s for s in ws.pipeline.stages.values() if s.collect]
    if collecting and ws.nodes[collecting[0].name] and ws.nodes[collecting[0].name][0].cell_id:
        nexts.append(f"graftbench inspect '{ws.nodes[collecting[0].name][0].cell_id}'{profile}")
    print("next: " + "  |  ".join(nexts), file=sys.stderr)


def cmd_status(args) -> int:
    ws = _workspace(args)
    _check_stages(ws, args.stages)
    schedule.preflight(ws, RunOptions(dry_run=True))  # what a run refuses, status refuses alike
    rows = Planner(ws).plan(args.stages or None)
    if args.json:
        print(
            json.dumps(
                [
                    {
                        "node": r.node.label,
                        "stage": r.node.stage.name,
                        "cell": r.node.cell,
                        "state": r.state,
                        "reason": r.reason,
                        "key": r.key,
                    }
                    for r in rows
                ],
                indent=1,
            )
        )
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
    from .. import verify_study
    from ..engine.verify import format_table

    checks = verify_study.wanted(args.only, bool(args.profile))
    ws = _workspace(args) if checks & {"artifacts", "results"} else None
    rows = verify_study.run_checks(_root(args), checks, ws)
    print(json.dumps(rows, indent=1) if args.json else format_table(rows))
    return 1 if any(r["status"] != "pass" for r in rows) else 0


def cmd_inspect(args) -> int:
    from ..inspect_run import write_rrd

    ws = _workspace(args)
    print(write_rrd(ws, args.run, args.episode, Path(args.out) if args.out else None))
    return 0


def cmd_hash_data(args) -> int:
    from ..data.hashes import write_manifest

    folder = Path(args.dir)
    if not folder.is_dir():
        raise ConfigError(
            folder,
            "",
            "no such folder" if not folder.exists() else "not a folder",
            "give the dataset folder to hash (a LeRobotDataset copy, or a generated suite)",
        )
    try:
        extra = json.loads(args.extra) if args.extra else {}
    except json.JSONDecodeError as exc:
        raise ConfigError(
            "--extra",
            "",
            f"not valid JSON: {exc.msg} at character {exc.pos}",
            """give a JSON object, e.g. --extra '{"generator": "synthetic_spatial"}'""",
        ) from None
    if not isinstance(extra, dict):
        raise ConfigError(
            "--extra",
            "",
            f"must be a JSON object, got {type(extra).__name__}",
            """e.g. --extra '{"generator": "synthetic_spatial"}'""",
        )
    if args.repo_id:
        extra.update(repo_id=args.repo_id, revision=args.revision)
    path = write_manifest(folder, Path(args.out) if args.out else None, name=args.name, extra=extra)
    print(path)
    return 0


def cmd_export(args) -> int:
    """A release bundle of the profile's trained heads (hub model-repository layout)."""
    from ..engine.bundle import export

    ws = _workspace(args)
    index = export(ws, Path(args.out), only=args.only)
    size = sum(p.stat().st_size for p in Path(args.out).rglob("*") if p.is_file())
    print(
        f"{args.out}: {len(index['nodes'])} nodes of {', '.join(index['stages'])}, {size / 2**20:.1f} MiB; "
        f"reviewers run: graftbench run --profile {ws.profile.name} --heads {args.out}",
        file=sys.stderr,
    )
    return 0


def cmd_lock(args) -> int:
    """Every remote input of the profile at a commit, with the size and sha256 of each file the
    code reads (data_hashes/<profile>.lock.json): access to every repository first, then revisions,
    listings and metadata, the download size against the free disk, then the download."""
    from .. import lock

    ws = _workspace(args)
    doc = lock.lock(
        ws.profile.typed,
        ws.profile.name,
        ws.root,
        hf_home=Path(args.from_cache) if args.from_cache else None,
        log=lambda msg: print(msg, file=sys.stderr),
        profile_path=ws.profile.path,
    )
    path = lock.lock_path(ws.root, ws.profile.name)
    print(f"{path}: {len(doc['inputs'])} remote inputs locked; commit it", file=sys.stderr)
    return 0


def cmd_doctor(args) -> int:
    """Whether this machine can carry the profile's GPU run (graftbench.doctor); default profile: paper."""
    from .. import doctor

    args.profile = args.profile or "paper"
    return doctor.command(_workspace(args), as_json=args.json)


def cmd_standins(args) -> int:
    """The rehearsal's stand-in hub cache: every remote input of the paper profile under its real
    repository id, in huggingface_hub's layout, at real sizes with random weights."""
    from .. import standins

    hf_home = Path(args.hf_home)
    if hf_home.exists() and not hf_home.is_dir():
        raise ConfigError(hf_home, "", "not a folder", "give a folder to write the hub cache into (it becomes HF_HOME)")
    try:
        standins.write(hf_home, args.only, log=lambda msg: print(msg, file=sys.stderr))
    except KeyError as exc:
        raise ConfigError("--only", "", str(exc.args[0]), "name repositories the paper profile reads") from None
    print(hf_home.resolve())
    return 0


def cmd_trace(args) -> int:
    """Where the time went in the profile's last run, from manifests only."""
    from ..engine import trace as tr

    ws = _workspace(args)
    result = tr.trace(ws)
    if args.json:
        print(json.dumps(result, indent=1, sort_keys=True))
    elif args.csv:
        sys.stdout.write(tr.format_csv(result))
    else:
        print(tr.format_table(result))
    return 0


def cmd_diff(args) -> int:
    """Two stores (directories with objects/), two results logs (.jsonl files) or two profiles."""
    from ..engine import diff as df

    def workspace_of(profile: str | None):
        return _workspace(argparse.Namespace(**{**vars(args), "profile": profile or args.profile}))

    kind, rows = df.diff_paths(args.a, args.b, workspace_of, args.profile or "smoke")
    if kind == "results":
        from ..verify_study import add_tolerance

        add_tolerance(rows, _root(args) / "paper" / "released.yaml")
    if args.json:
        print(
            json.dumps({"kind": kind, "a": args.a, "b": args.b, "nodes": rows}, indent=1, sort_keys=True, default=str)
        )
        return 0
    lines, changed = df.format_lines(rows)
    for line in lines:
        print(line)
    print(f"{kind}: {changed} of {len(rows)} differ", file=sys.stderr)
    return 0
