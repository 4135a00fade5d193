"""browse: the report to browse, results/<profile>/report.html (docs/browse.md).

Built from what the PDF is built from, and nothing else: each evaluate cell's results row
(run.json) and a few validation windows of its MCAP log, each train cell's loss curve
(train.json), stats.json and the figures the stats stage drew, controls.json, the fetched suites'
index (which suites are synthetic or stand-ins), the input lock (the commits each cell read) and
the paper's printed control gaps (paper/released.yaml). The page's style and script
(src/graftbench/stats/report_page/) are declared files of this stage. Timings, peak memory, hosts,
cache keys and commits are not inputs and are not in the page: it loads them at view time from
last_run.js, which the engine writes beside it after every run.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from graftbench import lock
from graftbench.engine.context import StageContext
from graftbench.engine.errors import ConfigError
from graftbench.records import ResultRow, StatsRecord, check
from graftbench.stats import html_report, released

FIX = "re-run the stage that writes it: `graftbench run {stage} --profile {profile} --force`"


def _json(path: Path, stage: str, profile: str):
    """A JSON input, or one ConfigError naming the file and the command that rewrites it."""
    fix = FIX.format(stage=stage, profile=profile)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(str(path), "", "missing", fix) from None
    except json.JSONDecodeError as exc:
        raise ConfigError(str(path), f"line {exc.lineno}", f"not JSON ({exc.msg})", fix) from None


def _cells(ctx: StageContext) -> list[html_report.CellData]:
    trains = ctx.inputs_by_cell("train")
    cells = []
    for cell_id, folder in ctx.inputs_by_cell("evaluate").items():
        path = folder / "run.json"
        row = check(ResultRow, _json(path, "evaluate", ctx.profile), str(path))
        text = path.read_bytes()
        train = _json(trains[cell_id] / "train.json", "train", ctx.profile) if cell_id in trains else {}
        if not isinstance(train.get("losses"), list):
            raise ConfigError(
                str(trains.get(cell_id, folder) / "train.json"),
                "losses",
                "no loss curve",
                FIX.format(stage="train", profile=ctx.profile),
            )
        try:
            windows, first = html_report.read_windows(folder / "run.mcap")
        except (OSError, KeyError, ValueError) as exc:
            raise ConfigError(
                str(folder / "run.mcap"),
                "/eval/prediction",
                f"unreadable ({exc})",
                FIX.format(stage="evaluate", profile=ctx.profile),
            ) from None
        cells.append(
            html_report.CellData(cell_id, row, hashlib.sha256(text).hexdigest(), train["losses"], windows, first)
        )
    return cells


def run(ctx: StageContext) -> None:
    stats_dir = ctx.input("stats")
    stats = check(StatsRecord, _json(stats_dir / "stats.json", "stats", ctx.profile), str(stats_dir / "stats.json"))
    cells = _cells(ctx)
    if not cells:
        raise ValueError("no evaluate rows: run `graftbench run evaluate` first")
    figures = []
    for name in stats.get("generated") or []:
        if name.endswith(".png") and (stats_dir / "generated" / name).is_file():
            figures.append((name, (stats_dir / "generated" / name).read_bytes()))
    claims = released.load(ctx.root / "paper" / "released.yaml")["claims"]
    page = html_report.build(
        html_report.PageData(
            profile=ctx.profile,
            results=ctx.result_ref("runs.jsonl"),
            stats=stats,
            controls=_json(ctx.input("controls") / "controls.json", "controls", ctx.profile),
            datasets=_json(ctx.input("fetch") / "datasets.json", "fetch", ctx.profile),
            lock=lock.load(ctx.root, ctx.profile),
            printed_gaps={c["id"]: str(c["released"]) for c in claims if c["id"].startswith("sanity.")},
            figures=figures,
            cells=cells,
        )
    )
    (ctx.out / "report.html").write_text(page, encoding="utf-8")
    ctx.log(f"report.html written ({len(page.encode()) // 1024} KiB, {len(cells)} cells, {len(figures)} figures)")
