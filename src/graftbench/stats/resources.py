"""Compute spent on the study, from the manifests of the nodes it consists of (what the NeurIPS
checklist asks: compute per run and in total, failed and exploratory runs included): per-stage
totals, the study total, and a timeline (one bar per node from its start to its end).

These are measurements of the executions that produced the artifacts, so, unlike every other
table of the report, their bytes differ between two machines (as latency does)."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path


def summarise(history: list[dict]) -> dict:
    """{"stages": {stage: totals}, "total": totals, "nodes": rows}; a node taken from a release
    bundle counts what its release recorded (`released`: true)."""
    rows = []
    for h in history:
        ex = h.get("execution") or {}
        released = ex.get("released_execution")
        ex = released or ex
        rows.append(
            {
                "node": h["node"],
                "stage": h["stage"],
                "exploratory": bool(h.get("exploratory")),
                "released": released is not None,
                "wall_s": float(ex.get("wall_s") or 0.0),
                "cpu_s": float(ex.get("cpu_s") or 0.0),
                "peak_rss_mb": float(ex.get("peak_rss_mb") or 0.0),
                "device": (ex.get("notes") or {}).get("device", "cpu"),
                "started": ex.get("started"),
                "ended": ex.get("ended"),
            }
        )
    stages: dict[str, dict] = {}
    for r in rows:
        t = stages.setdefault(
            r["stage"], {"nodes": 0, "wall_s": 0.0, "cpu_s": 0.0, "peak_rss_mb": 0.0, "exploratory": 0, "released": 0}
        )
        t["nodes"] += 1
        t["wall_s"] += r["wall_s"]
        t["cpu_s"] += r["cpu_s"]
        t["peak_rss_mb"] = max(t["peak_rss_mb"], r["peak_rss_mb"])
        t["exploratory"] += r["exploratory"]
        t["released"] += r["released"]
    total = {k: sum(t[k] for t in stages.values()) for k in ("nodes", "wall_s", "cpu_s", "exploratory", "released")}
    total["peak_rss_mb"] = max((t["peak_rss_mb"] for t in stages.values()), default=0.0)
    starts = [_t(r["started"]) for r in rows if r["started"]]
    ends = [_t(r["ended"]) for r in rows if r["ended"]]
    total["span_s"] = (max(ends) - min(starts)) if starts and ends else 0.0
    return {"stages": stages, "total": total, "nodes": rows}


def _t(iso: str) -> float:
    return datetime.fromisoformat(iso).timestamp()


def table(summary: dict) -> str:
    """LaTeX: one row per stage and the study total."""
    from .latex import esc

    lines = [
        r"\begin{table}[h]\centering\small",
        r"\begin{tabular}{lrrrr}",
        r"\toprule",
        r"stage & nodes & wall (s) & CPU (s) & peak RSS (MB)\\",
        r"\midrule",
    ]
    for name, t in summary["stages"].items():
        lines.append(f"{esc(name)} & {t['nodes']} & {t['wall_s']:.0f} & {t['cpu_s']:.0f} & {t['peak_rss_mb']:.0f}\\\\")
    t = summary["total"]
    lines += [
        r"\midrule",
        f"total & {t['nodes']} & {t['wall_s']:.0f} & {t['cpu_s']:.0f} & {t['peak_rss_mb']:.0f}\\\\",
        r"\bottomrule",
        r"\end{tabular}",
        r"\caption{Compute per stage, summed over nodes, as each node's manifest recorded it "
        f"(first to last node: {t['span_s']:.0f} s; {t['exploratory']} exploratory, "
        f"{t['released']} taken from a release bundle). Measurements: these vary between machines.}}",
        r"\label{tab:resources}",
        r"\end{table}",
    ]
    return "\n".join(lines) + "\n"


def timeline(summary: dict, out: Path, source: str) -> list[str]:
    """One horizontal bar per node, from its start to its end, coloured by stage."""
    from .figures import plt, save

    rows = [r for r in summary["nodes"] if r["started"] and r["ended"]]
    fig, ax = plt.subplots(figsize=(7, 3.2))
    if rows:
        t0 = min(_t(r["started"]) for r in rows)
        stages = list(dict.fromkeys(r["stage"] for r in rows))
        cmap = plt.get_cmap("tab20")
        rows = sorted(rows, key=lambda r: _t(r["started"]))
        for i, r in enumerate(rows):
            start = _t(r["started"]) - t0
            ax.barh(
                i,
                max(_t(r["ended"]) - _t(r["started"]), 0.5),
                left=start,
                height=0.8,
                color=cmap(stages.index(r["stage"]) % 20),
            )
        for s in stages:
            ax.barh(0, 0, color=cmap(stages.index(s) % 20), label=s)
        ax.legend(fontsize=6, ncol=4, loc="upper left")
    ax.set_xlabel("seconds since the first node started")
    ax.set_ylabel("node (by start)")
    ax.set_yticks([])
    return save(fig, out, "fig_timeline", source)
