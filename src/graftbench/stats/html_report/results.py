"""The page's tables of results: every evaluated cell's row (sortable and filterable by page.js),
the encoder ranking of stats.json and the figures the stats stage drew."""

from __future__ import annotations

import base64
from html import escape

from .common import PageData, anchor, num, pct

AXES = ("backbone", "suite", "encoder", "protocol", "seed")  # the results table's filters
FIGURE_CAPTIONS = {  # the PDF's captions (paper/report.tex), for the figures stats writes
    "fig_ranking": "Mean validation MSE per encoder for each policy and suite; bars show the sample "
    "standard deviation over seeds.",
    "fig_native_vs_best": "The unmodified policy next to its best grafted encoder.",
    "fig_latency_quality": "Validation MSE against encoder latency (circles: spatial suite, squares: object suite).",
    "fig_loss_curves": "Training loss per optimizer step, averaged over seeds (protocol P1).",
    "fig_power": "Power of the ranking tests against seeds per encoder, per backbone and suite and per "
    "source of the seed noise (simulated from the seed spread; no training).",
}


def table(data: PageData) -> str:
    cols = [
        ("backbone", "backbone", "text"),
        ("suite", "suite", "text"),
        ("encoder", "encoder", "text"),
        ("protocol", "protocol", "text"),
        ("seed", "seed", "number"),
        ("val_mse", "val MSE", "number"),
        ("val_l1", "val L1", "number"),
        ("val_mse_norm", "val MSE (norm.)", "number"),
        ("n_windows", "windows", "number"),
        ("steps", "steps", "number"),
        ("trainable_params", "trainable params", "number"),
    ]
    head = "".join(
        f'<th data-key="{k}" data-type="{t}" scope="col"><button type="button">{escape(label)}</button></th>'
        for k, label, t in cols
    )
    filters = []
    for axis in AXES:
        values = sorted({c.row[axis] for c in data.cells}, key=lambda v: (isinstance(v, str), v))
        options = "".join(f'<option value="{escape(str(v))}">{escape(str(v))}</option>' for v in values)
        filters.append(
            f'<label>{axis} <select name="{axis}" data-axis="{axis}"><option value="">all</option>{options}</select></label>'
        )
    rows = []
    for c in data.cells:
        attrs = " ".join(f'data-{a}="{escape(str(c.row[a]))}"' for a in AXES)
        tds = []
        for k, _, t in cols:
            v = c.row[k]
            shown = escape(str(v)) if t == "text" else num(v)
            tds.append(f'<td data-value="{escape(repr(v) if t == "number" else str(v))}">{shown}</td>')
        tds.append(f'<td><a href="#{anchor(c.cell_id)}">cell</a></td>')
        rows.append(f"<tr {attrs}>{''.join(tds)}</tr>")
    return (
        '<section id="results"><h2>Results</h2>'
        f"<p>One row per evaluated cell (the rows of <code>{escape(data.results)}</code>, without the "
        "provenance the engine joins to them). Click a column to sort; pick values to filter. MSE and L1 in "
        "the dataset's action units on the validation windows; <em>norm.</em> in the policy's normalised units.</p>"
        f'<div id="results-filters" class="filters">{"".join(filters)} '
        '<span id="results-count" aria-live="polite"></span></div>'
        f'<table id="results-table" class="sortable"><thead><tr>{head}<th scope="col">section</th></tr></thead>'
        f"<tbody>{''.join(rows)}</tbody></table></section>"
    )


def ranking(data: PageData) -> str:
    cells = data.stats.get("cells") or []
    rows = "".join(
        f"<tr><td>{escape(c['backbone'])}</td><td>{escape(c['suite'])}</td><td>{escape(c['encoder'])}</td>"
        f"<td>{escape(c['protocol'])}</td><td>{num(c.get('mean'))}</td><td>{num(c.get('std'), 3)}</td>"
        f"<td>{c.get('n')}</td><td>{pct(c.get('delta_vs_best'))}</td></tr>"
        for c in cells
    )
    return (
        '<section id="ranking"><h2>Encoder ranking</h2><p>Mean validation MSE over seeds per cell (stats.json '
        "<code>cells</code>; the PDF's main table), sample std, seeds, and the relative gap to the best "
        "encoder of the same backbone, suite and protocol.</p>"
        "<table><thead><tr><th>backbone</th><th>suite</th><th>encoder</th><th>protocol</th><th>mean MSE</th>"
        f"<th>std</th><th>n</th><th>vs best</th></tr></thead><tbody>{rows}</tbody></table></section>"
    )


def figures(data: PageData) -> str:
    items = []
    for name, png in data.figures:
        stem = name.rsplit(".", 1)[0]
        caption = FIGURE_CAPTIONS.get(stem, stem)
        uri = "data:image/png;base64," + base64.b64encode(png).decode()
        items.append(
            f'<figure id="{escape(stem)}" class="figure"><img src="{uri}" alt="{escape(caption)}">'
            f"<figcaption><code>{escape(name)}</code>: {escape(caption)}</figcaption></figure>"
        )
    if not items:
        items.append("<p>The stats stage wrote no figure.</p>")
    return (
        '<section id="figures"><h2>Figures</h2><p>The figures of the PDF, as the <code>stats</code> stage drew '
        'them (each names the results it came from in its footer).</p><div class="figures">'
        + "".join(items)
        + "</div></section>"
    )
