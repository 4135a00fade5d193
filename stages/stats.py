"""stats: every table, statistic and figure of the report, from the cells' results rows only.

Inputs: each evaluate cell's results row (run.json: the line of results/<profile>/runs.jsonl
without the provenance the engine joins in), the controls gaps, the encoder latencies, each run's
training-loss channel from its MCAP log, and the fetched datasets (re-hashed). Nothing is
recomputed from a model. The study's vocabulary -- the headline encoder pair, the controls'
reference encoder and seed -- comes from freeze.yaml's `study` block. Writes stats.json (all
numbers), generated/*.tex (tables, for the report) and generated/fig_*.{png,pdf} (figures, each
naming the results it came from). Every profile gets the power of its ranking tests at 2-10 seeds
(graftbench.stats.power: simulated from the seed noise of its rows and of the study's printed
table). A profile with a planted encoder order (`stats.calibration`) also gets the calibration
check (graftbench.stats.calibration) and its table.
"""

from __future__ import annotations

import hashlib
import json
from collections import defaultdict

import numpy as np

from graftbench import lock
from graftbench.atomic import write_json_atomic
from graftbench.engine.context import StageContext
from graftbench.graft.encoders import facts
from graftbench.profile_schema import Bootstrap
from graftbench.recipe import mcap_log
from graftbench.records import ResultRow, StatsRecord, check
from graftbench.stats import bootstrap, calibration, coverage, figures, latex, power, released, tables
from graftbench.stats.compare import compare, data_checks, random_weights, released_cells

RANDOM_WEIGHTS_NOTE = (
    "Profile {profile}: the backbones and encoders have random weights (the tiny backbones are "
    "trained briefly on the synthetic suites) and the suites are synthetic. Every number here "
    "exercises the pipeline; the rankings carry no meaning about the encoders."
)
RANDOM_WEIGHTS_CAVEAT = "random weights / synthetic suites"
STANDIN_NOTE = (
    "Profile {profile}: every remote input is a stand-in (docs/rehearsal.md): the released "
    "checkpoints and the encoders at their real sizes with random weights, synthetic episodes under "
    "the LIBERO repository ids. Every number here exercises the paper path at real sizes; the "
    "rankings carry no meaning about the encoders."
)


def _rows(ctx: StageContext) -> tuple[list[tuple[dict, object]], str]:
    """(row, evaluate folder) per evaluate cell, in the order the engine lists them, and the rows'
    text (each cell's run.json line, in that order): what the results digest is computed over."""
    texts = {folder: (folder / "run.json").read_text() for folder in ctx.inputs_by_cell("evaluate").values()}
    rows = [(check(ResultRow, json.loads(text), str(folder / "run.json")), folder) for folder, text in texts.items()]
    return rows, "".join(texts.values())


def _effect_sizes(summary: dict, rows: list[dict], pair: tuple[str, str]) -> dict:
    """The headline pair per (backbone, suite) where both cells have more than one seed."""
    out = {}
    for b, s in sorted({(r["backbone"], r["suite"]) for r in rows}):
        a, d = (b, s, pair[0], "P1"), (b, s, pair[1], "P1")
        if a in summary and d in summary and summary[a]["n"] > 1:
            out[f"{b}/{s}"] = tables.effect_sizes(summary, a, d)
    return out


def _loss_curves(pairs) -> dict:
    """Mean training loss per step over seeds, per (backbone/suite) and encoder, P1 cells."""
    acc = defaultdict(list)
    for row, folder in pairs:
        if row["protocol"] == "P1":
            losses = [m["loss"] for m in mcap_log.read(folder / "run.mcap", "/train/loss")]
            acc[(f"{row['backbone']}/{row['suite']}", row["encoder"])].append(losses)
    curves = defaultdict(dict)
    for (cell, encoder), runs in acc.items():
        length = min(len(r) for r in runs)
        curves[cell][encoder] = np.mean([r[:length] for r in runs], axis=0).tolist()
    return dict(curves)


RELEASED_HEADS_NOTE = (
    "Evaluated from released heads: the trained cells were taken from a release bundle "
    "(\\texttt{graftbench run --heads}), checked by sha256 and key components, not trained in this run."
)


def compute(
    rows: list[dict],
    gaps: dict,
    latency: dict,
    boot: Bootstrap,
    study: dict,
    profile: str,
    source: str,
    released_path,
    random: bool = True,
    note: str | None = None,
) -> dict:
    """`study`: freeze.yaml's study block (headline_pair, controls); `source`: the results' name;
    `released_path`: the repository's paper/released.yaml (a declared file of this stage)."""
    pair = tuple(study["headline_pair"])
    seed = int(study["controls"]["seed"])
    summary = tables.cell_summary(rows)
    printed = released.load(released_path)["values"]
    meta = {
        e: {"params_m": v["params_m"], "latency_ms": v["latency_ms"], "imagenet_top1": facts(e).get("imagenet_top1")}
        for e, v in latency["encoders"].items()
    }
    suites = sorted({r["suite"] for r in rows})
    ranks = {s: tables.rank_correlation(summary, s) for s in suites}
    checked = released.verify(released_path)
    return {
        "profile": profile,
        "study": {"headline_pair": list(pair), "controls": dict(study["controls"])},
        "note": (note or RANDOM_WEIGHTS_NOTE.format(profile=profile)) if random else "",
        "cells": [
            {"backbone": b, "suite": s, "encoder": e, "protocol": p, **c} for (b, s, e, p), c in sorted(summary.items())
        ],
        "directional": {f"{b}/{s}": v for (b, s), v in tables.directional(rows, *pair).items()},
        "rank_correlation": ranks,
        "top1_transfer": {s: tables.top1_transfer(rows, summary, s) for s in suites},
        "effect_sizes": _effect_sizes(summary, rows, pair),
        "confounds": tables.confounds(summary, meta),
        "latency": latency,
        "native_anchor": tables.native_anchor(summary),
        "sanity": gaps,
        "p2": tables.protocol_pairs(rows, "P2", "P1", seed),
        "pooling": {
            head: tables.protocol_pairs(rows, head, "avgpool_ablation", seed) for head in ("attnpool", "perceiver")
        },
        "bootstrap": bootstrap.paired_cell_intervals(rows, boot.resamples, boot.seed, [pair]),
        "seed_sufficiency": tables.seed_sufficiency(summary),
        "released_claims": {
            "pass": sum(r.status == "pass" for r in checked),
            "fail": sum(r.status != "pass" for r in checked),
            "failed": [r.id for r in checked if r.status != "pass"],
        },
        "released_comparison": _comparison(rows, profile, source, RANDOM_WEIGHTS_CAVEAT if random else "", printed),
        # how often the ranking tests would recover a true order at 2-10 seeds, given the seed noise
        # of these rows and of the study's printed table (stats.power; simulated, no training)
        "power": power.power_section(rows, released_cells(printed), boot.seed),
    }


def _comparison(rows: list[dict], profile: str, source: str, caveat: str, values: dict[str, str]) -> dict:
    cmp = compare(rows, values, profile, source=source, caveat=caveat)
    cells = [r for r in cmp if r["id"].startswith("result:")]
    top = [r for r in cmp if r["id"].startswith("top1:")]
    return {
        "compared": sum(r["recomputed"] != "not run" for r in cells),
        "within": sum(r["status"] == "pass" for r in cells),
        "top1_compared": len(top),
        "top1_reproduced": sum(r["status"] == "pass" for r in top),
        "rows": cmp,
    }


def write_tables(stats: dict, out) -> list[str]:
    """generated/: every table, the two notes of the report's first page and numbers.tex (the
    macros the report's text reads); returns the files written."""
    parts = _tables(stats)
    for name, text in parts.items():
        (out / name).write_text(text)
    _write_notes(stats, out)
    _write_numbers(stats, out)
    return sorted(parts) + ["numbers.tex", "profile_note.tex", "coverage_note.tex"]


def _tables(stats: dict) -> dict[str, str]:
    """{file name: LaTeX} of every table the stats give (the calibration section where they have one)."""
    imagenet = {e: facts(e).get("imagenet_top1") for e in stats["latency"]["encoders"]}
    pair = tuple(stats["study"]["headline_pair"])
    controls = stats["study"]["controls"]
    seed = controls["seed"]
    parts = {
        "tab_main.tex": latex.main_table(stats["cells"]),
        "tab_directional.tex": latex.directional_table(stats["directional"], stats["effect_sizes"], pair),
        "tab_rank.tex": latex.rank_table(stats["rank_correlation"], stats["top1_transfer"]),
        "tab_latency.tex": latex.latency_table(stats["latency"], imagenet),
        "tab_confound.tex": latex.confound_table(stats["confounds"], stats["latency"]["device"]),
        "tab_native.tex": latex.native_table(stats["native_anchor"]),
        "tab_sanity.tex": latex.sanity_table(stats["sanity"], controls["encoder"], seed),
        "tab_p2.tex": latex.pairs_table(
            stats["p2"],
            "P2",
            "P1",
            "Rank-8 LoRA inside the encoder (P2) against the " f"frozen encoder (P1), seed {seed}.",
            "tab:gen_p2",
        ),
        "tab_pool_attn.tex": latex.pairs_table(
            stats["pooling"]["attnpool"],
            "attnpool",
            "avgpool_ablation",
            f"Attention pooling against average pooling, seed {seed}.",
            "tab:gen_attnpool",
        ),
        "tab_pool_perceiver.tex": latex.pairs_table(
            stats["pooling"]["perceiver"],
            "perceiver",
            "avgpool_ablation",
            f"Perceiver resampler against average pooling, seed {seed}.",
            "tab:gen_perceiver",
        ),
        "tab_bootstrap.tex": latex.bootstrap_table(stats["bootstrap"]),
        "tab_seeds.tex": latex.seeds_table(stats["seed_sufficiency"]),
        "tab_power.tex": latex.power_table(stats["power"]),
        "tab_verification.tex": latex.verification_table(
            stats["released_claims"],
            stats["released_comparison"],
            {
                "rows": stats["source"]["rows"],
                "exploratory": stats["exploratory"],
                "data_ok": stats.get("data_ok", True),
            },
        ),
    }
    if stats.get("calibration"):
        parts["tab_calibration.tex"] = latex.calibration_section(stats["calibration"])
    return parts


def _write_notes(stats: dict, out) -> None:
    """profile_note.tex (what the profile's numbers are: "Read this first") and coverage_note.tex
    (what the run leaves out); each empty where there is nothing to say."""
    note = stats["note"].replace("_", r"\_")
    if stats.get("from_release"):
        note += (" " if note else "") + RELEASED_HEADS_NOTE
    (out / "profile_note.tex").write_text(
        (r"\noindent\fbox{\parbox{\linewidth}{\textbf{Read this first.} " + note + "}}\n") if note else ""
    )
    left_out = coverage.note(stats["coverage"], latex.esc) if "coverage" in stats else ""
    (out / "coverage_note.tex").write_text(
        (r"\par\medskip\noindent\fbox{\parbox{\linewidth}{\textbf{What this run leaves out.} " + left_out + "}}\n")
        if left_out
        else ""
    )


def _write_numbers(stats: dict, out) -> None:
    """numbers.tex: the run's figures as LaTeX macros."""
    macros = {
        "ReportProfile": stats["profile"],
        "ResultRows": str(stats["source"]["rows"]),
        "ResultsDigest": stats["source"]["sha256"][:12],
        "ClaimsPass": str(stats["released_claims"]["pass"]),
        "ClaimsFail": str(stats["released_claims"]["fail"]),
        "LatencyDevice": latex.esc(stats["latency"]["device"]),
    }
    (out / "numbers.tex").write_text("".join(f"\\newcommand{{\\{k}}}{{{v}}}\n" for k, v in macros.items()))


def run(ctx: StageContext) -> None:
    pairs, rows_text = _rows(ctx)
    rows = [r for r, _ in pairs]
    if not rows:
        raise ValueError("no evaluate rows: run `graftbench run evaluate` first")
    gaps = json.loads((ctx.input("controls") / "controls.json").read_text())["gaps"]
    latency = json.loads((ctx.input("latency") / "latency.json").read_text())
    ref = ctx.result_ref("runs.jsonl")
    datasets = json.loads((ctx.input("fetch") / "datasets.json").read_text())
    standin = any(d.get("standin") for d in datasets.values())  # the rehearsal's stand-ins
    stats = compute(
        rows,
        gaps,
        latency,
        ctx.cfg.stats.bootstrap,
        ctx.freeze["study"],
        ctx.profile,
        ref,
        ctx.root / "paper" / "released.yaml",
        random_weights(ctx.cfg.encoders, ctx.cfg.backbones) or standin,
        STANDIN_NOTE.format(profile=ctx.profile) if standin else None,
    )
    # which registered cells the rows hold: a profile that runs a part of the study (the tour) says
    # on the report's first page what it leaves out, and the command that runs the rest
    stats["coverage"] = coverage.coverage(rows, ctx.freeze, ctx.cfg.stats.rest)
    planted = ctx.cfg.stats.calibration
    if planted:  # the calibration profile: is the order planted by construction recovered?
        stats["calibration"] = calibration.check(rows, planted, ctx.cfg.stats.bootstrap)
    digest = hashlib.sha256(rows_text.encode()).hexdigest()
    stats["data"] = data_checks(ctx.input("fetch") / "datasets.json", ctx.root, lock.load(ctx.root, ctx.profile))
    stats["data_ok"] = all(r["status"] == "pass" for r in stats["data"])
    stats["exploratory"] = ctx.exploratory
    stats["from_release"] = ctx.from_release  # `graftbench run --heads`: the heads were not trained here
    stats["source"] = {
        "results": ref,
        "rows": len(rows),
        "sha256": digest,
        "sha256_of": "the cells' result rows (each evaluate cell's run.json, concatenated in order)",
    }
    gen = ctx.out / "generated"
    gen.mkdir()
    source = f"{ref} ({len(rows)} rows, rows sha256 {digest[:12]})"
    made = write_tables(stats, gen)  # after stats["source"]: numbers.tex names the results log
    made += figures.ranking_bars(stats["cells"], gen, source)
    made += figures.native_vs_best(stats["native_anchor"], gen, source)
    made += figures.latency_scatter(stats["cells"], latency, gen, source)
    made += figures.loss_curves(_loss_curves(pairs), gen, source)
    made += figures.power_curves(stats["power"], gen, source)
    stats["generated"] = made
    write_json_atomic(ctx.out / "stats.json", check(StatsRecord, stats, "stats.json"))
    ctx.log(
        f"{len(rows)} rows -> {len(made)} tables/figures" + (f"  [{stats['note'][:60]}...]" if stats["note"] else "")
    )
