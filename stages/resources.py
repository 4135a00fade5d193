"""resources: the compute the study took, from the manifests of every node upstream (wall and
CPU seconds, peak memory, device; per stage and in total) and a timeline figure, for the report.

A measurement, like latency: two machines give different bytes. Output: resources.json,
generated/tab_resources.tex, generated/fig_timeline.{png,pdf}.
"""

from __future__ import annotations

from graftbench.atomic import write_json_atomic
from graftbench.engine.context import StageContext
from graftbench.stats import resources


def run(ctx: StageContext) -> None:
    summary = resources.summarise(ctx.history)
    gen = ctx.out / "generated"
    gen.mkdir()
    (gen / "tab_resources.tex").write_text(resources.table(summary))
    resources.timeline(summary, gen, f"manifests of {summary['total']['nodes']} nodes")
    write_json_atomic(ctx.out / "resources.json", summary)
    t = summary["total"]
    ctx.log(f"{t['nodes']} nodes: {t['wall_s']:.0f} s wall, {t['cpu_s']:.0f} s CPU summed")
