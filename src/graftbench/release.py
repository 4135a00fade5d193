"""The model card of a release bundle (`graftbench export`): the README.md a hub model repository
shows, with YAML metadata (library, licence, datasets, base models) and the main table computed
from the bundle's results log. Called by the engine through pipeline.yaml `release.card`.
"""

from __future__ import annotations

import yaml

from .backbones import is_local_variant
from .graft.encoders import ENCODERS
from .stats.compare import random_weights
from .stats.tables import cell_summary


def model_card(rows: list[dict], profile: dict, freeze: dict, index: dict) -> str:
    suites = profile["data"]["suites"]
    backbones = profile["backbones"]
    meta = {
        "library_name": "graftbench",
        "license": "apache-2.0",
        "tags": ["robotics", "lerobot", "vision-language-action", "frozen-backbone-grafting"],
        "datasets": sorted(s["repo_id"] for s in suites.values() if s.get("kind") == "hub"),
        "base_model": sorted(c["variant"] for n, c in backbones.items() if not is_local_variant(n, c.get("variant"))),
    }
    meta = {k: v for k, v in meta.items() if v}
    random = random_weights(profile["encoders"], backbones)
    metric = freeze["study"]["metric"]["primary"]
    lines = [
        "---",
        yaml.safe_dump(meta, sort_keys=False).strip(),
        "---",
        "",
        f"# graftbench release: profile `{index['profile']}`",
        "",
        f"{len(index['nodes'])} artifacts of the stages {', '.join(index['stages'])} (trained heads, and the "
        f"bases trained here, if any), each with its manifest; the results log of {len(rows)} cells; the "
        f"input manifests. Freeze-list digest `{index['freeze_digest'][:12]}`.",
        "",
    ]
    if random:
        lines += [
            "**Random-weight encoders or locally generated backbones: the numbers below test the pipeline; "
            "the ranking they show means nothing about the encoders.**",
            "",
        ]
    lines += [
        "Re-derive every results row from these heads (evaluate, controls, stats, report; no training):",
        "",
        "```sh",
        f"graftbench run --profile {index['profile']} --heads <this folder>",
        "```",
        "",
        f"## Main table: {metric} (mean over seeds, P1)",
        "",
        "| backbone | suite | encoder | mean | seeds |",
        "|---|---|---|---|---|",
    ]
    summary = cell_summary([r for r in rows if r.get("protocol") == "P1"], metric)
    for (b, s, e, _), c in sorted(summary.items()):
        name = ENCODERS[e].display if e in ENCODERS else e
        lines.append(f"| {b} | {s} | {name} | {c['mean']:.4f} | {', '.join(map(str, c['seeds']))} |")
    return "\n".join(lines) + "\n"
