"""A profile's results next to the released ones, and the stamps of the results used.

  cells      per (backbone, suite, encoder) P1 cell: is the run's seed mean within the released
             seed-noise band, |mean - released mean| <= BAND x released std?
  top1       per (backbone, suite): is the released top-1 encoder also this run's top-1?
  stamps     (`graftbench verify --profile`, on the published log, whose lines carry the engine's
             provenance: commit, describe, dirty, freeze_digest, exploratory) every row at the
             current freeze digest; the commits the rows came from
  data       the fetched data re-hashed against data_hashes/
A smoke run is compared too, and fails the bands: its models are random-weight and its suites
synthetic, so its numbers are not the paper's. The caller says so (`caveat`, from
`random_weights` of the profile), and the rows carry it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from . import released as rel
from .tables import cell_summary, p1_means

if TYPE_CHECKING:
    from ..profile_schema import Backbone, Encoder

BAND = 2.0  # released standard deviations


def released_cells(values: dict[str, str]) -> dict[tuple, dict]:
    out = {}
    for key, text in values.items():
        parts = key.split(".")
        if parts[0] == "main" and len(parts) == 5:
            out.setdefault(tuple(parts[1:4]), {})[parts[4]] = float(text)
    return out


def random_weights(encoders: Mapping[str, Encoder], backbones: Mapping[str, Backbone]) -> bool:
    """From a profile's `encoders` and `backbones`: does any candidate encoder lack pretrained
    weights, or is any backbone a locally generated (random-weight) variant?"""
    from ..backbones import is_local_variant
    from ..registry_schema import NATIVE

    return any(not cfg.pretrained for name, cfg in encoders.items() if name != NATIVE) or any(
        is_local_variant(name, cfg.variant) for name, cfg in backbones.items()
    )


def compare(
    rows: list[dict], values: dict[str, str], profile: str, source: str | None = None, caveat: str | None = None
) -> list[dict]:
    """`source`: the results' name as rows cite it (default results/<profile>/runs.jsonl);
    `caveat`: why the numbers are not expected to match, if they are not (e.g. random weights).
    A caller that knows (the stats stage does, from its params) passes it; left None, it falls back
    to naming every profile but `paper` as not expected to match."""
    summary = cell_summary([r for r in rows if r["protocol"] == "P1"])
    released = released_cells(values)
    caveat = caveat or ""
    note = f"{caveat}, not expected to match" if caveat else ""
    where = source or f"results/{profile}/runs.jsonl"
    out = []
    for (b, s, e), c in sorted(released.items()):
        mine = summary.get((b, s, e, "P1"))
        row = {
            "id": f"result:{b}.{s}.{e}",
            "where": f"{where} vs Table tab:main_results",
            "released": f"{c['mean']:.4f}",
            "tolerance": f"{BAND:g} sd = {BAND * c['std']:.4f}",
            "note": note,
        }
        if mine is None:
            out.append({**row, "recomputed": "not run", "status": "fail"})
            continue
        ok = abs(mine["mean"] - c["mean"]) <= BAND * c["std"]
        out.append({**row, "recomputed": f"{mine['mean']:.4f} (n={mine['n']})", "status": "pass" if ok else "fail"})
    for b, s in sorted({(b, s) for b, s, _ in released}):
        rel_means = {e: c["mean"] for (bb, ss, e), c in released.items() if (bb, ss) == (b, s)}
        top_released = min(rel_means, key=rel_means.get)
        mine = p1_means(summary, b, s)
        top_mine = min(mine, key=mine.get) if mine else "not run"
        out.append(
            {
                "id": f"top1:{b}.{s}",
                "where": "Table tab:main_results (top-1 per backbone-suite)",
                "released": top_released,
                "recomputed": top_mine,
                "tolerance": "same encoder",
                "status": "pass" if top_mine == top_released else "fail",
                "note": ("reproduced" if top_mine == top_released else "not reproduced")
                + (f"; {note}" if note else ""),
            }
        )
    return out


def stamp_checks(rows: list[dict], freeze_digest: str) -> dict:
    """Provenance of the published log's lines (the engine joins it into each run.json row)."""
    describe = sorted({r.get("describe") or str(r.get("commit"))[:10] for r in rows})
    return {
        "rows": len(rows),
        "freeze_ok": sum(r.get("freeze_digest") == freeze_digest for r in rows),
        "commits": len({r.get("commit") for r in rows}),
        "describe": describe,
        "exploratory": sum(bool(r.get("exploratory")) for r in rows),
        "dirty": sum(bool(r.get("dirty")) for r in rows),
    }


def data_checks(datasets_json: Path, root: Path, lock_doc: dict | None = None) -> list[dict]:
    """Re-hash every fetched suite against its committed manifest, or, for a locked hub suite
    without one, against the profile's lock (`lock_doc`, data_hashes/<profile>.lock.json)."""
    from ..data.hashes import DataIntegrityError, verify_against

    datasets = json.loads(datasets_json.read_text())
    out = []
    for suite, d in sorted(datasets.items()):
        locked = (lock_doc or {}).get("inputs", {}).get(d.get("repo_id"))
        if not d.get("manifest") and locked:
            out.append(_lock_check(suite, d, locked, datasets_json.parent / d["folder"]))
            continue
        row = {
            "id": f"data:{suite}",
            "where": d["manifest"],
            "released": d.get("manifest_sha256", "")[:12],
            "tolerance": "exact",
        }
        try:
            verify_against(datasets_json.parent / d["folder"], root / d["manifest"])
            out.append({**row, "recomputed": "all files match", "status": "pass"})
        except (DataIntegrityError, OSError) as exc:
            out.append({**row, "recomputed": str(exc)[:200], "status": "fail"})
    return out


def _lock_check(suite: str, d: dict, locked: dict, folder: Path) -> dict:
    from ..lock import file_digests

    row = {
        "id": f"data:{suite}",
        "where": f"{d['repo_id']}@{locked['revision'][:12]} (lock)",
        "released": locked["revision"][:12],
        "tolerance": "exact",
    }
    actual = file_digests(folder)
    bad = sorted(rel for rel in set(actual) | set(locked["files"]) if actual.get(rel) != locked["files"].get(rel))
    if bad:
        return {**row, "recomputed": f"{len(bad)} file(s) differ from the lock, first {bad[0]}", "status": "fail"}
    return {**row, "recomputed": "all files match", "status": "pass"}


def stamp_rows(rows: list[dict], freeze_digest: str, profile: str) -> list[dict]:
    s = stamp_checks(rows, freeze_digest)
    where = f"results/{profile}/runs.jsonl"
    return [
        {
            "id": "stamps:freeze_digest",
            "where": where,
            "released": freeze_digest[:12],
            "recomputed": f"{s['freeze_ok']}/{s['rows']} rows",
            "tolerance": "all rows",
            "status": "pass" if s["rows"] and s["freeze_ok"] == s["rows"] else "fail",
        },
        {
            "id": "stamps:commit",
            "where": where,
            "released": "one commit",
            "recomputed": f"{s['commits']} commit(s): {', '.join(s['describe'])}"
            + (f"; {s['dirty']} dirty" if s["dirty"] else ""),
            "tolerance": "informational",
            "status": "pass" if s["commits"] == 1 else "fail",
            "note": "rows from several commits: rerun `graftbench run evaluate` to restamp" if s["commits"] > 1 else "",
        },
    ]


def load_rows(path: Path) -> list[dict]:
    """The results log's rows, each a JoinedRow (a bad line is one ConfigError naming it)."""
    from ..records import read_rows

    return read_rows(path)


def released_values(path: Path) -> dict[str, str]:
    return rel.load(path)["values"]
