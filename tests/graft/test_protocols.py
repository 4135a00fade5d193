"""The protocol registry and the profile schema name the same protocols."""

from __future__ import annotations

import typing

from graftbench.engine import registry
from graftbench.profile_schema import ProtocolName
from graftbench.recipe.train import cell_steps


def test_the_schema_knows_every_protocol():
    assert set(typing.get_args(ProtocolName)) == set(registry.names("protocols"))


def test_a_protocol_may_have_its_own_step_budget():
    from types import SimpleNamespace

    train = SimpleNamespace(steps=100, steps_by_protocol={"P2": 25})  # the schema's Train, as read
    assert (cell_steps(train, "P2"), cell_steps(train, "P1")) == (25, 100)
    assert cell_steps(SimpleNamespace(steps=100, steps_by_protocol={}), "P2") == 100
