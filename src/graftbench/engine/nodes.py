"""The engine's node types, imported by every job module and importing none of them.

  Node        one unit of the DAG: a stage, or one matrix cell of a matrix stage
  RunOptions  how `graftbench run` was asked to run (what a preflight check may need to know)
  RunReport   what a run did with each node (ran, reused, failed, ...)
  load_object a pipeline.yaml `module:name` reference (an estimate, a preflight, a schema)

The cell of a matrix node is the model pipeline.yaml's `cells:` names for its matrix (the
study's axes, typed: `node.cell.encoder`), else a plain mapping (toy pipelines). `cell_data`
gives the mapping either way: what cache keys, cell ids and `--only` read.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .config import StageSpec


@dataclasses.dataclass
class Node:
    stage: StageSpec
    cell: Any = None  # the cell model (pipeline.yaml `cells:`), a mapping without one, or None
    cell_id: str | None = None
    exploratory: bool = False
    # the cell as {axis: value} (None for a plain stage): what the engine matches, keys and names
    axes: dict[str, Any] | None = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.axes = cell_data(self.cell)

    @property
    def label(self) -> str:
        return f"{self.stage.name}[{self.cell_id}]" if self.cell_id else self.stage.name


def cell_data(cell: Any) -> dict[str, Any] | None:
    """{axis: value} of a cell model or mapping (None stays None)."""
    if cell is None:
        return None
    if isinstance(cell, Mapping):
        return dict(cell)
    return cell.model_dump(mode="json")


@dataclasses.dataclass
class RunReport:
    ran: list[str] = dataclasses.field(default_factory=list)
    reused: list[str] = dataclasses.field(default_factory=list)
    skipped: list[str] = dataclasses.field(default_factory=list)
    corrupt: list[str] = dataclasses.field(default_factory=list)
    would_run: list[str] = dataclasses.field(default_factory=list)
    planned: list[str] = dataclasses.field(default_factory=list)
    imported: list[str] = dataclasses.field(default_factory=list)
    failed: dict[str, str] = dataclasses.field(default_factory=dict)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)

    def summary(self) -> str:
        s = f"ran {len(self.ran)}, reused {len(self.reused)}, failed {len(self.failed)}, skipped {len(self.skipped)}"
        if self.would_run:
            s += f", would run {len(self.would_run)}"
        if self.corrupt:
            s += f", recomputed after failed verification {len(self.corrupt)}"
        if self.imported:
            s += f", taken from the release bundle {len(self.imported)}"
        return s


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """What a preflight check is told about the run it guards."""

    executor: str = "local"
    dry_run: bool = False


def load_object(entry: str, root: Path, field: str):
    """`module:name` of pipeline.yaml (an estimate, a preflight check, a registry schema)."""
    from .config import _import_object

    return _import_object(entry, [root / "src", root], root / "pipeline.yaml", field)
