"""The page itself: the <head> with the inlined style, the caution boxed first, the navigation, the
timeline's placeholder (page.js fills it from last_run.js), the sections in their order and the
script with the page's own data."""

from __future__ import annotations

import json
import re
from html import escape
from pathlib import Path

from . import cells, controls, results
from .common import LAST_RUN, PageData, anchor

ASSETS = Path(__file__).resolve().parents[1] / "report_page"  # graftbench/stats/report_page
RELEASED_HEADS_NOTE = (  # stages/stats.py RELEASED_HEADS_NOTE, without its LaTeX
    "Evaluated from released heads: the trained cells were taken from a release bundle "
    "(graftbench run --heads), checked by sha256 and key components, not trained in this run."
)


def build(data: PageData) -> str:
    """The whole page."""
    style = (ASSETS / "page.css").read_text(encoding="utf-8")
    script = (ASSETS / "page.js").read_text(encoding="utf-8")
    body = [
        _header(data),
        _nav(data),
        results.table(data),
        results.ranking(data),
        results.figures(data),
        controls.section(data),
        controls.verify(data),
        _timeline(),
        cells.section(data),
    ]
    page_data = {
        "profile": data.profile,
        "last_run": LAST_RUN,
        "cells": [
            {
                "cell_id": c.cell_id,
                "anchor": anchor(c.cell_id),
                "evaluate": f"{data.evaluate_stage}[{c.cell_id}]",
                "train": f"{data.train_stage}[{c.cell_id}]",
                "run_json_sha256": c.row_sha256,
            }
            for c in data.cells
        ],
    }
    blob = json.dumps(page_data, sort_keys=True).replace("</", "<\\/")
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>graftbench report: {escape(data.profile)}</title>\n"
        f"<style>\n{style}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + f'\n<script type="application/json" id="page-data">{blob}</script>\n'
        + f'<script src="{LAST_RUN}"></script>\n'
        + f"<script>\n{script}</script>\n</body>\n</html>\n"
    )


def _caution(stats: dict) -> str:
    """What the PDF prints boxed on its first page (stats' note, and the released-heads note)."""
    note = stats.get("note") or ""
    if stats.get("from_release"):
        note += (" " if note else "") + RELEASED_HEADS_NOTE
    return note


def _header(data: PageData) -> str:
    s, src = data.stats, data.stats["source"]
    parts = [
        f"<header><h1>graftbench report: profile <code>{escape(data.profile)}</code></h1>",
        f'<p class="source">Built from the {src["rows"]} rows of <code>{escape(src["results"])}</code> '
        f"(sha256 <code>{escape(src['sha256'][:12])}</code> of the cells' result rows), the statistics "
        "and figures of the <code>stats</code> stage and the controls: the same inputs as "
        f"<code>report.pdf</code>. The run's timeline and each node's timings come from "
        f"<code>{LAST_RUN}</code> beside this page.</p></header>",
    ]
    note = _caution(s)
    if note:
        parts.append(
            f'<div id="caution" class="caution" role="note"><strong>Read this first.</strong> {escape(note)}</div>'
        )
    if s.get("exploratory"):
        parts.append(
            '<div class="caution exploratory" role="note"><strong>Exploratory.</strong> These results come '
            "from cells or settings outside the freeze list (<code>--exploratory</code>).</div>"
        )
    left_out = _coverage_note(s.get("coverage"))
    if left_out:
        parts.append(f'<div id="coverage" class="coverage"><strong>What this run leaves out.</strong> {left_out}</div>')
    return "\n".join(parts)


def _coverage_note(cov: dict | None) -> str:
    if not cov:
        return ""
    from ..coverage import note

    text = note(cov, escape)
    return re.sub(r"\\texttt\{(.*?)\}", r"<code>\1</code>", text)


def _nav(data: PageData) -> str:
    links = [
        ("results", "Results"),
        ("ranking", "Ranking"),
        ("figures", "Figures"),
        ("controls", "Controls"),
        ("verify", "Verify"),
        ("timeline", "Timeline"),
        ("cells", f"Cells ({len(data.cells)})"),
    ]
    return "<nav>" + " ".join(f'<a href="#{k}">{v}</a>' for k, v in links) + "</nav>"


def _timeline() -> str:
    return (
        '<section id="timeline"><h2>The run\'s timeline</h2>'
        f'<div id="timeline-body"><p class="missing">No <code>{LAST_RUN}</code> beside this page: the run\'s '
        "timeline, and each cell's timings, peak memory, cache key and commit, are written there by the engine "
        "after every <code>graftbench run</code> (they are measurements, not results, so no stage output holds "
        "them). Run the profile again (a no-op run rewrites it) and reload.</p></div></section>"
    )
