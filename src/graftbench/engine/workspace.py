"""One repository's loaded declarations and its store: pipeline.yaml, a profile, freeze.yaml, the
registries, the DAG's nodes (stages and matrix cells) and which nodes each node reads.

The jobs done on a workspace live in their own modules, which import this one and never the
other way round (nodes.py holds the types they share):
  plan.py        `Planner(ws)`: keys, components, freshness and its reasons, time estimates
  schedule.py    `run(ws, ...)`: `graftbench run`, the ready loop over the DAG, longest path first
  execute.py     one node under its lock: the stage call, its manifest, publishing, refs
  provenance.py  the joined results rows, the run record, the index, a node's history
Loading checks the pipeline, the freeze list, the profile (its schema and `--set`), the
registries and every matrix cell (its axes, the freeze list, the cell schema) together, once:
`status`, `run --dry-run` and `run` meet the same refusal in the same line.

Code outside the engine finds an artifact by the file it holds, never by a stage's name:
`stage_writing("datasets.json")` is the one stage that declares that output in pipeline.yaml,
`stage_collecting("runs.jsonl")` the one whose `collect:` writes that results log.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from . import matrix as mx
from . import registry, schema
from .config import (
    ConfigError,
    Pipeline,
    Profile,
    StageSpec,
    fill,
    load_pipeline,
    load_profile,
    placeholders,
)
from .context import ConfigSlice, Upstream, config_slice
from .freeze import Freeze, check_bindings, load_freeze
from .hashing import sha256_json
from .nodes import Node, load_object
from .store import Manifest, Store, _store_error


def find_root(start: Path | None = None) -> Path:
    here = (start or Path.cwd()).resolve()
    for d in [here, *here.parents]:
        if (d / "pipeline.yaml").is_file():
            return d
    raise ConfigError(
        str(here),
        "",
        "no pipeline.yaml here or in any parent folder",
        "run graftbench inside the repository, or pass --root",
    )


def resolve_profile_path(root: Path, profile: str) -> Path:
    candidate = Path(profile)
    if candidate.suffix in (".yaml", ".yml"):
        path = candidate if candidate.is_absolute() else (Path.cwd() / candidate)
        if not path.is_file():
            raise ConfigError(path, "", "profile file not found", "give a profile name or an existing .yaml file")
        return path
    path = root / "profiles" / f"{profile}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (root / "profiles").glob("*.yaml"))
        raise ConfigError(path, "", f"no profile named '{profile}'", f"profiles are {known}")
    return path


class Workspace:
    """The loaded pipeline, profile and freeze list of one repository, and its artifact store."""

    def __init__(
        self,
        root: Path,
        profile: str = "smoke",
        store_root: Path | None = None,
        exploratory: bool = False,
        results_root: Path | None = None,
        overrides: list[tuple[str, Any]] | None = None,
        quiet: bool = False,
    ):
        self.root = Path(root).resolve()
        self.quiet = quiet or bool(os.environ.get("GRAFTBENCH_QUIET"))  # workers inherit it
        self.pipeline: Pipeline = load_pipeline(self.root / "pipeline.yaml")
        self.freeze: Freeze = load_freeze(self.root / "freeze.yaml")
        self.profile_path = resolve_profile_path(self.root, profile)
        self.overrides = list(overrides or [])
        self.profile: Profile = load_profile(
            self.profile_path, self.pipeline, self.overrides, roots=[self.root / "src", self.root]
        )
        self.deviations = check_bindings(self.freeze, self.profile)
        # profile keys overridden on the command line against a frozen constant: what reads them is exploratory
        self.exploratory_keys = [d["profile_key"] for d in self.deviations if d.get("exploratory")]
        self.freeze_digest = sha256_json(self.freeze.data)
        # a profile that declares `exploratory: <reason>` is outside the freeze list by design
        self.exploratory = exploratory or bool(self.profile.data.get("exploratory"))
        env_store = os.environ.get("GRAFTBENCH_STORE")
        try:
            self.store = Store(store_root or (Path(env_store) if env_store else self.root / ".graftbench" / "store"))
        except OSError as exc:
            raise _store_error(Path(store_root or env_store or ".graftbench/store"), exc) from None
        env_results = os.environ.get("GRAFTBENCH_RESULTS")
        results_root = results_root or (Path(env_results) if env_results else self.root / "results")
        self.results_dir = Path(results_root) / self.profile.name
        self.registries = registry.load(
            self.root,
            self.pipeline.registries,
            self.pipeline.path,
            lambda entry, field: load_object(entry, self.root, field),
        )
        self.nodes: dict[str, list[Node]] = {name: self._expand(spec) for name, spec in self.pipeline.stages.items()}

    # ---- structure ---------------------------------------------------------------------------
    def _expand(self, spec: StageSpec) -> list[Node]:
        if spec.matrix is None:
            for p in spec.params:
                if placeholders(p):
                    raise ConfigError(
                        self.pipeline.path,
                        f"stages.{spec.name}.params",
                        f"'{p}' uses a cell placeholder but the stage has no matrix",
                    )
            return [Node(spec)]
        blocks = self.profile.get(f"matrix.{spec.matrix}")
        cells = mx.expand(blocks, self.freeze, self.profile_path, spec.matrix, self.exploratory)
        for cell, _ in cells:
            for p in spec.params:
                missing = [a for a in placeholders(p) if a not in cell]
                if missing:
                    raise ConfigError(
                        self.pipeline.path,
                        f"stages.{spec.name}.params",
                        f"'{p}' needs axis {missing[0]} but cell {self.cell_id(cell)} has none",
                    )
        model = self._cell_model(spec.matrix)
        return [Node(spec, self._typed_cell(model, spec, cell), self.cell_id(cell), expl) for cell, expl in cells]

    def _cell_model(self, matrix: str):
        """The model pipeline.yaml's `cells:` names for this matrix (None: cells stay mappings)."""
        entry = self.pipeline.cells.get(matrix)
        return load_object(entry, self.root, f"cells.{matrix}") if entry else None

    def _typed_cell(self, model, spec: StageSpec, cell: dict):
        if model is None:
            return cell
        try:
            return schema.parse(schema.validate(cell, model, self.profile_path), model)
        except ConfigError as exc:
            raise ConfigError(
                self.profile_path,
                f"matrix.{spec.matrix}",
                f"cell {self.cell_id(cell)}: {exc.problem}",
                f"give every cell of matrix '{spec.matrix}' the axes {list(model.model_fields)}",
            ) from None

    def cell_id(self, cell: dict) -> str:
        return mx.cell_id(cell, self.freeze.axes)

    def node(self, label: str) -> Node:
        for nodes in self.nodes.values():
            for n in nodes:
                if n.label == label:
                    return n
        raise ConfigError("--only", label, "no such node", "see `graftbench status` for the node labels")

    def upstream(self, node: Node, up: str) -> list[Node]:
        """The nodes of stage `up` this node reads: the upstream cells that agree with this cell
        on every axis both have (so train[suite=s,encoder=e,...] reads features[encoder=e,suite=s]
        and evaluate[c] reads train[c]); a node without a cell, or without shared axes, reads all."""
        ups = self.nodes[up]
        if node.axes is None:
            return ups
        return [
            u for u in ups if u.axes is None or all(u.axes[a] == node.axes[a] for a in set(u.axes) & set(node.axes))
        ]

    def reads(self, node: Node) -> list[Node]:
        """Every node this node reads, over all the stages it needs."""
        return [u for up in node.stage.needs for u in self.upstream(node, up)]

    def upstream_artifacts(self, node: Node, done: dict[str, Manifest]) -> dict[str, list[Upstream]]:
        """What a stage receives as its inputs: {upstream stage: [(cell id, cell, output folder)]}."""
        return {
            up: [Upstream(u.cell_id, u.cell, self.store.out_dir(done[u.label].key)) for u in self.upstream(node, up)]
            for up in node.stage.needs
        }

    # ---- artifacts by what they hold -----------------------------------------------------------
    def stage_writing(self, output: str) -> StageSpec:
        """The one stage whose `outputs` in pipeline.yaml list `output` (e.g. "datasets.json")."""
        return self._one_stage([s for s in self.pipeline.stages.values() if output in s.outputs], "outputs", output)

    def stage_collecting(self, log: str) -> StageSpec:
        """The one stage whose `collect` writes the results log `log` (e.g. "runs.jsonl")."""
        found = [s for s in self.pipeline.stages.values() if any(dest == log for _, dest in s.collected)]
        return self._one_stage(found, "collect", log)

    def _one_stage(self, found: list[StageSpec], field: str, name: str) -> StageSpec:
        if len(found) != 1:
            problem = f"{'no' if not found else len(found)} stages list '{name}' under {field}"
            raise ConfigError(self.pipeline.path, f"stages.*.{field}", problem, f"exactly one stage must write {name}")
        return found[0]

    def artifact_dir(self, stage: str, cell_id: str | None = None) -> Path | None:
        """The output folder this profile last published for a node, or None if there is none."""
        ref = self.store.read_ref(self.profile.name, stage, cell_id)
        return self.store.out_dir(ref["key"]) if ref else None

    def collected_logs(self):
        """(name, path) of every published results log of this profile (the `collect` views)."""
        for spec in self.pipeline.stages.values():
            for _, dest in spec.collected:
                if (self.results_dir / dest).is_file():
                    yield dest, self.results_dir / dest

    def local_workers(self) -> int:
        settings = dict(self.profile.data.get("executor", {}).get("local", {}) or {})
        return int(settings.get("workers") or 1)

    # ---- what a node reads of the declarations ------------------------------------------------
    def resolved_params(self, node: Node) -> dict:
        """Every profile value the node declares, settings included (what the stage reads)."""
        out = {}
        for p in node.stage.params:
            key = fill(p, node.axes)
            out[key] = self.profile.get(key, f"{key} (read by stage '{node.stage.name}')")
        return out

    def config_slice(self, node: Node) -> ConfigSlice:
        """The slice of the profile the node declares (an estimate reads it when there is no schema)."""
        return config_slice(self.profile.typed, self.resolved_params(node), node.stage.name)

    def uses(self, node: Node) -> dict:
        """{registry path: data} of every registry entry section the node declares it reads."""
        out: dict = {}
        for use in node.stage.uses:
            out.update(self.registries.resolve(use, node.axes, f"stages.{node.stage.name}.uses"))
        return out
