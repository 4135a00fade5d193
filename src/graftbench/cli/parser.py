"""The command line's verbs and options (argparse); each verb's function is in commands.py."""

from __future__ import annotations

import argparse

from .commands import (
    cmd_dag,
    cmd_diff,
    cmd_doctor,
    cmd_export,
    cmd_hash_data,
    cmd_inspect,
    cmd_lock,
    cmd_run,
    cmd_standins,
    cmd_status,
    cmd_trace,
    cmd_verify,
)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _common_options() -> argparse.ArgumentParser:
    """--profile, --root, --store, --results and --set: every verb but hash-data and standins takes them."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--profile", help="profile name under profiles/ or a YAML path (default: smoke)")
    common.add_argument("--root", help="repository root (default: the folder holding pipeline.yaml)")
    common.add_argument("--store", help="artifact store (default: $GRAFTBENCH_STORE or .graftbench/store)")
    common.add_argument("--results", help="stable result paths root (default: $GRAFTBENCH_RESULTS or results/)")
    common.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a profile value for this command (repeatable), e.g. --set train.steps=500; "
        "checked by the profile schema; overriding a frozen constant labels the run exploratory",
    )
    return common


def _add_run(sub, common) -> None:
    r = sub.add_parser("run", parents=[common], help="run what is stale, up to and including STAGE(s)")
    r.add_argument("stages", nargs="*", metavar="STAGE")
    r.add_argument("--force", action="store_true", help="re-run the named stages (all, if none named) even if fresh")
    r.add_argument(
        "--only",
        help="only matrix cells matching key=val[,key=val]; 'a|b' for alternative values, ';' between selectors",
    )
    r.add_argument("--dry-run", action="store_true", help="print what would run, run nothing")
    r.add_argument("--executor", choices=["local", "slurm"], default="local")
    r.add_argument(
        "--workers",
        type=_positive_int,
        help="local executor: cells run side by side (default: the profile's "
        "executor.local.workers, else one per visible GPU, else 1)",
    )
    r.add_argument(
        "--exploratory",
        action="store_true",
        help="allow matrix cells outside freeze.yaml; they are labelled exploratory downstream",
    )
    r.add_argument(
        "--heads",
        metavar="DIR",
        help="take the release stages' nodes (trained heads) from a bundle "
        "written by `graftbench export`, checked by sha256 and key components, instead of training them",
    )
    r.add_argument("--quiet", action="store_true", help="print nothing but failures and the summary line")
    r.add_argument(
        "--json", action="store_true", help="print only a JSON report on stdout (what ran, was reused, failed)"
    )
    r.set_defaults(func=cmd_run)


def _add_plan_and_checks(sub, common) -> None:
    """status, dag, verify, inspect."""
    s = sub.add_parser("status", parents=[common], help="each stage/cell: fresh, stale (and why), missing, corrupt")
    s.add_argument("stages", nargs="*", metavar="STAGE")
    s.add_argument("--json", action="store_true")
    s.add_argument("--exploratory", action="store_true")
    s.set_defaults(func=cmd_status)

    d = sub.add_parser("dag", parents=[common], help="the stage graph as text")
    d.set_defaults(func=cmd_dag)

    v = sub.add_parser(
        "verify",
        parents=[common],
        help="recompute the paper's derived numbers; re-hash the profile's artifacts and check their stamps",
    )
    v.add_argument(
        "--json", action="store_true", help="rows as a JSON list (id, where, released, recomputed, tolerance, status)"
    )
    v.add_argument(
        "--only",
        choices=["claims", "artifacts", "results"],
        help="one check: the paper's claims, the store's artifacts, or (with --profile) the profile's "
        "results against the released numbers, their stamps and data digests",
    )
    v.set_defaults(func=cmd_verify)

    i = sub.add_parser("inspect", parents=[common], help="write one run as a Rerun .rrd (no viewer needed)")
    i.add_argument("run", help="cell id, node label or cache-key prefix of an evaluated run")
    i.add_argument("--episode", type=int, metavar="N", help="validation episode to show (default: the first)")
    i.add_argument("--out", help="output .rrd (default: results/<profile>/inspect/...)")
    i.set_defaults(func=cmd_inspect)


def _add_reading(sub, common) -> None:
    """trace, diff, hash-data."""
    t = sub.add_parser("trace", parents=[common], help="where the time went in the last run (from manifests only)")
    fmt = t.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true")
    fmt.add_argument("--csv", action="store_true")
    t.set_defaults(func=cmd_trace)

    df = sub.add_parser("diff", parents=[common], help="what differs between two stores, results logs or profiles")
    df.add_argument("a", help="a store folder, a results log (.jsonl) or a profile name")
    df.add_argument("b")
    df.add_argument("--json", action="store_true")
    df.set_defaults(func=cmd_diff)

    h = sub.add_parser("hash-data", help="write a data_hashes manifest (path, size, sha256) for a dataset folder")
    h.add_argument("dir")
    h.add_argument("--out", help="manifest path (default: data_hashes/<name>.json)")
    h.add_argument("--name", help="manifest name (default: the folder name)")
    h.add_argument("--repo-id", help="hub dataset the copy was downloaded from (recorded, checked by fetch)")
    h.add_argument("--revision", help="the dataset commit sha of that copy")
    h.add_argument("--extra", help="JSON object recorded in the manifest (synthetic suites: generator, params)")
    h.set_defaults(func=cmd_hash_data)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="graftbench",
        description=("Reproduce the frozen-backbone grafting study: a DAG of cached, stamped stages (pipeline.yaml)."),
    )
    common = _common_options()
    sub = p.add_subparsers(dest="command", required=True)
    _add_run(sub, common)
    _add_plan_and_checks(sub, common)

    e = sub.add_parser(
        "export", parents=[common], help="write a release bundle of the trained heads (hub model-repo layout)"
    )
    e.add_argument("out", help="a new folder")
    e.add_argument("--only", help="only the release nodes of matching cells (key=val[,key=val]; 'a|b'; ';')")
    e.set_defaults(func=cmd_export)

    lk = sub.add_parser(
        "lock", parents=[common], help="lock every remote input of the profile to a commit + file digests"
    )
    lk.add_argument("--from-cache", metavar="HF_HOME", help="resolve from a local hub cache folder instead of the hub")
    lk.set_defaults(func=cmd_lock)

    dr = sub.add_parser(
        "doctor",
        parents=[common],
        help="check this machine for a GPU profile's run (default --profile paper): torch's CUDA build, driver, "
        "GPU, bf16, GPU memory, disk for the hub cache and the store, hub token",
    )
    dr.add_argument("--json", action="store_true", help="the checks and what was found, as one JSON object")
    dr.set_defaults(func=cmd_doctor)

    si = sub.add_parser(
        "standins",
        help="write the rehearsal's stand-in hub cache (real repo ids and sizes, random weights) into HF_HOME",
    )
    si.add_argument("hf_home", metavar="HF_HOME", help="the folder to write (then: HF_HOME=it HF_HUB_OFFLINE=1)")
    si.add_argument("--only", nargs="+", metavar="REPO", help="these repositories only (and what they need)")
    si.set_defaults(func=cmd_standins)

    _add_reading(sub, common)
    return p
