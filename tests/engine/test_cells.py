"""pipeline.yaml `cells:`: a matrix's cells typed by a model the engine validates when the profile
loads; the stage reads attributes, while keys, ids and manifests keep the plain mapping."""

from __future__ import annotations

import json

import pytest

from graftbench.engine.errors import ConfigError

from .conftest import PIPELINE

CELL_MODEL = """
    from pydantic import BaseModel, ConfigDict


    class XCell(BaseModel):
        model_config = ConfigDict(extra="forbid", frozen=True)
        x: int
    """
SQUARE = """
    from toystages.cells import XCell
    from toystages.common import log

    def run(ctx):
        log(ctx)
        assert isinstance(ctx.cell, XCell), type(ctx.cell)
        n = int((ctx.input("gen") / "n.txt").read_text())
        (ctx.out / "value.txt").write_text(str(n * ctx.cell.x + ctx.cfg.square.offset))
    """


def _typed(toy):
    toy.write("toystages/cells.py", CELL_MODEL)
    toy.write("toystages/square.py", SQUARE)
    toy.set_pipeline({**PIPELINE, "cells": {"xs": "toystages.cells:XCell"}})


def test_a_typed_cell_reaches_the_stage_and_the_manifest_keeps_the_mapping(toy):
    untyped = {r.node.label: r.key for r in toy.plan()}
    _typed(toy)
    report = toy.run(["total"])
    assert not report.failed and len(report.ran) == 5, report
    ws = toy.ws()
    node = next(n for n in ws.nodes["square"] if n.axes == {"x": 2})
    assert node.cell.x == 2 and node.cell_id == "x=2"
    manifest = ws.store.manifest(ws.store.read_ref("toy", "square", "x=2")["key"])
    assert manifest.cell == {"x": 2}
    assert json.loads((ws.store.object_dir(manifest.key) / "manifest.json").read_text())["cell"] == {"x": 2}
    # the cells' key inputs are the mapping's: only the stage's code changed the keys
    assert {r.node.label for r in toy.plan() if r.key != untyped[r.node.label]} >= {"square[x=2]"}


def test_a_cell_its_model_refuses_is_one_line_naming_the_matrix(toy):
    _typed(toy)
    profile = toy.profile()
    profile["matrix"]["xs"] = [{"x": ["two"]}]
    toy.set_profile(profile)
    with pytest.raises(ConfigError) as err:
        toy.ws()
    assert "matrix.xs" in str(err.value) and "cell x=two" in str(err.value) and "\n" not in str(err.value)
