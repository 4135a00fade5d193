"""The report to browse: one self-contained HTML page (results/<profile>/report.html), built by the
`browse` stage from the same rows, statistics, controls and figures as the PDF (docs/browse.md).

`build(PageData)` returns the page's text. Everything in it is determined by its inputs: the
results rows (each cell's run.json), the training losses (train.json), a few validation windows of
each cell's MCAP log, stats.json and its figures, controls.json, the fetched suites' index, the
input lock and the paper's printed control gaps. The volatile facts -- when the run was, what each
node cost, on which worker, its cache key and commit -- are not in it: the page loads them at view
time from `last_run.js` beside it, which the engine rewrites after every run
(graftbench.engine.lastrun). Without that file the page says so where those facts would be.

No network at view time: the style and the script (stats/report_page/page.css, page.js) are
inlined, the figures are the stats stage's PNGs as data URIs, every other plot is inline SVG
(stats.svg).

One module per part of the page:

    common    the inputs (PageData, CellData, read_windows), anchors, number formats
    results   the results table, the encoder ranking, the figures
    controls  the sanity controls and their pass or fail, the verification
    cells     one section per cell: metrics, plots, provenance, commands
    page      the page: head, caution, navigation, timeline placeholder, the sections in order
"""

from __future__ import annotations

from .common import LAST_RUN, WINDOWS, CellData, PageData, anchor, read_windows
from .page import build

__all__ = ["LAST_RUN", "WINDOWS", "CellData", "PageData", "anchor", "build", "read_windows"]
