"""The plan: one cache key per node (stage or matrix cell), and its standing against the store.

A node's key is the sha256 of its *components*:
  params   the resolved profile values it declares (canonical JSON), less the execution settings
           pipeline.yaml lists under `settings` (threads, checkpoint interval): those are recorded
           in the manifest, never in a key
  registry the registry entry sections it declares under `uses` (their data)
  files    sha256 of each declared file
  code     digest of the normalised syntax tree of each module its entry point imports,
           transitively, and of each used registry entry's `code` module
  inputs   the output digest of each upstream artifact (content, not key: an upstream re-run that
           reproduces the same bytes leaves downstream fresh)
  freeze   the digest of freeze.yaml, and whether the node is exploratory
The components are kept in the manifest, so `status` can say which of them changed.

Plan, then run (DVC's model): `assess` is the one check of a node against the store (fresh,
stale and why, missing, corrupt); `plan` (for `status`) and the scheduler (`run` and its
`--dry-run`) both call it, stage by stage, since a node's key depends on what its upstream nodes
produced. `estimates` guesses each node's seconds for the progress line and the scheduler.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Iterable
from typing import TYPE_CHECKING

from . import matrix as mx
from . import speed
from .config import ConfigError
from .errors import StoreError
from .hashing import code_digests, glob_files, sha256_json
from .nodes import load_object
from .progress import Progress
from .store import Manifest, manifest_inputs_digest

if TYPE_CHECKING:
    from .config import StageSpec
    from .nodes import Node
    from .workspace import Workspace

FRESH, STALE, MISSING, CORRUPT = "fresh", "stale", "missing", "corrupt"


@dataclasses.dataclass
class PlanEntry:
    """One node's standing against the store: what `status` prints and `run` acts on."""

    node: Node
    state: str
    reason: str = ""
    key: str | None = None
    components: dict | None = None
    settings: dict = dataclasses.field(default_factory=dict)


class Planner:
    """Keys and freshness of a workspace's nodes; caches code digests for the workspace's life."""

    def __init__(self, ws: Workspace):
        self.ws = ws
        self._code: dict[str, dict] = {}
        # of the nodes `estimates` expects, from their stages' estimate functions: {label: cores a
        # node occupies while it runs} (its threads, its child processes; 1 without one), and
        # {label: {key: seconds}} of what a worker process does once for the first node needing it
        self.demand: dict[str, float] = {}
        self.once: dict[str, dict[str, float]] = {}

    # ---- what a key covers -------------------------------------------------------------------
    def code(self, spec: StageSpec) -> dict:
        """{module: digest} of a stage's entry module and what it imports."""
        if spec.name not in self._code:
            self._code[spec.name] = self._module_code(spec.module)
            if not self._code[spec.name]:
                raise ConfigError(
                    self.ws.pipeline.path,
                    f"stages.{spec.name}.entry",
                    f"module '{spec.module}' not found under src/ or the repository root",
                )
        return self._code[spec.name]

    def _module_code(self, module: str) -> dict:
        key = f"module:{module}"
        if key not in self._code:
            roots, outside = [self.ws.root / "src", self.ws.root], tuple(self.ws.pipeline.outside_keys)
            self._code[key] = code_digests(module, roots, self.ws.store.memo, outside)
        return self._code[key]

    def node_code(self, node: Node, used: dict | None = None) -> dict:
        """The stage's code, plus the closure of each used registry entry's `code` module (a
        backbone's folder joins the keys of its own cells only)."""
        code = dict(self.code(node.stage))
        for module in self.ws.registries.code_modules(list(used if used is not None else self.ws.uses(node))):
            found = self._module_code(module)
            if not found:
                raise ConfigError(
                    self.ws.pipeline.path, f"stages.{node.stage.name}.uses", f"entry code '{module}' not found"
                )
            code.update(found)
        return dict(sorted(code.items()))

    def split_settings(self, params: dict) -> tuple[dict, dict]:
        return split_settings(self.ws.pipeline.settings, params)

    # ---- the key -----------------------------------------------------------------------------
    def _inputs(self, node: Node, done: dict[str, Manifest]) -> tuple[dict | None, str, bool, bool]:
        """(upstream digests, "", exploratory, from_release) of a node, or (None, why, ...) when
        an upstream artifact is not available."""
        inputs: dict = {}
        exploratory, from_release = node.exploratory, False
        for up in node.stage.needs:
            ups = self.ws.upstream(node, up)
            missing = [u.label for u in ups if u.label not in done]
            if missing:
                more = f" (+{len(missing) - 1} more)" if len(missing) > 1 else ""
                return None, f"upstream {missing[0]} is not fresh{more}", False, False
            digests = {u.cell_id or "_": manifest_inputs_digest(done[u.label]) for u in ups}
            inputs[up] = digests["_"] if list(digests) == ["_"] else digests
            exploratory = exploratory or any(done[u.label].exploratory for u in ups)
            from_release = from_release or any(_from_release(done[u.label]) for u in ups)
        return inputs, "", exploratory, from_release

    def components(self, node: Node, done: dict[str, Manifest]) -> tuple[dict | None, str, dict]:
        """(key components, "", settings) of a node, or (None, why, {}) when an upstream artifact is
        not available."""
        ws = self.ws
        inputs, why, exploratory, from_release = self._inputs(node, done)
        if inputs is None:
            return None, why, {}
        params, settings = self.split_settings(self.ws.resolved_params(node))
        used = self.ws.uses(node)
        if any(k == e or k.startswith(e + ".") or e.startswith(k + ".") for k in params for e in ws.exploratory_keys):
            exploratory = True
        files = {
            f.relative_to(ws.root).as_posix(): ws.store.memo.digest(f)
            # "{profile}" in a glob: this profile's own file (data_hashes/{profile}.lock.json)
            for f in glob_files(ws.root, [g.replace("{profile}", ws.profile.name) for g in node.stage.files])
        }
        comps = {
            "stage": node.stage.name,
            "cell": node.axes,
            "params": params,
            "registry": used,
            "files": files,
            "code": self.node_code(node, used),
            "inputs": inputs,
            "freeze": ws.freeze_digest,
            "exploratory": exploratory,
        }
        if from_release:  # downstream of a node taken from a release bundle: its own artifact
            comps["from_release"] = True
        return comps, "", settings

    # ---- freshness ---------------------------------------------------------------------------
    def assess(self, node: Node, done: dict[str, Manifest]) -> PlanEntry:
        """The one freshness check: compute the node's key and compare it with the store.

        A fresh node's manifest is added to `done`, which is what its downstream nodes' keys read."""
        store = self.ws.store
        comps, why, settings = self.components(node, done)
        ref = store.read_ref(self.ws.profile.name, node.stage.name, node.cell_id)
        if comps is None:
            return PlanEntry(node, STALE if ref else MISSING, why)
        key = sha256_json(comps)
        entry = PlanEntry(node, MISSING, "", key, comps, settings)
        manifest = store.manifest(key)
        if manifest is not None:
            ok, detail = store.verify(key)
            if ok:
                done[node.label] = manifest
                entry.state = FRESH
            else:
                entry.state, entry.reason = CORRUPT, f"artifact {key[:12]} fails verification: {detail}"
            return entry
        old = self.previous(node)
        if old is None:
            entry.reason = "never run" if not ref else "previous artifact is gone"
            return entry
        entry.state = STALE
        entry.reason = "; ".join(explain(old.components, comps)) or "key changed"
        return entry

    def previous(self, node: Node) -> Manifest | None:
        """The manifest this profile last published for the node, if it is still readable."""
        ref = self.ws.store.read_ref(self.ws.profile.name, node.stage.name, node.cell_id)
        try:
            return self.ws.store.manifest(ref["key"]) if ref else None
        except StoreError:
            return None  # the previous artifact was written by another format: just recompute

    def plan(self, stages: Iterable[str] | None = None) -> list[PlanEntry]:
        ws = self.ws
        names = ws.pipeline.upstream_closure(list(stages)) if stages else ws.pipeline.order()
        done: dict[str, Manifest] = {}
        return [self.assess(node, done) for name in names for node in ws.nodes[name]]

    def fresh_upstream(self, stage: str) -> dict[str, Manifest]:
        """The fresh artifacts of every stage above `stage`, as `assess` finds them (for a worker)."""
        done: dict[str, Manifest] = {}
        for name in self.ws.pipeline.upstream_closure([stage]):
            if name != stage:
                for n in self.ws.nodes[name]:
                    self.assess(n, done)
        return done

    # ---- time --------------------------------------------------------------------------------
    def estimates(self, names: list[str], only_sel, forced: set[str]) -> dict[str, float]:
        """{label: expected seconds} of the nodes this run is expected to compute, for the progress
        line and the scheduler: the node's own previous run, else its stage's median in the store,
        else the stage's own estimate (pipeline.yaml `estimate`), else a default. Keys are not
        computed here: a no-op run must stay cheap, so "expected to compute" is a guess from the
        node's last manifest (its params and code); the run itself calls `assess`."""
        labels, previous, stage_times = {}, {}, {}
        cores = speed.usable_cores()
        for name in names:
            spec = self.ws.pipeline.stages[name]
            for node in self.ws.nodes[name]:
                old = self.previous(node)
                wall = (old.execution.get("wall_s") or 0.0) if old is not None else None
                if wall is not None:
                    stage_times.setdefault(name, []).append(wall)
                selected = spec.matrix is None or mx.matches(node.axes, only_sel)
                if selected and (old is None or name in forced or not self._looks_fresh(node, old)):
                    labels[node.label] = name
                    if wall is not None:
                        previous[node.label] = wall
                    if spec.estimate:
                        fn = load_object(spec.estimate, self.ws.root, f"stages.{name}.estimate")
                        # the whole typed profile: an estimate needs sizes its stage reads through
                        # its inputs (a suite's frames), and no estimate is part of a key;
                        # its Work is divided by this machine's probed speed (engine/speed.py),
                        # which a node with a recorded time does not need (no probe on a re-run)
                        typed = self.ws.profile.typed
                        cfg = typed if typed is not None else self.ws.config_slice(node)
                        if wall is None:
                            guess = speed.first_guess(fn, node.cell, cfg, self.ws.store.root)
                            previous[node.label], self.demand[node.label] = guess.seconds, guess.cores
                            self.once[node.label] = guess.once or {}
                        else:  # its recorded time holds what its process did once, if it did
                            self.demand[node.label] = speed.demand(fn(node.cell, cfg), cores)
        return Progress.estimate(stage_times, previous, labels)

    def _looks_fresh(self, node: Node, old: Manifest) -> bool:
        params, _ = self.split_settings(self.ws.resolved_params(node))
        comps = old.components
        return comps.get("params") == params and comps.get("code") == self.node_code(node)


def split_settings(declared_settings, params: dict) -> tuple[dict, dict]:
    """(params less the execution settings, {setting: value}) for the key and the manifest."""
    keyed, settings = copy.deepcopy(params), {}
    for setting in declared_settings:
        for declared in list(keyed):
            if setting == declared:
                settings[setting] = keyed.pop(declared)
            elif setting.startswith(declared + "."):
                parent, *rest = setting[len(declared) + 1 :].split(".")
                holder = keyed[declared]
                for part in [parent, *rest][:-1]:
                    holder = holder.get(part) if isinstance(holder, dict) else None
                last = [parent, *rest][-1]
                if isinstance(holder, dict) and last in holder:
                    settings[setting] = holder.pop(last)
    return keyed, settings


def _from_release(manifest: Manifest) -> bool:
    return bool(manifest.components.get("from_release") or manifest.execution.get("imported_from"))


def explain(old: dict, new: dict) -> list[str]:
    """Human reasons why a node's key changed, from its previous and current components."""
    reasons = []
    kinds = (("params", "param"), ("registry", "registry"), ("files", "file"), ("code", "code"), ("inputs", "input"))
    for kind, label in kinds:
        a, b = old.get(kind) or {}, new.get(kind) or {}
        for k in sorted(set(a) | set(b)):
            if k not in a:
                reasons.append(f"{label} {k} added")
            elif k not in b:
                reasons.append(f"{label} {k} removed")
            elif a[k] != b[k]:
                if kind in ("params", "registry"):
                    reasons.extend(f"{label} {k}{sub} changed" for sub in _param_diff(a[k], b[k]))
                else:
                    reasons.append(f"{label} {k} changed")
    if old.get("freeze") != new.get("freeze"):
        reasons.append("freeze.yaml changed")
    if old.get("exploratory") != new.get("exploratory"):
        reasons.append("exploratory flag changed")
    return reasons


def _param_diff(a, b, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                out.extend(_param_diff(a.get(k), b.get(k), f"{prefix}.{k}"))
        return out
    return [prefix]
