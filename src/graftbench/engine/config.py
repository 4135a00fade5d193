"""Loading and validating the three files the engine reads: pipeline.yaml, a profile, freeze.yaml.

Every problem is a ConfigError naming the file and the field, raised before anything runs.
"""

from __future__ import annotations

import dataclasses
import importlib
import re
import sys
from pathlib import Path
from typing import Annotated, Any

import yaml
from pydantic import BaseModel, ConfigDict, Field

from . import schema
from .errors import ConfigError
from .overrides import apply_overrides

_ENTRY = r"^[\w.]+:\w+$"  # "package.module:name"
schema.PATTERN_FORMS[_ENTRY] = "'package.module:name'"


class _File(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class StageModel(_File):
    """One stage of pipeline.yaml (see the file's header for what each field means)."""

    entry: Annotated[str, Field(pattern=_ENTRY)]  # "package.module:function", called with a StageContext
    description: str = ""
    needs: list[str] = []  # upstream stage names
    params: list[str] = []  # dotted profile keys; "{axis}" is replaced by the cell's value
    uses: list[str] = []  # registry entries: "<registry>.<entry|{axis}|*>[.<section>]" (engine/registry.py)
    files: list[str] = []  # globs (repo-relative) whose contents the stage depends on
    outputs: list[str] = []  # files the stage must write into its output folder
    matrix: str | None = None  # name of a cell list under the profile's `matrix:`
    publish: list[str] = []  # outputs copied to results/<profile>/ after each run
    collect: list[str] = []  # "cell_file:results_file": every cell's JSON line, into results/<profile>/
    history: bool = False  # the stage reads the manifests of every node upstream (ctx.history)
    planned: bool = False  # declared but not implemented yet: the run stops before it
    estimate: Annotated[str, Field(pattern=_ENTRY)] | None = None  # "module:function"(cell, params) -> seconds


class SettingModel(_File):
    may_change_bits: bool
    why: str = ""


class RegistryModel(_File):
    file: str  # repo-relative YAML: entry name -> entry
    schema_: Annotated[str, Field(pattern=_ENTRY)] | None = Field(None, alias="schema")  # "module:Model"


class PipelineModel(_File):
    version: int = 1
    stages: Annotated[dict[str, StageModel], Field(min_length=1)]
    settings: dict[str, SettingModel] = {}  # dotted profile key -> {may_change_bits, why}: recorded, never keyed
    stamp_libraries: list[str] = []  # distributions whose versions every manifest records
    profile_schema: Annotated[str, Field(pattern=_ENTRY)] | None = None  # the profile's pydantic model
    # matrix name -> the pydantic model of its cells (`ctx.cell.encoder`); a matrix not named: mappings
    cells: dict[str, Annotated[str, Field(pattern=_ENTRY)]] = {}
    # module (or package) -> why no stage's cache key holds its code, as none holds the engine's
    outside_keys: dict[str, str] = {}
    preflight: list[Annotated[str, Field(pattern=_ENTRY)]] = []  # called with the workspace before a run
    release: dict[str, Any] = {}  # stages: what `export` bundles and `run --heads` takes; card: module:function
    registries: dict[str, RegistryModel] = {}  # registry name -> {file, schema}


PROFILE_ENGINE_KEYS = {
    "name": str,
    "description": str,
    "matrix": dict,
    "freeze_overrides": dict,
    "executor": dict,
    # why every cell of this profile may lie outside freeze.yaml: the profile always runs as
    # `--exploratory` (its cells and all that derives from them labelled so)
    "exploratory": str,
}
_PLACEHOLDER = re.compile(r"\{(\w+)\}")


def _load_yaml(path: Path) -> dict:
    if not path.is_file():
        raise ConfigError(path, "", "file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else ""
        raise ConfigError(path, where, f"not valid YAML: {getattr(exc, 'problem', exc)}") from None
    if not isinstance(data, dict):
        raise ConfigError(path, "", "top level must be a mapping")
    return data


def _type_name(t: type) -> str:
    return {str: "a string", list: "a list", dict: "a mapping", bool: "true/false"}.get(t, t.__name__)


def _check_type(file: Path, field: str, value: Any, expected: type) -> None:
    if not isinstance(value, expected) or (expected is not bool and isinstance(value, bool)):
        raise ConfigError(file, field, f"must be {_type_name(expected)}, got {type(value).__name__} {value!r}")


def get_path(data: dict, dotted: str, file: Path | str = "", field: str = "") -> Any:
    """Value at a dotted key ("train.optimizer.lr"); a missing key is a ConfigError naming it."""
    node: Any = data
    for i, part in enumerate(dotted.split(".")):
        if not isinstance(node, dict) or part not in node:
            have = sorted(node) if isinstance(node, dict) else []
            prefix = ".".join(dotted.split(".")[:i]) or "top level"
            raise ConfigError(
                file, field or dotted, f"missing key '{dotted}' (under {prefix}: {have})", f"add '{dotted}' to {file}"
            )
        node = node[part]
    return node


def has_path(data: dict, dotted: str) -> bool:
    try:
        get_path(data, dotted)
        return True
    except ConfigError:
        return False


@dataclasses.dataclass(frozen=True)
class StageSpec:
    name: str
    entry: str
    description: str = ""
    needs: tuple[str, ...] = ()
    params: tuple[str, ...] = ()
    files: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    matrix: str | None = None
    publish: tuple[str, ...] = ()
    collect: tuple[str, ...] = ()
    history: bool = False
    planned: bool = False
    estimate: str | None = None
    uses: tuple[str, ...] = ()

    @property
    def module(self) -> str:
        return self.entry.split(":", 1)[0]

    @property
    def collected(self) -> list[tuple[str, str]]:
        """[(cell file, results file)] of `collect` ("run.json:runs.jsonl"; "x.json" -> "x.jsonl")."""
        return [tuple(item.split(":", 1)) if ":" in item else (item, item + "l") for item in self.collect]


@dataclasses.dataclass
class Pipeline:
    path: Path
    stages: dict[str, StageSpec]
    settings: dict[str, dict] = dataclasses.field(default_factory=dict)
    stamp_libraries: tuple[str, ...] = ()
    profile_schema: str | None = None
    cells: dict[str, str] = dataclasses.field(default_factory=dict)
    outside_keys: dict[str, str] = dataclasses.field(default_factory=dict)
    release: dict = dataclasses.field(default_factory=dict)
    preflight: tuple[str, ...] = ()
    registries: dict[str, dict] = dataclasses.field(default_factory=dict)

    def order(self) -> list[str]:
        """Stages in dependency order (declaration order breaks ties). Cycles are rejected at load."""
        done: list[str] = []
        seen: set[str] = set()

        def visit(name: str) -> None:
            if name in seen:
                return
            for up in self.stages[name].needs:
                visit(up)
            seen.add(name)
            done.append(name)

        for name in self.stages:
            visit(name)
        return done

    def upstream_closure(self, targets: list[str]) -> list[str]:
        keep: set[str] = set()

        def visit(name: str) -> None:
            if name not in keep:
                keep.add(name)
                for up in self.stages[name].needs:
                    visit(up)

        for t in targets:
            visit(t)
        return [s for s in self.order() if s in keep]

    def downstream_of(self, name: str) -> list[str]:
        out = [name]
        for s in self.order():
            if s not in out and any(u in out for u in self.stages[s].needs):
                out.append(s)
        return out


def load_pipeline(path: Path) -> Pipeline:
    data = schema.parse(schema.validate(_load_yaml(path), PipelineModel, path), PipelineModel)
    stages = {
        name: StageSpec(name=name, **{k: tuple(v) if isinstance(v, list) else v for k, v in spec.model_dump().items()})
        for name, spec in data.stages.items()
    }
    for name, st in stages.items():
        for up in st.needs:
            if up not in stages:
                raise ConfigError(path, f"stages.{name}.needs", f"unknown stage '{up}'", f"stages are {sorted(stages)}")
        for use in st.uses:
            if use.split(".", 1)[0] not in data.registries:
                raise ConfigError(
                    path,
                    f"stages.{name}.uses",
                    f"'{use}' names no registry",
                    f"registries are {sorted(data.registries)}",
                )
    _reject_cycles(path, stages)
    return Pipeline(
        path=path,
        stages=stages,
        settings={k: v.model_dump() for k, v in data.settings.items()},
        stamp_libraries=tuple(data.stamp_libraries),
        profile_schema=data.profile_schema,
        cells=dict(data.cells),
        outside_keys=dict(data.outside_keys),
        release=data.release,
        preflight=tuple(data.preflight),
        registries={k: {"file": v.file, "schema": v.schema_} for k, v in data.registries.items()},
    )


def _reject_cycles(path: Path, stages: dict[str, StageSpec]) -> None:
    state: dict[str, int] = {}  # 1 = on the stack, 2 = done

    def visit(name: str, stack: list[str]) -> None:
        if state.get(name) == 2:
            return
        if state.get(name) == 1:
            cycle = stack[stack.index(name) :] + [name]
            raise ConfigError(
                path,
                f"stages.{name}.needs",
                "dependency cycle " + " -> ".join(cycle),
                "remove one of these 'needs' entries",
            )
        state[name] = 1
        for up in stages[name].needs:
            visit(up, stack + [name])
        state[name] = 2

    for name in stages:
        visit(name, [])


@dataclasses.dataclass
class Profile:
    path: Path
    name: str
    data: dict  # validated, every default filled in (what keys are computed from)
    overrides: dict = dataclasses.field(default_factory=dict)  # dotted key -> value given by --set
    typed: Any = None  # the schema's model of `data` (what a stage's `ctx.cfg` slices)

    def get(self, dotted: str, field: str = "") -> Any:
        return get_path(self.data, dotted, self.path, field)


def load_profile(
    path: Path, pipeline: Pipeline, overrides: list[tuple[str, Any]] | None = None, roots: list[Path] | None = None
) -> Profile:
    data = apply_overrides(_load_yaml(path), overrides)
    typed = None
    if pipeline.profile_schema:
        model = _import_object(pipeline.profile_schema, roots or [], pipeline.path, "profile_schema")
        try:
            data = schema.validate(data, model, path)
            typed = schema.parse(data, model)
        except ConfigError as exc:
            given = [k for k, _ in overrides or () if exc.field == k or exc.field.startswith(k + ".")]
            if given:  # the bad value came from the command line: say so
                raise ConfigError("--set", given[0], exc.problem, exc.fix) from None
            raise
    for key, expected in PROFILE_ENGINE_KEYS.items():
        if data.get(key) is not None:  # the schema fills in null for an optional key left out
            _check_type(path, key, data[key], expected)
    read = {p.split(".", 1)[0] for st in pipeline.stages.values() for p in st.params}
    for key in data:
        if key not in PROFILE_ENGINE_KEYS and key not in read:
            raise ConfigError(
                path,
                key,
                "unknown key: no stage in pipeline.yaml reads it",
                f"remove it, or add it to a stage's params; read keys are {sorted(read)}",
            )
    for name, st in pipeline.stages.items():
        for p in st.params:
            if not _PLACEHOLDER.search(p):
                get_path(data, p, path, f"{p} (read by stage '{name}')")
        if st.matrix is not None:
            blocks = get_path(data, f"matrix.{st.matrix}", path, f"matrix.{st.matrix} (stage '{name}')")
            if not isinstance(blocks, list) or not all(isinstance(b, dict) for b in blocks):
                raise ConfigError(path, f"matrix.{st.matrix}", "must be a list of mappings (axis -> values)")
    for key in pipeline.settings:
        if not has_path(data, key):
            raise ConfigError(pipeline.path, f"settings.{key}", f"not a key of profile {path.name}")
    return Profile(
        path=path, name=str(data.get("name", path.stem)), data=data, overrides=dict(overrides or ()), typed=typed
    )


def _import_object(entry: str, roots: list[Path], file: Path, field: str):
    """`package.module:name` imported with the repository's own folders first on sys.path."""
    module, _, name = entry.partition(":")
    for root in reversed(roots):
        if str(root) not in sys.path:
            sys.path.insert(0, str(root))
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(file, field, f"cannot load '{entry}': {exc}", "give 'package.module:name'") from None


def placeholders(key: str) -> list[str]:
    return _PLACEHOLDER.findall(key)


def fill(key: str, cell: dict | None) -> str:
    return _PLACEHOLDER.sub(lambda m: str((cell or {})[m.group(1)]), key)
