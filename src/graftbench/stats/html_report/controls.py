"""The page's checks: the sanity controls with their pass or fail (the smoke signal on synthetic
suites, the paper's printed gaps on real ones) and what the stats stage verified."""

from __future__ import annotations

from html import escape

from .. import smoke_signal
from .common import PageData, num, pct, verdict

GAPS = (
    ("vision_gap", "zero-image"),
    ("shuffle_gap", "shuffled-image"),
    ("wrapper_gap", "native through the interface"),
)


def section(data: PageData) -> str:
    c = data.controls
    gaps = c.get("gaps") or {}
    head = (
        f"<tr><th>backbone / suite</th><th>{escape(c.get('encoder', ''))} {escape(c.get('reference_protocol', 'P1'))}"
        "</th><th>zero-image</th><th>shuffled-image</th><th>native</th><th>native through interface</th>"
        "<th>vision gap</th><th>shuffle gap</th><th>wrapper gap</th></tr>"
    )
    rows = "".join(
        f"<tr><td>{escape(k)}</td>"
        + "".join(
            f"<td>{num(v.get(p))}</td>"
            for p in (
                c.get("reference_protocol", "P1"),
                "zero_image",
                "shuffled_image",
                "native",
                "native_through_interface",
            )
        )
        + "".join(f"<td>{pct(v.get(g))}</td>" for g, _ in GAPS)
        + "</tr>"
        for k, v in gaps.items()
    )
    suites = {k.split("/")[1] for k in gaps}
    synthetic = bool(suites) and all(data.datasets.get(s, {}).get("kind") == "synthetic" for s in suites)
    signal = _smoke_verdict(data) if synthetic else _printed_verdict(data)
    note = f'<p class="note">{escape(c["note"])}.</p>' if c.get("note") else ""
    return (
        '<section id="controls"><h2>Sanity controls</h2>'
        f"<p>Reference cell: encoder <code>{escape(str(c.get('encoder')))}</code>, seed {escape(str(c.get('seed')))} "
        "(freeze.yaml <code>study.controls</code>). Gaps: control / reference &minus; 1 (vision: zero-image, "
        "shuffle: shuffled-image, against the reference P1 cell; wrapper: the native tower through the "
        "interface against the native policy).</p>"
        f'<table id="controls-table">{head}{rows}</table>{note}{signal}</section>'
    )


def _smoke_verdict(data: PageData) -> str:
    """Synthetic suites: the smoke signal (stats.smoke_signal, as bench/smoke_matrix.py prints it),
    held to the controls this profile runs."""
    ran = {(c.row["backbone"], c.row["suite"], c.row["protocol"]) for c in data.cells}
    found = smoke_signal.checks(data.controls, ran)
    items = []
    for b in found:
        if all(g is None for g in b["gaps"]):
            state = '<span class="badge na">not run</span>'
        else:
            state = '<span class="badge pass">holds</span>' if b["holds"] else '<span class="badge fail">lost</span>'
        checks = "".join(
            f"<li>{verdict(None if ch['value'] is None else ch['ok'])} {escape(ch['what'])}"
            f"{'' if ch['value'] is None else ': ' + pct(ch['value'])}</li>"
            for ch in b["checks"]
        )
        items.append(
            f'<li class="signal" data-holds="{str(b["holds"]).lower()}"><code>{escape(b["backbone"])}</code>: '
            f"{state}<ul>{checks}</ul></li>"
        )
    return (
        '<div id="signal"><h3>The smoke signal</h3><p>On synthetic suites the controls must respond to the image '
        "as the study relies on (docs/smoke-signal.md; <code>graftbench.stats.smoke_signal</code>, the criterion "
        "<code>bench/smoke_matrix.py</code> prints): spatial zero-image and shuffled-image cells clearly worse "
        "than the reference, the object suite's shuffle gap much smaller. A control the profile does not run "
        f"is not asked for.</p><ul>{''.join(items)}</ul></div>"
    )


def _printed_verdict(data: PageData) -> str:
    """Real (or stand-in) suites: each gap next to the one the paper printed. The paper defines no
    threshold for them; a gap passes when it has the sign the paper printed (zero-image and shuffled
    images worse than the encoder where the paper found them worse)."""
    rows = []
    for key, v in (data.controls.get("gaps") or {}).items():
        backbone, suite = key.split("/", 1)
        for gap, what in GAPS:
            printed = data.printed_gaps.get(f"sanity.{backbone}.{suite}.{gap}")
            mine = v.get(gap)
            ok = None if mine is None or printed is None else (mine >= 0) == (float(printed) >= 0)
            rows.append(
                f"<tr><td>{escape(key)}</td><td>{escape(gap.replace('_', ' '))} ({escape(what)})</td>"
                f"<td>{pct(mine)}</td><td>{escape(printed + '%') if printed else '&ndash;'}</td>"
                f"<td>{verdict(ok)}</td></tr>"
            )
    return (
        '<div id="signal"><h3>Against the paper</h3><p>The paper prints these gaps (paper/released.yaml, '
        "Table tab:sanity_controls) and defines no threshold for them: a gap passes here when its sign is "
        "the one the paper printed.</p><table><tr><th>backbone / suite</th><th>gap</th><th>this run</th>"
        f"<th>paper</th><th></th></tr>{''.join(rows)}</table></div>"
    )


def verify(data: PageData) -> str:
    s = data.stats
    claims, cmp = s["released_claims"], s["released_comparison"]
    failed = ", ".join(f"<code>{escape(i)}</code>" for i in claims.get("failed") or [])
    data_rows = "".join(
        f"<tr><td><code>{escape(r['id'])}</code></td><td>{verdict(r['status'] == 'pass')}</td>"
        f"<td>{escape(str(r.get('recomputed', '')))}</td></tr>"
        for r in s.get("data") or []
    )
    caveat = next((r.get("note") for r in cmp.get("rows", []) if r.get("note")), "")
    return (
        '<section id="verify"><h2>Verification</h2><ul>'
        f'<li id="verify-claims">The paper\'s derived claims: <strong>{claims["pass"]} follow</strong> from its '
        f"printed numbers, <strong>{claims['fail']} do not</strong>{(': ' + failed) if failed else ''}.</li>"
        f"<li>This run against the released table: {cmp['within']} of {cmp['compared']} cells compared lie within "
        f"the band, top-1 encoder reproduced on {cmp['top1_reproduced']} of {cmp['top1_compared']} "
        f"backbone-suites{(' (' + escape(caveat) + ')') if caveat else ''}.</li>"
        f"<li>Exploratory: {'yes' if s.get('exploratory') else 'no'}; heads from a release bundle: "
        f"{'yes' if s.get('from_release') else 'no'}.</li></ul>"
        f"<table><tr><th>data check</th><th></th><th>recomputed</th></tr>{data_rows}</table>"
        "<p>These are the checks the <code>stats</code> stage computed. The whole verification (every claim, "
        "every published artifact re-hashed without the memo, the results log against the release and its "
        f"stamps): <code>graftbench verify --profile {escape(data.profile)}</code>.</p></section>"
    )
