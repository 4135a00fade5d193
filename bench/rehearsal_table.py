"""Wall time and peak memory per node of a profile's last run, from the store's manifests only,
as a Markdown table (what docs/history/rehearsal-log.md records for the rehearsal profile).

    python bench/rehearsal_table.py [--profile rehearsal] [--store .graftbench/store]

Per node: the node's wall time, the time its stage measured for the work itself (`notes.wall_s`:
the training loop, or the evaluation), and the peak resident memory of the process while it ran
(the engine resets the high-water mark before each in-process node; safetensors maps checkpoints,
so file pages it touched count too). Nothing is re-run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def rows(store: Path, profile: str, results: Path | None = None) -> list[dict]:
    """The profile's nodes (those results/<profile>/artifacts.json names, if it exists)."""
    index = (results or ROOT / "results") / profile / "artifacts.json"
    current = {Path(v).parent.name for v in json.loads(index.read_text()).values()} if index.is_file() else None
    out = []
    for path in sorted((store / "objects").glob("*/manifest.json")):
        m = json.loads(path.read_text())
        if m.get("profile") != profile or (current is not None and path.parent.name not in current):
            continue
        ex = m.get("execution") or {}
        out.append(
            {
                "started": ex.get("started", ""),
                "node": f"{m['stage']}[{m['cell_id']}]" if m.get("cell_id") else m["stage"],
                "wall_s": ex.get("wall_s"),
                "work_s": (ex.get("notes") or {}).get("wall_s"),
                "peak_rss_mb": ex.get("peak_rss_mb"),
            }
        )
    return sorted(out, key=lambda r: r["started"])


def markdown(table: list[dict]) -> str:
    lines = ["| node | wall s | of which train/eval loop s | peak RSS GB |", "|---|---:|---:|---:|"]
    for r in table:
        work = f"{r['work_s']:.0f}" if r["work_s"] is not None else ""
        peak = f"{r['peak_rss_mb'] / 1024:.1f}" if r["peak_rss_mb"] is not None else ""
        lines.append(f"| {r['node']} | {r['wall_s']:.0f} | {work} | {peak} |")
    total = sum(r["wall_s"] or 0 for r in table)
    lines.append(f"| **total** | **{total:.0f}** | | |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="rehearsal")
    ap.add_argument("--store", default=str(ROOT / ".graftbench" / "store"))
    args = ap.parse_args()
    print(markdown(rows(Path(args.store), args.profile)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
