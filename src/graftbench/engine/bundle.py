"""Release bundles: `graftbench export` writes the artifacts of the stages pipeline.yaml lists
under `release.stages` (the trained heads, and whatever they need that no hub serves) in the
layout of a hub model repository; `graftbench run --heads DIR` takes those nodes from a bundle
instead of computing them, so a reviewer re-derives the released numbers in minutes.

Layout of a bundle::

    README.md                         model card (YAML metadata + main table), from `release.card`
    graftbench-bundle.json            format, profile, freeze digest, environment, node index
    nodes/<stage>/<cell id>/          the node's output files and its manifest.json
    results/<log>                     the profile's published results logs
    inputs/<path>                     every file a stage declares (data manifests, released numbers)

A node is taken from a bundle only if its key components agree with the local ones on
everything but the upstream digests (same stage, cell, params, declared files, code, freeze list
and exploratory flag) and every file matches the sha256 its manifest records; anything else is
refused with the differences named. Upstream digests may differ (features computed in bf16 on a
GPU are not the CPU's bytes); what follows an imported node is labelled `from_release`.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

from ..atomic import write_json_atomic, write_text_atomic
from . import results_log
from .diff import diff_components
from .errors import ConfigError
from .hashing import sha256_file, tree_digests
from .plan import Planner
from .store import Manifest

INDEX = "graftbench-bundle.json"
FORMAT = 1
MATCHED = ("stage", "cell", "params", "files", "code", "freeze", "exploratory")


def _node_dir(root: Path, stage: str, cell_id: str | None) -> Path:
    return root / "nodes" / stage / (cell_id or "_")


def export(ws, out: Path, only: str | None = None) -> dict:
    """Write the bundle of the profile's fresh release nodes into `out` (those matching `--only`,
    if given); returns its index."""
    release = ws.pipeline.release
    stages = release.get("stages") or []
    if not stages:
        raise ConfigError(ws.pipeline.path, "release.stages", "names no stage", "list the stages a bundle holds")
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise ConfigError(str(out), "", "exists and is not empty", "give a new folder")
    done = _fresh_release_nodes(ws, out, stages, only)
    nodes = {}
    for label, manifest in done.items():
        if manifest.stage not in stages:
            continue
        folder = _node_dir(out, manifest.stage, manifest.cell_id)
        shutil.copytree(ws.store.out_dir(manifest.key), folder)
        write_text_atomic(folder / "manifest.json", manifest.to_json())
        nodes[label] = {
            "stage": manifest.stage,
            "cell_id": manifest.cell_id,
            "key": manifest.key,
            "folder": folder.relative_to(out).as_posix(),
            "outputs": manifest.outputs,
        }
    rows = _copy_results_logs(ws, out)
    inputs = sorted({f for spec in ws.pipeline.stages.values() for f in _glob(ws.root, spec.files)})
    for rel in inputs:
        (out / "inputs" / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ws.root / rel, out / "inputs" / rel)
    envs = sorted({json.dumps(m.environment, sort_keys=True) for m in done.values() if m.stage in stages})
    index = {
        "format": FORMAT,
        "profile": ws.profile.name,
        "freeze_digest": ws.freeze_digest,
        "stages": stages,
        "environments": [json.loads(e) for e in envs],
        "nodes": nodes,
        "inputs": {rel: sha256_file(ws.root / rel) for rel in inputs},
    }
    write_json_atomic(out / INDEX, index)
    _study_files(ws, out, rows, index)
    return index


def _fresh_release_nodes(ws, out: Path, stages: list[str], only: str | None) -> dict[str, Manifest]:
    """{label: manifest} of the fresh nodes up to the release stages, those of the release
    stages restricted to `--only`; one ConfigError if any release node is not fresh."""
    from . import matrix as mx

    only_sel = mx.parse_only(only)
    mx.check_only(only_sel, [n.axes for ns in ws.nodes.values() for n in ns if n.axes])
    entries = Planner(ws).plan(stages)
    entries = [e for e in entries if e.node.stage.name not in stages or mx.matches(e.node.axes, only_sel)]
    stale = [e.node.label for e in entries if e.node.stage.name in stages and e.state != "fresh"]
    if stale:
        raise ConfigError(
            str(out),
            stale[0],
            f"{len(stale)} release node(s) are not fresh",
            f"run `graftbench run {' '.join(stages)} --profile {ws.profile.name}` first",
        )
    return {e.node.label: ws.store.manifest(e.key) for e in entries if e.state == "fresh"}


def _copy_results_logs(ws, out: Path) -> list[dict]:
    """results/<log>: the profile's published results logs; returns their rows (for the card)."""
    rows = []
    for dest, path in ws.collected_logs():
        target = out / "results" / dest
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target)
        fix = results_log.rewrite_fix(ws.stage_collecting(dest).name, ws.profile.name)
        rows += results_log.read_rows(path, fix, objects=False)  # the card judges its rows
    return rows


def _study_files(ws, out: Path, rows: list[dict], index: dict) -> None:
    """The study's own files: the model card (`release.card`) and its additions (`release.extra`)."""
    from .config import _import_object

    release, roots = ws.pipeline.release, [ws.root / "src", ws.root]
    if release.get("card"):
        card = _import_object(release["card"], roots, ws.pipeline.path, "release.card")
        text = card(rows=rows, profile=ws.profile.typed or ws.profile.data, freeze=ws.freeze.data, index=index)
        write_text_atomic(out / "README.md", text)
    if release.get("extra"):  # the study's own additions (e.g. each cell in another library's format)
        _import_object(release["extra"], roots, ws.pipeline.path, "release.extra")(ws=ws, out=out, index=index)


def _glob(root: Path, patterns) -> list[str]:
    from .hashing import glob_files

    return [p.relative_to(root).as_posix() for p in glob_files(root, patterns)]


@dataclasses.dataclass
class Bundle:
    root: Path
    index: dict

    @classmethod
    def load(cls, root: Path) -> Bundle:
        root = Path(root)
        path = root / INDEX
        if not path.is_file():
            raise ConfigError(
                str(root), "", f"not a graftbench bundle (no {INDEX})", "give a folder written by `graftbench export`"
            )
        index = json.loads(path.read_text())
        if index.get("format") != FORMAT:
            raise ConfigError(
                str(path), "format", f"bundle format {index.get('format')}, this graftbench reads {FORMAT}"
            )
        return cls(root, index)

    @property
    def stages(self) -> list[str]:
        return list(self.index["stages"])

    def take(self, ws, entry) -> Manifest | None:
        """Publish the bundle's copy of this node into the store under the local key, or None if
        the bundle does not hold it. Refuses a copy made from other params, code or freeze list."""
        label = entry.node.label
        item = self.index["nodes"].get(label)
        if item is None:
            return None
        folder = self.root / item["folder"]
        theirs = Manifest.from_json((folder / "manifest.json").read_text(), folder / "manifest.json")
        changes = diff_components(
            {k: theirs.components.get(k) for k in MATCHED}, {k: entry.components.get(k) for k in MATCHED}
        )
        if changes:
            said = "; ".join(f"{c['kind']} {c['name']}: bundle {c['old']!r}, here {c['new']!r}" for c in changes[:3])
            raise ConfigError(
                str(self.root),
                label,
                f"the bundle's node was made differently ({said}" f"{'; ...' if len(changes) > 3 else ''})",
                "use a bundle exported from this profile and code, or run without --heads",
            )
        actual = tree_digests(folder)
        actual.pop("manifest.json", None)
        if actual != theirs.outputs:
            bad = sorted(p for p in set(actual) | set(theirs.outputs) if actual.get(p) != theirs.outputs.get(p))
            raise ConfigError(
                str(folder),
                bad[0],
                f"sha256 {actual.get(bad[0])} differs from the manifest's " f"{theirs.outputs.get(bad[0])}",
                "re-download the bundle",
            )
        work = ws.store.new_workdir(entry.key)
        for rel in theirs.outputs:
            (work / "out" / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(folder / rel, work / "out" / rel)
        manifest = dataclasses.replace(
            theirs,
            key=entry.key,
            components=entry.components,
            profile=ws.profile.name,
            execution={
                "imported_from": str(self.root),
                "bundle_key": theirs.key,
                "released_execution": theirs.execution,
                "notes": theirs.execution.get("notes", {}),
            },
        )
        with ws.store.lock(entry.key):
            return ws.store.publish(entry.key, work, manifest)
