"""Registries as data: a node's key holds the entry sections it declares under `uses:` (and the
code of the entries it uses), nothing else; a stage cannot read what it does not declare."""

from __future__ import annotations

import copy

import pytest
import yaml

from graftbench.engine.errors import ConfigError

from .conftest import PIPELINE

THINGS = {
    "a": {"code": "toystages.maker_a", "model": {"size": 2}, "display": {"name": "Thing A"}},
    "b": {"code": "toystages.maker_b", "model": {"size": 3}, "display": {"name": "Thing B"}},
}
STAGES = {
    "maker_a.py": "def factor():\n    return 1\n",
    "maker_b.py": "def factor():\n    return 1\n",
    "make.py": """
        import importlib

        from graftbench.engine import registry
        from toystages.common import log

        def run(ctx):
            log(ctx)
            thing = ctx.cell["thing"]
            size = registry.section("things", thing, "model")["size"]
            code = importlib.import_module(registry.section("things", thing, "code"))
            (ctx.out / "made.txt").write_text(str(size * code.factor()))
        """,
    "catalog.py": """
        from graftbench.engine import registry
        from toystages.common import log

        def run(ctx):
            log(ctx)
            names = [registry.section("things", t, "display")["name"] for t in registry.names("things")]
            (ctx.out / "catalog.txt").write_text(", ".join(names))
        """,
    "nosy.py": """
        from graftbench.engine import registry

        def run(ctx):
            registry.section("things", "b", "model")  # not its own entry
            (ctx.out / "x.txt").write_text("x")
        """,
}


@pytest.fixture
def things(toy):
    pipeline = copy.deepcopy(PIPELINE)
    pipeline["registries"] = {"things": {"file": "registry/things.yaml"}}
    pipeline["stages"]["make"] = {
        "entry": "toystages.make:run",
        "matrix": "things",
        "uses": ["things.{thing}.model", "things.{thing}.code"],
        "outputs": ["made.txt"],
    }
    pipeline["stages"]["catalog"] = {
        "entry": "toystages.catalog:run",
        "uses": ["things.*.display"],
        "outputs": ["catalog.txt"],
    }
    toy.set_pipeline(pipeline)
    profile = toy.profile()
    profile["matrix"]["things"] = [{"thing": ["a", "b"]}]
    toy.set_profile(profile)
    set_things(toy, THINGS)
    for name, text in STAGES.items():
        toy.write(f"toystages/{name}", text)
    report = toy.run(["make", "catalog"])
    assert not report.failed and len(report.ran) == 3, report
    return toy


def set_things(toy, entries: dict, header: str = "") -> None:
    toy.write("registry/things.yaml", header + yaml.safe_dump(entries, sort_keys=False))


def _states(toy) -> dict[str, tuple[str, str]]:
    return {k: v for k, v in toy.states().items() if k.startswith(("make", "catalog"))}


def test_a_new_entry_re_keys_only_what_reads_every_entry(things):
    entries = copy.deepcopy(THINGS)
    entries["c"] = {"code": "toystages.maker_a", "model": {"size": 5}, "display": {"name": "Thing C"}}
    set_things(things, entries)
    states = _states(things)
    assert states["make[thing=a]"][0] == states["make[thing=b]"][0] == "fresh"
    assert states["catalog"] == ("stale", "registry things.c.display added")


def test_a_display_edit_re_keys_only_what_prints_it(things):
    entries = copy.deepcopy(THINGS)
    entries["a"]["display"]["name"] = "Thing Alpha"
    set_things(things, entries, header="# a comment changes no key\n")
    states = _states(things)
    assert states["make[thing=a]"][0] == "fresh"
    assert states["catalog"] == ("stale", "registry things.a.display.name changed")


def test_a_model_edit_re_keys_that_entrys_cells_only(things):
    entries = copy.deepcopy(THINGS)
    entries["a"]["model"]["size"] = 4
    set_things(things, entries)
    states = _states(things)
    assert states["make[thing=a]"] == ("stale", "registry things.a.model.size changed")
    assert states["make[thing=b]"][0] == states["catalog"][0] == "fresh"
    report = things.run(["make", "catalog"])
    assert report.ran == ["make[thing=a]"]


def test_an_entrys_code_joins_the_keys_of_its_cells_only(things):
    things.write("toystages/maker_b.py", "def factor():\n    return 2\n")
    states = _states(things)
    assert states["make[thing=b]"] == ("stale", "code toystages.maker_b changed")
    assert states["make[thing=a]"][0] == states["catalog"][0] == "fresh"


def test_a_stage_cannot_read_an_entry_it_does_not_declare(things):
    pipeline = yaml.safe_load((things.root / "pipeline.yaml").read_text())
    pipeline["stages"]["nosy"] = {
        "entry": "toystages.nosy:run",
        "matrix": "things",
        "uses": ["things.{thing}.model"],
        "outputs": ["x.txt"],
    }
    things.set_pipeline(pipeline)
    report = things.run(["nosy"], only="thing=a")
    assert "stage reads registry 'things.b.model' but does not declare it" in report.failed["nosy[thing=a]"]
    assert "add 'things.b.model'" in report.failed["nosy[thing=a]"]


def test_an_unknown_entry_or_registry_is_one_line(things):
    profile = things.profile()
    profile["matrix"]["things"] = [{"thing": ["a", "z"]}]
    things.set_profile(profile)
    with pytest.raises(ConfigError, match="no things entry 'z'"):
        things.plan(["make"])
    pipeline = yaml.safe_load((things.root / "pipeline.yaml").read_text())
    pipeline["stages"]["catalog"]["uses"] = ["widgets.*"]
    things.set_pipeline(pipeline)
    with pytest.raises(ConfigError, match="'widgets.\\*' names no registry"):
        things.ws()


def test_entries_are_checked_against_their_schema(toy):
    """A registry with a schema refuses a bad entry in one line: file, entry.field, problem."""
    from graftbench.registry_schema import BackboneEntry  # noqa: F401  (imported by the engine by name)

    pipeline = copy.deepcopy(PIPELINE)
    pipeline["registries"] = {"backbones": {"file": "b.yaml", "schema": "graftbench.registry_schema:BackboneEntry"}}
    toy.set_pipeline(pipeline)
    toy.write("b.yaml", "smolvla: {code: graftbench.backbones.smolvla, display: {nmae: SmolVLA}}\n")
    with pytest.raises(ConfigError) as info:
        toy.ws()
    assert info.value.field == "smolvla.display.nmae" and "did you mean 'name'?" in info.value.problem
