"""`graftbench trace`: where the time went, from manifests and run records only (nothing re-run).

Per node: its stage and cell, what the last run did with it (computed, cached, failed, skipped),
and what computing it cost when it was computed (wall and CPU seconds, peak memory, device), as
its manifest records; totals per stage and for the study. Failed and exploratory nodes are listed
apart, as the NeurIPS checklist asks compute to be reported with them. Nextflow's trace report
is the model.
"""

from __future__ import annotations

import json
from pathlib import Path

from .errors import ConfigError

COLUMNS = (
    "node",
    "stage",
    "cell_id",
    "outcome",
    "wall_s",
    "cpu_s",
    "peak_rss_mb",
    "device",
    "exploratory",
    "started",
    "ended",
)


def latest_run_record(store_root: Path, profile: str) -> tuple[Path, dict]:
    folder = Path(store_root) / "runs" / profile
    records = sorted(folder.glob("*.json")) if folder.is_dir() else []
    if not records:
        raise ConfigError(
            str(folder),
            "",
            f"no run of profile '{profile}' is recorded in this store",
            f"run `graftbench run --profile {profile}` first",
        )
    return records[-1], json.loads(records[-1].read_text())


def trace(ws) -> dict:
    """{"run": the run record's summary, "nodes": [row per node], "stages": {stage: totals},
    "total": totals, "failed": [...], "exploratory": [...]}."""
    path, record = latest_run_record(ws.store.root, ws.profile.name)
    rows = []
    for item in record["nodes"]:
        row = dict.fromkeys(COLUMNS)
        row.update(node=item["node"], stage=item["stage"], cell_id=item["cell_id"], outcome=item["outcome"])
        manifest = ws.store.manifest(item["key"]) if item.get("key") else None
        if manifest is not None:
            ex = manifest.execution
            notes = ex.get("notes") or {}
            row.update(
                wall_s=ex.get("wall_s"),
                cpu_s=ex.get("cpu_s"),
                peak_rss_mb=ex.get("peak_rss_mb"),
                device=notes.get("device", "cpu"),
                exploratory=manifest.exploratory,
                started=ex.get("started"),
                ended=ex.get("ended"),
            )
        if item.get("error"):
            row["error"] = item["error"]
        rows.append(row)
    stages: dict[str, dict] = {}
    for row in rows:
        _add(stages.setdefault(row["stage"], _zero()), row)
    total = _zero()
    for row in rows:
        _add(total, row)
    return {
        "run": {
            "record": str(path),
            "started": record["started"],
            "ended": record["ended"],
            "wall_s": record["wall_s"],
            "profile": record["profile"],
        },
        "nodes": rows,
        "stages": stages,
        "total": total,
        "failed": [r for r in rows if r["outcome"] == "failed"],
        "exploratory": [r for r in rows if r["exploratory"]],
    }


def _zero() -> dict:
    return {
        "nodes": 0,
        "computed": 0,
        "cached": 0,
        "imported": 0,
        "failed": 0,
        "skipped": 0,
        "wall_s": 0.0,
        "cpu_s": 0.0,
        "computed_wall_s": 0.0,
        "peak_rss_mb": 0.0,
    }


def _add(acc: dict, row: dict) -> None:
    """`wall_s`/`cpu_s`: the cost of every node as recorded when it was computed (cached ones
    included: what the study cost); `computed_wall_s`: this run's own compute."""
    acc["nodes"] += 1
    acc[row["outcome"]] = acc.get(row["outcome"], 0) + 1
    acc["wall_s"] = round(acc["wall_s"] + (row["wall_s"] or 0.0), 3)
    acc["cpu_s"] = round(acc["cpu_s"] + (row["cpu_s"] or 0.0), 3)
    if row["outcome"] == "computed":
        acc["computed_wall_s"] = round(acc["computed_wall_s"] + (row["wall_s"] or 0.0), 3)
    acc["peak_rss_mb"] = max(acc["peak_rss_mb"], row["peak_rss_mb"] or 0.0)


def format_table(result: dict) -> str:
    lines = [
        f"run of {result['run']['started']} ({result['run']['wall_s']:.1f} s wall): {result['run']['record']}",
        f"{'stage':<10} {'nodes':>5} {'computed':>8} {'cached':>6} {'failed':>6} {'wall s':>9} "
        f"{'cpu s':>9} {'peak MB':>8}",
    ]
    for name, t in [*result["stages"].items(), ("TOTAL", result["total"])]:
        lines.append(
            f"{name:<10} {t['nodes']:>5} {t['computed']:>8} {t['cached']:>6} {t['failed']:>6} "
            f"{t['wall_s']:>9.1f} {t['cpu_s']:>9.1f} {t['peak_rss_mb']:>8.0f}"
        )
    lines.append("wall/cpu s: each node's cost when it was computed (cached nodes included)")
    for title in ("failed", "exploratory"):
        if result[title]:
            lines.append(f"{title}: " + ", ".join(r["node"] for r in result[title]))
    return "\n".join(lines)


def format_csv(result: dict) -> str:
    import csv
    import io

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=[*COLUMNS, "error"], extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in result["nodes"]:
        writer.writerow(row)
    return buf.getvalue()
