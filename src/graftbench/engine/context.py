"""What a stage function receives: its resolved parameters, its inputs and a folder to write into.

A stage reads its upstream artifacts through `input` (one folder) or `inputs_by_cell` (a matrix
stage's cells), writes only into `out`, and hands volatile facts (times, memory, the step a run
resumed from) to `note`: they go to the node's manifest, never into its output files, so the same
inputs always give the same output bytes.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TypeVar

from .config import get_path
from .errors import ConfigError, StageFailed

T = TypeVar("T")


@dataclasses.dataclass(frozen=True)
class Upstream:
    """One upstream artifact a node reads: the upstream node's cell (None for a plain stage) and folder."""

    cell_id: str | None
    cell: dict | None
    folder: Path


@dataclasses.dataclass
class StageContext:
    stage: str
    cell: dict | None  # the matrix cell ({"backbone": "smolvla", ...}) or None
    cell_id: str | None
    params: dict[str, Any]  # resolved profile values, by the dotted keys pipeline.yaml lists
    upstream: dict[str, list[Upstream]]  # upstream stage -> the artifacts of it this node reads
    out: Path  # write results here; published only if the stage returns
    profile: str  # the profile's name (for messages; a stage's behaviour follows its params)
    profile_path: Path
    root: Path  # the repository root (pipeline.yaml's folder)
    exploratory: bool
    freeze: dict  # freeze.yaml as read (its `study` block is the study's vocabulary)
    key: str  # this node's cache key (for messages; outputs must not depend on it)
    store_root: Path  # the artifact store (e.g. for rejected downloads kept for inspection)
    scratch: Path | None = None  # survives a killed attempt (checkpoints); deleted once published
    from_release: bool = False  # an upstream node was taken from a release bundle (`run --heads`)
    notes: dict[str, Any] = dataclasses.field(default_factory=dict)
    # with `history: true` in pipeline.yaml: {node, stage, cell_id, exploratory, execution} of every
    # node upstream, as their manifests recorded them (times, memory: measurements, not inputs)
    history: list[dict] = dataclasses.field(default_factory=list)

    # ---- inputs --------------------------------------------------------------------------------
    def input(self, stage: str) -> Path:
        """The output folder of the one artifact of `stage` this node reads."""
        found = self._upstream(stage)
        if len(found) != 1:
            raise StageFailed(
                self.label, f"expects one '{stage}' artifact, has {len(found)}: " f"{[u.cell_id for u in found]}"
            )
        return found[0].folder

    def inputs_by_cell(self, stage: str) -> dict[str, Path]:
        """{cell id: output folder} of every cell of the matrix stage `stage` this node reads."""
        return {u.cell_id or "": u.folder for u in self._upstream(stage)}

    def input_cells(self, stage: str) -> dict[str, dict]:
        """{cell id: cell} of the cells `inputs_by_cell` returns."""
        return {u.cell_id or "": u.cell or {} for u in self._upstream(stage)}

    def _upstream(self, stage: str) -> list[Upstream]:
        if stage not in self.upstream:
            raise ConfigError(
                "pipeline.yaml",
                f"stages.{self.stage}.needs",
                f"stage reads '{stage}' but does not list it",
                f"add '{stage}' to its needs",
            )
        return self.upstream[stage]

    def result_ref(self, name: str) -> str:
        """The published name of a results file, as outputs should cite it: results/<profile>/<name>.

        A logical name, not the folder this run publishes to (`--results` is an execution setting
        and must not change output bytes)."""
        return f"results/{self.profile}/{name}"

    # ---- parameters ----------------------------------------------------------------------------
    def p(self, key: str, expected: type | tuple[type, ...] | None = None) -> Any:
        """A profile value by dotted key, which must lie under one of the stage's declared params."""
        for declared, value in self.params.items():
            if key == declared:
                found = value
                break
            if key.startswith(declared + "."):
                found = get_path(value, key[len(declared) + 1 :], self.profile_path, key)
                break
        else:
            raise ConfigError(
                "pipeline.yaml",
                f"stages.{self.stage}.params",
                f"stage reads '{key}' but does not declare it",
                f"add '{key}' to its params",
            )
        if expected is not None and (
            not isinstance(found, expected) or (isinstance(found, bool) and bool not in _as_tuple(expected))
        ):
            names = "/".join(t.__name__ for t in _as_tuple(expected))
            raise ConfigError(self.profile_path, key, f"must be {names}, got {type(found).__name__} {found!r}")
        return found

    # ---- reporting -----------------------------------------------------------------------------
    @property
    def label(self) -> str:
        return f"{self.stage}[{self.cell_id}]" if self.cell_id else self.stage

    def note(self, **facts: Any) -> None:
        """Volatile facts about this execution (wall time, peak memory, resumed step, device):
        recorded in the manifest and joined into the published results log, not in outputs."""
        self.notes.update(facts)

    def progress(self, iterable: Iterable[T], desc: str, total: int | None = None) -> Iterable[T]:
        from tqdm import tqdm

        return tqdm(iterable, desc=f"{self.stage} {desc}", total=total, leave=False, disable=not sys.stderr.isatty())

    def log(self, message: str) -> None:
        print(f"  [{self.label}] {message}", file=sys.stderr, flush=True)


def _as_tuple(t):
    return t if isinstance(t, tuple) else (t,)
