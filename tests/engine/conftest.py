"""A toy repository for engine tests: small stages in a package of its own, its own freeze list.

    gen --> square[x=1,2,3] --> total        slow (sleeps; for kill and concurrency tests)

Every stage appends its node name to <repo>/exec.log, so a test can count what really ran.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

PIPELINE = {
    "stages": {
        "gen": {"entry": "toystages.gen:run", "params": ["gen"], "files": ["inputs/*.txt"], "outputs": ["n.txt"]},
        "square": {
            "entry": "toystages.square:run",
            "needs": ["gen"],
            "params": ["square"],
            "matrix": "xs",
            "outputs": ["value.txt"],
        },
        "total": {
            "entry": "toystages.total:run",
            "needs": ["square"],
            "params": ["total"],
            "outputs": ["total.txt"],
            "publish": ["total.txt"],
        },
        "slow": {"entry": "toystages.slow:run", "params": ["slow"], "outputs": ["done.txt"]},
    }
}
# A study of its own, with axes the real one does not have: the engine must know no axis by name.
FREEZE = {
    "axes": {"machine": ["m1"], "dataset": ["d1"], "method": ["e1", "e2"], "trial": [1, 2]},
    "registered_by": "design",
    "default": {"design": "D1"},
    "protocols": {"D1": {}},
}
PROFILE = {
    "name": "toy",
    "gen": {"n": 10},
    "square": {"offset": 0},
    "total": {"scale": 1},
    "slow": {"seconds": 0.0},
    "matrix": {"xs": [{"x": [1, 2, 3]}]},
}

STAGES = {
    "__init__.py": "",
    "common.py": """
        def log(ctx):
            with open(ctx.root / "exec.log", "a") as f:
                f.write((ctx.stage + (f"[{ctx.cell_id}]" if ctx.cell_id else "")) + "\\n")
        """,
    "gen.py": """
        from toystages.common import log

        def run(ctx):
            log(ctx)
            extra = sum(int(p.read_text()) for p in sorted((ctx.root / "inputs").glob("*.txt")))
            (ctx.out / "n.txt").write_text(str(ctx.cfg.gen.n + extra))
        """,
    "square.py": """
        from toystages.common import log

        def run(ctx):
            log(ctx)
            n = int((ctx.input("gen") / "n.txt").read_text())
            x = ctx.cell.get("x", 1)
            (ctx.out / "value.txt").write_text(str(n * x + ctx.cfg.square.offset))
        """,
    "total.py": """
        from toystages.common import log

        def run(ctx):
            log(ctx)
            vals = [int((d / "value.txt").read_text()) for d in ctx.inputs_by_cell("square").values()]
            (ctx.out / "total.txt").write_text(str(sum(vals) * ctx.cfg.total.scale))
            (ctx.out / "exploratory.txt").write_text(str(ctx.exploratory))
        """,
    "slow.py": """
        import time
        from toystages.common import log

        def run(ctx):
            log(ctx)
            (ctx.out / "partial.txt").write_text("half-written")
            time.sleep(ctx.cfg.slow.seconds)
            (ctx.out / "done.txt").write_text("ok")
        """,
}


class ToyRepo:
    def __init__(self, root: Path):
        self.root = root
        self.store = root / "store"

    def write(self, rel: str, text: str) -> None:
        path = self.root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))

    def profile(self) -> dict:
        return yaml.safe_load((self.root / "profiles" / "toy.yaml").read_text())

    def set_profile(self, data: dict) -> None:
        (self.root / "profiles" / "toy.yaml").write_text(yaml.safe_dump(data))

    def set_pipeline(self, data: dict) -> None:
        (self.root / "pipeline.yaml").write_text(yaml.safe_dump(data))

    def ws(self, exploratory: bool = False):
        from graftbench.engine.workspace import Workspace

        return Workspace(self.root, "toy", self.store, exploratory=exploratory, results_root=self.root / "results")

    def run(self, stages=None, exploratory: bool = False, **kw):
        """`graftbench run` on this repository (engine.schedule.run); returns its RunReport."""
        from graftbench.engine import schedule

        return schedule.run(self.ws(exploratory), stages, **kw)

    def plan(self, stages=None):
        from graftbench.engine.plan import Planner

        return Planner(self.ws()).plan(stages)

    def executions(self) -> list[str]:
        log = self.root / "exec.log"
        return log.read_text().split() if log.exists() else []

    def cli(self, *args: str, check: bool = False, **kw) -> subprocess.CompletedProcess:
        env = dict(os.environ, PYTHONPATH=str(self.root))
        profile = [] if "--profile" in args else ["--profile", "toy"]
        cmd = [
            sys.executable,
            "-m",
            "graftbench.cli",
            *args,
            *profile,
            "--store",
            str(self.store),
            "--results",
            str(self.root / "results"),
        ]
        proc = subprocess.run(cmd, cwd=self.root, env=env, capture_output=True, text=True, **kw)
        if check and proc.returncode != 0:
            raise AssertionError(proc.stderr)
        return proc

    def states(self, ws=None) -> dict[str, tuple[str, str]]:
        from graftbench.engine.plan import Planner

        return {r.node.label: (r.state, r.reason) for r in Planner(ws or self.ws()).plan()}


@pytest.fixture
def toy(tmp_path: Path) -> ToyRepo:
    repo = ToyRepo(tmp_path)
    repo.set_pipeline(PIPELINE)
    (tmp_path / "freeze.yaml").write_text(yaml.safe_dump(FREEZE, sort_keys=False))
    (tmp_path / "profiles").mkdir()
    repo.set_profile(PROFILE)
    (tmp_path / "inputs").mkdir()
    repo.write("inputs/a.txt", "1")
    for name, text in STAGES.items():
        repo.write(f"toystages/{name}", text)
    sys.path.insert(0, str(tmp_path))
    yield repo
    sys.path.remove(str(tmp_path))
    for mod in [m for m in sys.modules if m == "toystages" or m.startswith("toystages.")]:
        del sys.modules[mod]
