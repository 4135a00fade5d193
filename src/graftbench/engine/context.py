"""What a stage function receives: its resolved parameters, its inputs and a folder to write into.

A stage reads its configuration through `cfg`, the typed slice of the profile that its `params:`
in pipeline.yaml declare (`ctx.cfg.train.steps`, `ctx.cfg.encoders[name].pretrained_tag`: the
schema's types, defaults filled in); its upstream artifacts through `input` (one folder) or
`inputs_by_cell` (a matrix stage's cells); writes only into `out`, and hands volatile facts
(times, memory, the step a run resumed from) to `note`: they go to the node's manifest, never into
its output files, so the same inputs always give the same output bytes.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TypeVar

from .errors import ConfigError, StageFailed

T = TypeVar("T")


@dataclasses.dataclass(frozen=True)
class Upstream:
    """One upstream artifact a node reads: the upstream node's cell (None for a plain stage) and folder."""

    cell_id: str | None
    cell: Any  # the upstream node's cell model (pipeline.yaml `cells:`), or None
    folder: Path


@dataclasses.dataclass
class StageContext:
    stage: str
    cell: Any  # the matrix cell as pipeline.yaml's `cells:` model types it (`ctx.cell.encoder`), or None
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
    typed: Any = None  # the profile as the schema's model (None for a pipeline without one)

    @property
    def cfg(self) -> ConfigSlice:
        """The typed slice of the profile this stage declares: only its `params:` can be read."""
        return config_slice(self.typed, self.params, self.stage)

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

    def input_cells(self, stage: str) -> dict[str, Any]:
        """{cell id: cell model} of the cells `inputs_by_cell` returns."""
        return {u.cell_id or "": u.cell for u in self._upstream(stage)}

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


class ConfigSlice:
    """A view of the typed profile that serves only the declared dotted keys and what lies under
    them: `ctx.cfg.train.steps` if the stage declares `train` or `train.steps`. A declared value
    comes back as the schema typed it (a model, a tuple, a Literal string); a read outside the
    declaration is one ConfigError naming the param to add, as pipeline.yaml is the one list."""

    __slots__ = ("_declared", "_path", "_stage", "_value")

    def __init__(self, value: Any, declared: frozenset[str], stage: str, path: str = ""):
        self._value, self._declared, self._stage, self._path = value, declared, stage, path

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        return self._child(name)

    def __getitem__(self, key: str) -> Any:
        return self._child(str(key))

    def __repr__(self) -> str:
        return f"ConfigSlice({self._path or 'profile'}: {sorted(self._declared)})"

    def _child(self, part: str) -> Any:
        path = f"{self._path}.{part}" if self._path else part
        covered = any(path == d or path.startswith(d + ".") for d in self._declared)
        if not covered and not any(d.startswith(path + ".") for d in self._declared):
            raise ConfigError(
                "pipeline.yaml",
                f"stages.{self._stage}.params",
                f"stage reads '{path}' but does not declare it",
                f"add '{path}' to its params",
            )
        value = self._value
        found = value.get(part, _NONE) if isinstance(value, dict) else getattr(value, part, _NONE)
        if isinstance(found, dict) and isinstance(value, Fields):
            found = Fields(found)
        if found is _NONE:
            raise ConfigError("profile", path, "no such key in the profile", f"add '{path}', or fix the stage")
        if covered and not isinstance(found, Fields):
            return found
        return ConfigSlice(found, self._declared, self._stage, path)  # (a schema-less mapping: keys checked too)


_NONE = object()


def config_slice(typed: Any, params: dict[str, Any], stage: str) -> ConfigSlice:
    """The declared slice of a profile: of its typed model, or of the resolved params without one."""
    return ConfigSlice(typed if typed is not None else _nest(params), frozenset(params), stage)


def _nest(params: dict[str, Any]) -> Fields:
    """{"a.b": 1} -> Fields({"a": {"b": 1}}): the declared values of a profile without a schema."""
    root: dict = {}
    for dotted, value in params.items():
        node = root
        *parents, last = dotted.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[last] = value
    return Fields(root)


class Fields(dict):
    """A profile without a schema (toy pipelines): its mappings read by attribute as well."""

    def __getattr__(self, name: str) -> Any:
        try:
            value = self[name]
        except KeyError:
            raise AttributeError(name) from None
        return Fields(value) if isinstance(value, dict) and not isinstance(value, Fields) else value
