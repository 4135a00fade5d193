"""One section per evaluated cell: its metrics, training loss, predicted against true actions on a
few validation windows, provenance (the volatile rows page.js fills from last_run.js) and the
commands that re-run it and open its recording."""

from __future__ import annotations

import json
from html import escape

from .. import svg
from .common import LAST_RUN, CellData, PageData, anchor, num

LOSS_POINTS = 300  # a loss curve is thinned to this many points


def section(data: PageData) -> str:
    return '<section id="cells"><h2>Cells</h2>' + "".join(_cell(data, c) for c in data.cells) + "</section>"


def _cell(data: PageData, c: CellData) -> str:
    r = c.row
    facts = [
        ("val MSE / L1", f"{num(r['val_mse'])} / {num(r['val_l1'])}"),
        ("normalised MSE / L1", f"{num(r['val_mse_norm'])} / {num(r['val_l1_norm'])}"),
        ("validation windows", f"{r['n_windows']:,} ({len(r.get('per_episode') or {})} episodes)"),
        ("training steps", f"{r['steps']:,}"),
        ("trainable parameters", f"{r['trainable_params']:,}"),
        ("token grid", escape(str(r.get("token_grid")))),
        ("compute dtype", escape(str(r.get("compute_dtype")))),
    ]
    dl = "".join(f"<dt>{k}</dt><dd>{v}</dd>" for k, v in facts)
    idx, losses = svg.thin(list(c.losses), LOSS_POINTS)
    loss = svg.line_plot(
        [{"x": [i + 1 for i in idx], "y": losses, "colour": svg.PALETTE[0], "label": "training loss"}],
        xlabel="step",
        ylabel="loss",
        title=f"training loss of {c.cell_id}",
        css_class="plot loss",
    )
    windows = "".join(_window_plot(w) for w in c.windows) or "<p>No validation predictions in the log.</p>"
    dims = len(c.windows[0]["pred"][0]) if c.windows and c.windows[0]["pred"] else 0
    legend = "".join(
        f'<span class="dim"><i style="background:{svg.PALETTE[d % len(svg.PALETTE)]}"></i>{d}</span>'
        for d in range(dims)
    )
    return (
        f'<section class="cell" id="{anchor(c.cell_id)}" data-cell="{escape(c.cell_id)}">'
        f'<h3>{escape(c.cell_id)}</h3><dl class="facts">{dl}</dl>'
        f'<div class="plots"><div><h4>Training loss</h4>{loss}</div></div>'
        f"<h4>Predicted (solid) against true (dashed) actions, one line per action dimension</h4>"
        f'<p class="legend">dimension: {legend}; the first window of each of the first {len(c.windows)} validation '
        "episodes, in the dataset's action units, padded steps left out.</p>"
        f'<div class="plots windows">{windows}</div>'
        f"{_provenance(data, c)}{_commands(data, c)}</section>"
    )


def _window_plot(w: dict) -> str:
    pred, gt, pad = w["pred"], w["gt"], w.get("is_pad") or [False] * len(w["pred"])
    series = []
    for d in range(len(pred[0]) if pred else 0):
        colour = svg.PALETTE[d % len(svg.PALETTE)]
        keep = [not p for p in pad]
        series.append(
            {
                "y": [row[d] if k else None for row, k in zip(pred, keep, strict=True)],
                "colour": colour,
                "label": f"dimension {d}, predicted",
            }
        )
        series.append(
            {
                "y": [row[d] if k else None for row, k in zip(gt, keep, strict=True)],
                "colour": colour,
                "dash": True,
                "label": f"dimension {d}, true",
            }
        )
    title = f"window {w['window']} (episode {w['episode_index']}, frame {w['frame_index']})"
    return (
        f"<div><h5>{escape(title)}</h5>"
        + svg.line_plot(
            series,
            width=320,
            height=190,
            xlabel="step of the chunk",
            ylabel="action",
            title=title,
            css_class="plot window",
        )
        + "</div>"
    )


def _locked(data: PageData, row: dict) -> list[tuple[str, str]]:
    """The lock entries this cell reads: its backbone (and what that loads in turn), its encoder's
    weights and its suite's dataset, each at its locked commit."""
    if not data.lock:
        return [
            (
                "locked inputs",
                "none: this profile has no remote inputs (models and data are generated or " "shipped here)",
            )
        ]
    roles = {f"backbones.{row['backbone']}", f"encoders.{row['encoder']}", f"data.suites.{row['suite']}"}
    out = []
    for repo, entry in sorted((data.lock.get("inputs") or {}).items()):
        if str(entry.get("role", "")).split(" ")[0] in roles:
            standin = " (stand-in)" if entry.get("standin") else ""
            out.append(
                (
                    escape(str(entry.get("role"))),
                    f"<code>{escape(repo)}</code> @ <code>" f"{escape(str(entry.get('revision')))}</code>{standin}",
                )
            )
    return out or [("locked inputs", "none of the lock's entries is read by this cell")]


VOLATILE = (  # (label, node: evaluate|train, fact) filled in from last_run.js by page.js
    ("evaluate cache key", "evaluate", "key"),
    ("train cache key", "train", "key"),
    ("commit", "evaluate", "commit"),
    ("freeze digest", "evaluate", "freeze_digest"),
    ("in the last run", "evaluate", "outcome"),
    ("training: wall / CPU, peak memory", "train", "cost"),
    ("evaluation: wall / CPU, peak memory", "evaluate", "cost"),
    ("device, host", "evaluate", "where"),
)


def _provenance(data: PageData, c: CellData) -> str:
    r = c.row
    weights = (
        "the backbone's own tower"
        if r.get("pretrained_tag") is None
        else f"<code>{escape(str(r['pretrained_tag']))}</code> ({escape(str(r.get('hf_hub_id')))}; "
        + ("pretrained weights" if r.get("encoder_pretrained") else "random weights")
        + ")"
    )
    rows = [
        ("encoder weights", weights),
        ("backbone settings", "<code>" + escape(json.dumps(r.get("backbone_settings"), sort_keys=True)) + "</code>"),
        *_locked(data, r),
        (
            "run.json sha256",
            f"<code>{c.row_sha256[:16]}</code> "
            f'<span class="match" id="{anchor(c.cell_id)}-match">(not checked: no {LAST_RUN})</span>',
        ),
    ]
    stage = {"evaluate": data.evaluate_stage, "train": data.train_stage}
    volatile = "".join(
        f'<tr class="volatile"><th>{escape(label)}</th><td data-node="{escape(stage[node])}[{escape(c.cell_id)}]" '
        f'data-fact="{fact}">no {LAST_RUN}</td></tr>'
        for label, node, fact in VOLATILE
    )
    fixed = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows)
    return (
        f'<h4>Provenance</h4><table class="prov">{fixed}{volatile}</table>'
        f'<p class="note">Shaded rows: from the node manifests, through <code>{LAST_RUN}</code> (the last run that '
        "considered this cell; a cached node shows what it cost when it was computed).</p>"
    )


def _commands(data: PageData, c: CellData) -> str:
    p, cid = data.profile, c.cell_id
    rrd = f"results/{p}/inspect/{cid.replace(',', '_').replace('=', '-')}_ep{c.first_episode}.rrd"
    return (
        '<h4>Commands</h4><pre class="commands">'
        f"# re-run this cell's evaluation (add train before evaluate to retrain it too)\n"
        f"graftbench run {escape(data.evaluate_stage)} --profile {escape(p)} --only '{escape(cid)}' --force\n"
        f"# its Rerun recording (validation episode {c.first_episode}, the first), then open it\n"
        f"graftbench inspect '{escape(cid)}' --profile {escape(p)}\n"
        f"rerun {escape(rrd)}</pre>"
    )
