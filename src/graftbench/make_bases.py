"""Re-create the shipped tiny bases (bases/), bit for bit: `make bases`.

    python -m graftbench.make_bases [--profile smoke] [--check] [--workers N] [--store DIR]

The smoke and tour profiles take their four tiny bases from committed files
(`backbones.<name>.pretrain.shipped: bases/manifest.json`) instead of training them, as the paper
profile takes its released checkpoints (docs/tour.md). This command is how those files are made:
it runs the profile's `backbone` stage with every `pretrain.shipped` set to null -- the same stage,
recipe and code as a profile that trains its bases, from a fresh store (fetch, split, frames, then
the bases, two at a time on the smoke profile's two workers: about 8 minutes on 2 cores) -- then
copies each base.safetensors next to the manifest and writes the manifest: per base its file,
size and sha256, the recipe it was made with (stages.backbone.base_recipe), a digest of the
training data it saw, and its first and final loss; once for all, the torch version, the CPU and
the commit it was made from.

`--check` writes nothing under bases/: it re-creates the bases in a temporary folder and compares
them with the committed manifest (exit 1 on any difference). The slow test
tests/test_shipped_bases.py does the same on its session's store.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

from .engine import schedule
from .engine.stamp import cpu_model

MANIFEST = "manifest.json"
COMPARED = ("file", "size", "sha256", "recipe", "training_data")  # what bit for bit means here


def shipped_path(ws) -> str:
    """The one `pretrain.shipped` manifest the profile's backbones name (repository-relative)."""
    from .engine.errors import ConfigError

    named = {
        (ws.profile.get(f"backbones.{b}").get("pretrain") or {}).get("shipped") for b in ws.profile.get("backbones")
    } - {None}
    if len(named) != 1:
        raise ConfigError(
            ws.profile_path,
            "backbones.*.pretrain.shipped",
            f"names {sorted(named) or 'no manifest'}; make_bases writes one",
            "name the same bases/manifest.json under every backbone's pretrain",
        )
    return named.pop()


def train_bases(root: Path, profile: str, store: Path, workers: int | None = None, only: str | None = None):
    """The profile's backbone stage with every `pretrain.shipped` set to null, run into `store`.
    Returns (workspace, manifest path named by the profile)."""
    from .engine.errors import StageFailed
    from .engine.workspace import Workspace

    as_shipped = Workspace(root, profile, store_root=store)
    relative = shipped_path(as_shipped)
    overrides = [
        (f"backbones.{name}.pretrain.shipped", None)
        for name, backbone in as_shipped.profile.typed.backbones.items()
        if backbone.pretrain and backbone.pretrain.shipped
    ]
    ws = Workspace(root, profile, store_root=store, overrides=overrides)
    report = schedule.run(ws, ["backbone"], workers=workers, only=only)
    if report.failed:
        label, error = next(iter(report.failed.items()))
        raise StageFailed(label, error)
    return ws, relative


def manifest_of(ws, relative: str, folder: Path) -> dict:
    """Copy each trained base of `ws`'s store into `folder` and return the manifest describing them."""
    from stages.backbone import SHIPPED_FORMAT, base_recipe, training_data_digest

    from .engine.hashing import sha256_file
    from .engine.stamp import git_stamp

    def out(stage, cell_id=None):
        return ws.store.out_dir(ws.store.read_ref(ws.profile.name, stage, cell_id)["key"])

    split, frames = out("split"), out("frames")
    folder.mkdir(parents=True, exist_ok=True)
    bases = {}
    for node in ws.nodes["backbone"]:
        name, suite = node.cell.backbone, node.cell.suite
        trained = out("backbone", node.cell_id)
        file = f"{name}-{suite}.safetensors"
        shutil.copyfile(trained / "base.safetensors", folder / file)
        losses = json.loads((trained / "base.json").read_text())["losses"]
        typed = ws.profile.typed
        bases[f"{name}/{suite}"] = {
            "file": file,
            "size": (folder / file).stat().st_size,
            "sha256": sha256_file(folder / file),
            "recipe": base_recipe(typed.backbones[name], typed.data.features, typed.frames.size),
            "training_data": training_data_digest(split, frames, suite),
            "loss": {"first": losses[0], "last_20_mean": sum(losses[-20:]) / min(20, len(losses))},
        }
    import torch

    git = git_stamp(ws.root)
    return {
        "format": SHIPPED_FORMAT,
        "what": (
            "the tiny random-init bases of the smoke and tour profiles, trained natively on the synthetic "
            "suites by the backbone stage (docs/tour.md); random weights trained briefly: they mean nothing "
            "about the released policies"
        ),
        "made_by": f"python -m graftbench.make_bases --profile {ws.profile.name} (make bases)",
        "made_from": {"commit": git["commit"], "dirty": git["dirty"]},
        "threads": ws.profile.get("train.threads"),
        "torch": torch.__version__,
        "cpu": cpu_model(),
        "bases": dict(sorted(bases.items())),
    }


def differences(made: dict, committed: dict) -> list[str]:
    """One line per base whose compared fields differ between two manifests."""
    lines = []
    for base in sorted(set(made["bases"]) | set(committed["bases"])):
        a, b = made["bases"].get(base), committed["bases"].get(base)
        if a is None or b is None:
            lines.append(f"{base}: {'not re-created' if a is None else 'not in the committed manifest'}")
            continue
        lines += [f"{base}: {k} {a.get(k)!r} != committed {b.get(k)!r}" for k in COMPARED if a.get(k) != b.get(k)]
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="smoke")
    ap.add_argument("--root", default=".", help="the repository (default: here)")
    ap.add_argument("--store", help="store to train in (default: a fresh temporary folder, removed after)")
    ap.add_argument("--workers", type=int, help="local workers (default: the profile's)")
    ap.add_argument("--check", action="store_true", help="compare with the committed bases instead of writing them")
    a = ap.parse_args(argv)
    from .engine.errors import GraftbenchError
    from .engine.workspace import find_root

    root = find_root(Path(a.root))
    sys.path.insert(0, str(root))  # stages/ (base_recipe, training_data_digest)
    scratch = Path(tempfile.mkdtemp(prefix="graftbench-bases-"))
    try:
        ws, relative = train_bases(root, a.profile, Path(a.store) if a.store else scratch / "store", a.workers)
        target = root / relative
        folder = scratch / "bases" if a.check else target.parent
        manifest = manifest_of(ws, relative, folder)
        if a.check:
            committed = json.loads(target.read_text())
            diff = differences(manifest, committed)
            for line in diff:
                print(f"make_bases --check: {line}", file=sys.stderr)
            print(f"make_bases --check: {len(manifest['bases'])} bases re-created, {len(diff)} difference(s)")
            return 1 if diff else 0
        target.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
        for base, entry in manifest["bases"].items():
            print(
                f"{base}: {relative.rsplit('/', 1)[0]}/{entry['file']} {entry['size']:,} bytes sha256 {entry['sha256'][:12]}"
            )
        print(f"wrote {relative}: commit it with the .safetensors files next to it")
        return 0
    except GraftbenchError as exc:
        print(f"graftbench: {exc}", file=sys.stderr)
        return exc.exit_code
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
