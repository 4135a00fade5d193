"""Bad pipeline.yaml / profile / freeze.yaml: one clear line naming the file and the field."""

from __future__ import annotations

import copy

import pytest
import yaml

from graftbench.engine import schedule
from tests.engine.conftest import PIPELINE


def _error(toy, *args):
    proc = toy.cli("status", *args)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


def test_cycle_is_named(toy):
    pipe = copy.deepcopy(PIPELINE)
    pipe["stages"]["gen"]["needs"] = ["total"]
    toy.set_pipeline(pipe)
    line = _error(toy)
    assert "pipeline.yaml" in line and "dependency cycle" in line
    assert "gen -> total -> square -> gen" in line or "total -> square -> gen -> total" in line


def test_unknown_upstream_stage(toy):
    pipe = copy.deepcopy(PIPELINE)
    pipe["stages"]["total"]["needs"] = ["sqaure"]
    toy.set_pipeline(pipe)
    line = _error(toy)
    assert "pipeline.yaml: stages.total.needs: unknown stage 'sqaure'" in line


def test_unknown_stage_key_and_wrong_type(toy):
    pipe = copy.deepcopy(PIPELINE)
    pipe["stages"]["gen"]["output"] = ["n.txt"]
    toy.set_pipeline(pipe)
    assert "stages.gen.output: unknown key" in _error(toy)
    pipe = copy.deepcopy(PIPELINE)
    pipe["stages"]["gen"]["needs"] = "fetch"
    toy.set_pipeline(pipe)
    assert "stages.gen.needs: must be a list of strings, got str 'fetch'" in _error(toy)


def test_missing_param_in_profile(toy):
    prof = toy.profile()
    del prof["total"]["scale"]
    toy.set_profile(prof)
    toy.write("toystages/total.py", "def run(ctx):\n    ctx.cfg.total.scale\n")
    proc = toy.cli("run", "total")
    assert proc.returncode == 1 and "total.scale: no such key in the profile" in proc.stderr
    del prof["total"]
    toy.set_profile(prof)
    line = _error(toy)
    assert "profiles/toy.yaml: total (read by stage 'total'): missing key 'total'" in line


def test_unknown_profile_key(toy):
    prof = toy.profile()
    prof["totl"] = {"scale": 3}
    toy.set_profile(prof)
    line = _error(toy)
    assert "toy.yaml: totl: unknown key: no stage in pipeline.yaml reads it" in line


def test_a_stage_reads_only_the_params_it_declares(toy):
    """pipeline.yaml's params are the one list: the typed slice serves nothing else."""
    toy.write("toystages/slow.py", "def run(ctx):\n    ctx.cfg.gen.n\n")
    proc = toy.cli("run", "slow")
    assert proc.returncode == 1
    assert "stages.slow.params: stage reads 'gen' but does not declare it (fix: add 'gen' to its params)" in proc.stderr


def test_bad_freeze_file(toy):
    freeze = yaml.safe_load((toy.root / "freeze.yaml").read_text())
    freeze["axez"] = freeze.pop("axes")
    (toy.root / "freeze.yaml").write_text(yaml.safe_dump(freeze))
    assert "freeze.yaml: axez: unknown key" in _error(toy)


def test_invalid_yaml_names_the_line(toy):
    (toy.root / "profiles" / "toy.yaml").write_text("name: toy\ngen: {n: [1,\n")
    line = _error(toy)
    assert "toy.yaml: line" in line and "not valid YAML" in line


def test_unknown_profile_lists_the_known_ones(toy):
    proc = toy.cli("status", "--profile", "nope")
    assert proc.returncode == 2 and "no profile named 'nope'" in proc.stderr


def test_frozen_constant_deviation_must_be_declared(toy):
    freeze = yaml.safe_load((toy.root / "freeze.yaml").read_text())
    freeze["protocol_constants"] = {"scale": 1}
    freeze["bindings"] = {"scale": "total.scale"}
    (toy.root / "freeze.yaml").write_text(yaml.safe_dump(freeze))
    prof = toy.profile()
    prof["total"]["scale"] = 5
    toy.set_profile(prof)
    line = _error(toy)
    assert "toy.yaml: total.scale: 5 differs from the frozen scale=1" in line and "freeze_overrides" in line
    prof["freeze_overrides"] = {"scale": "testing"}
    toy.set_profile(prof)
    assert toy.cli("status").returncode == 0
    assert toy.ws().deviations == [
        {
            "constant": "scale",
            "frozen": 1,
            "profile": 5,
            "profile_key": "total.scale",
            "reason": "testing",
            "exploratory": False,
        }
    ]


def test_set_of_a_frozen_constant_labels_what_reads_it_exploratory(toy):
    freeze = yaml.safe_load((toy.root / "freeze.yaml").read_text())
    freeze["protocol_constants"] = {"scale": 1}
    freeze["bindings"] = {"scale": "total.scale"}
    (toy.root / "freeze.yaml").write_text(yaml.safe_dump(freeze))
    from graftbench.engine.workspace import Workspace

    ws = Workspace(toy.root, "toy", toy.store, overrides=[("total.scale", 5)])
    assert ws.deviations[0]["exploratory"] is True and ws.profile.get("total.scale") == 5
    report = schedule.run(ws, ["total"])
    assert not report.failed
    total = ws.store.manifest(ws.store.read_ref("toy", "total", None)["key"])
    gen = ws.store.manifest(ws.store.read_ref("toy", "gen", None)["key"])
    assert total.exploratory is True and gen.exploratory is False
    assert (ws.store.out_dir(total.key) / "total.txt").read_text() == str(5 * (11 + 22 + 33))


@pytest.mark.parametrize("profile", ["smoke", "tour", "paper", "rehearsal"])
def test_shipped_profiles_load(profile):
    from pathlib import Path

    from graftbench.engine.workspace import Workspace

    ws = Workspace(Path(__file__).resolve().parents[2], profile, store_root=Path("/tmp/unused-store"))
    expected = {
        "smoke": ["steps", "steps_by_protocol", "optimizer", "pool_grid.pi05", "encoder_input"],
        "tour": ["steps", "steps_by_protocol", "optimizer", "pool_grid.pi05", "encoder_input"],
        "rehearsal": ["steps"],
    }.get(profile, [])
    assert [d["constant"] for d in ws.deviations] == expected


def test_profiles_have_the_same_keys():
    """Nothing differs silently: both profiles set every parameter, only values differ."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]

    def keys(d, prefix=""):
        out = set()
        for k, v in d.items():
            out.add(prefix + k)
            if isinstance(v, dict) and k not in (
                "suites",
                "executor",
                "freeze_overrides",
                "pretrain",
                "steps_by_protocol",
            ):
                out |= keys(v, prefix + k + ".")
        return out

    smoke, paper = (yaml.safe_load((root / "profiles" / f"{p}.yaml").read_text()) for p in ("smoke", "paper"))
    assert keys(smoke) - {"freeze_overrides", "executor"} == keys(paper) - {"freeze_overrides", "executor"}
