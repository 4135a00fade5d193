"""What every part of the report page reads: its inputs (`PageData`, one `CellData` per evaluated
cell, the validation windows read from a cell's MCAP log), a cell section's anchor, and how a
number, a gap and a pass or fail are written."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

LAST_RUN = "last_run.js"  # graftbench.engine.lastrun.NAME: the page's sibling
WINDOWS = 3  # validation windows plotted per cell: the first window of each of the first episodes


@dataclasses.dataclass(frozen=True)
class CellData:
    cell_id: str
    row: dict  # the cell's run.json (ResultRow)
    row_sha256: str  # of run.json's bytes: what the page checks last_run.js's evaluate node against
    losses: list[float]  # train.json
    windows: list[dict]  # a few /eval/prediction records of run.mcap
    first_episode: int | None  # the episode `graftbench inspect` shows by default


@dataclasses.dataclass(frozen=True)
class PageData:
    profile: str
    results: str  # results/<profile>/runs.jsonl, as outputs cite it
    stats: dict  # stats.json
    controls: dict  # controls.json
    datasets: dict  # fetch's datasets.json
    lock: dict | None  # data_hashes/<profile>.lock.json, None without remote inputs
    printed_gaps: dict[str, str]  # the paper's control gaps: claim id -> printed value ("+12.77")
    figures: list[tuple[str, bytes]]  # (file name, PNG bytes), in the order stats wrote them
    cells: list[CellData]  # in the engine's order (that of the results log)
    evaluate_stage: str = "evaluate"
    train_stage: str = "train"


def read_windows(path: Path, most: int = WINDOWS) -> tuple[list[dict], int | None]:
    """The first window of each of the first `most` validation episodes in the log, in the order
    the evaluation wrote them (window order: episodes ascending), and the first episode (the one
    `graftbench inspect` shows by default); stops reading once it has them, so a paper-size log
    costs no more than a smoke one."""
    from mcap.reader import make_reader

    picked: dict[int, dict] = {}
    with open(path, "rb") as f:
        for _, _, message in make_reader(f).iter_messages(topics=["/eval/prediction"], log_time_order=False):
            record = json.loads(message.data)
            picked.setdefault(int(record["episode_index"]), record)
            if len(picked) > most:
                break
    windows = list(picked.values())[:most]
    return windows, (min(picked) if picked else None)


def anchor(cell_id: str) -> str:
    return "cell-" + re.sub(r"[^A-Za-z0-9]+", "-", cell_id).strip("-")


def num(v, digits: int = 5) -> str:
    if v is None:
        return "&ndash;"
    if isinstance(v, int):
        return f"{v:,}"
    return f"{v:.{digits}g}" if math.isfinite(v) else str(v)


def pct(v) -> str:
    return "&ndash;" if v is None else f"{v:+.1%}"


def verdict(ok: bool | None) -> str:
    if ok is None:
        return '<span class="badge na">not run</span>'
    return '<span class="badge pass">pass</span>' if ok else '<span class="badge fail">fail</span>'
