"""paper: the report PDF, built with latexmk from paper/report.tex and the stats stage's output.

The LaTeX sources are copied next to the generated tables and figures in a scratch folder, so
the repository's paper/ folder never holds build products. A failed build raises with the end of
latexmk's log, which names the offending line.
"""

from __future__ import annotations

import os
import shutil
import subprocess

from graftbench.engine.context import StageContext


def run(ctx: StageContext) -> None:
    if shutil.which("latexmk") is None:
        raise RuntimeError("latexmk not found: install TeX Live (scripts/apt-packages.txt lists the Debian packages)")
    build = ctx.scratch / "build"
    if build.exists():
        shutil.rmtree(build)
    build.mkdir(parents=True)
    for tex in sorted((ctx.root / "paper").glob("*.tex")):
        shutil.copy2(tex, build / tex.name)
    stats = ctx.input("stats")
    shutil.copytree(stats / "generated", build / "generated")
    shutil.copytree(ctx.input("resources") / "generated", build / "generated", dirs_exist_ok=True)
    shutil.copy2(stats / "stats.json", build / "stats.json")
    cmd = ["latexmk", "-pdf", "-interaction=nonstopmode", "-halt-on-error", "-file-line-error", "report.tex"]
    # a fixed date (pdfTeX honours SOURCE_DATE_EPOCH for CreationDate, ModDate and the trailer ID), so
    # the same tables and figures always give the same PDF bytes
    env = dict(os.environ, SOURCE_DATE_EPOCH="0", FORCE_SOURCE_DATE="1")
    done = subprocess.run(cmd, cwd=build, capture_output=True, text=True, env=env)
    if done.returncode != 0 or not (build / "report.pdf").is_file():
        log = (build / "report.log").read_text(errors="replace") if (build / "report.log").exists() else done.stdout
        raise RuntimeError("latexmk failed on paper/report.tex:\n" + "\n".join(log.splitlines()[-25:]))
    shutil.copy2(build / "report.pdf", ctx.out / "report.pdf")
    ctx.log(f"report.pdf written ({(ctx.out / 'report.pdf').stat().st_size // 1024} KiB)")
