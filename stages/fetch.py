"""fetch: every suite of the profile, as a hash-verified LeRobotDataset folder.

kind: hub        the profile's lock (graftbench.remote: the dataset at its locked commit, resolved as
                 lerobot resolves it, only the files LeRobotDataset reads, each checked), or
                 `huggingface_hub.snapshot_download(repo_type="dataset", revision=<pinned sha>)`
                 with a data_hashes manifest, or an already-downloaded copy under `data.source`;
kind: synthetic  generated deterministically (graftbench.data.synthetic).
Either way every file must match the suite's manifest in data_hashes/ (path, size, sha256), and the
dataset must have the cameras, dims and fps the profile declares. Anything else raises, and the
engine publishes nothing.

Outputs: <dataset folder>/ per suite, datasets.json (suite -> folder, provenance, sizes),
truth/<suite>.json for synthetic suites (the hidden variables that define their signal). Where a
hub copy was read from on this machine goes to the manifest (`ctx.note`), not to datasets.json.
A copy that fails its manifest is moved to <store>/rejected/ for inspection.
"""

from __future__ import annotations

import os
import shutil
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from graftbench import lock, remote
from graftbench.atomic import write_json_atomic
from graftbench.data import hashes, lerobot_io, synthetic
from graftbench.engine.context import StageContext
from graftbench.engine.errors import ConfigError, StoreError
from graftbench.profile_schema import HubSuite, SyntheticSuite


def run(ctx: StageContext) -> None:
    with remote.pinned(ctx.root, ctx.profile):
        _run(ctx)


def _run(ctx: StageContext) -> None:
    data = ctx.cfg.data
    suites, expected, source = data.suites, data.features, data.source
    index, read_from = {}, {}
    # synthetic suites are generated in child processes, all at once, then checked in order
    planned = {}  # suite -> (generator, parameters, manifest), all checked before any generation
    for suite, spec in suites.items():
        if spec.kind == "synthetic" and spec.manifest:
            manifest_path = ctx.root / spec.manifest
            planned[suite] = (*_synthetic_params(ctx, spec, f"data.suites.{suite}", manifest_path), manifest_path)
    with ThreadPoolExecutor(max_workers=max(1, len(suites))) as pool:
        generated = {suite: pool.submit(_synthetic, ctx, suite, *args) for suite, args in planned.items()}
    for suite, spec in suites.items():
        field = f"data.suites.{suite}"
        kind = spec.kind
        # a locked hub suite: the lock is its manifest (a data_hashes one is optional); a copy under
        # data.source is not a remote input (graftbench.lock) and keeps its data_hashes manifest
        locked = kind == "hub" and remote.active() and not source
        manifest = spec.manifest if locked else _required(ctx, spec, field, "manifest")
        manifest_path = ctx.root / manifest if manifest else None
        if kind == "synthetic":
            folder, extra = generated[suite].result()
        else:
            folder, extra, read_from[suite] = _hub(ctx, suite, spec, field, manifest_path, source)
        repo_id = spec.repo_id if kind == "hub" else f"local/{spec.generator}"
        doc = lerobot_io.check_features(ctx.out / folder, expected, ctx.profile_path, "data.features", repo_id)
        eps = lerobot_io.episodes(ctx.out / folder, repo_id)
        index[suite] = {
            "kind": kind,
            "folder": folder,
            "repo_id": repo_id,
            **_manifest_fields(manifest_path, ctx.root),
            "episodes": len(eps),
            "frames": int(doc["total_frames"]),
            "fps": doc["fps"],
            "codebase_version": doc["codebase_version"],
            **extra,
        }
        against = manifest_path.name if manifest_path else f"the lock ({extra.get('revision', '')[:12]})"
        ctx.log(f"{suite}: {folder} verified against {against} ({len(eps)} episodes, {doc['total_frames']} frames)")
    if read_from:
        ctx.note(read_from=read_from)
    write_json_atomic(ctx.out / "datasets.json", index)


def _manifest_fields(path: Path | None, root: Path) -> dict:
    if path is None or not path.is_file():
        return {"manifest": None, "manifest_sha256": None}
    return {"manifest": _display(path, root), "manifest_sha256": hashes.sha256_file(path)}


def _display(path: Path, root: Path) -> str:
    return str(path.relative_to(root)) if path.is_relative_to(root) else str(path)


def _required(ctx, spec: HubSuite | SyntheticSuite, field: str, key: str):
    """A field the schema leaves optional that this use of the suite needs."""
    value = getattr(spec, key)
    if value in (None, ""):
        raise ConfigError(ctx.profile_path, f"{field}.{key}", "missing")
    return value


def _synthetic_params(ctx: StageContext, spec: SyntheticSuite, field: str, manifest_path: Path) -> tuple[str, dict]:
    """(generator, parameters) of a synthetic suite, refused unless its manifest records them."""
    name = spec.generator
    if name not in synthetic.GENERATORS:
        raise ConfigError(
            ctx.profile_path,
            f"{field}.generator",
            f"unknown generator {name!r}",
            f"one of {sorted(synthetic.GENERATORS)}",
        )
    params = spec.model_dump(mode="json", include={"episodes", "length", "image_size", "seed"})
    manifest = hashes.load_manifest(manifest_path)
    if manifest.get("params") != params:
        raise ConfigError(
            ctx.profile_path,
            field,
            f"generation parameters {params} differ from {manifest.get('params')} recorded in {manifest_path}",
            "restore them, or regenerate the manifest: graftbench hash-data DIR --out " + str(manifest_path),
        )
    return name, params


def _synthetic(ctx: StageContext, suite: str, name: str, params: dict, manifest_path: Path):
    try:
        truth = synthetic.generate_in_subprocess(
            name,
            ctx.out,
            params["episodes"],
            tuple(params["length"]),
            params["image_size"],
            params["seed"],
            log_dir=ctx.store_root / "logs",
        )
    except synthetic.GenerationFailed as exc:
        if not exc.no_space:
            raise
        needed = sum(int(f["size"]) for f in hashes.load_manifest(manifest_path)["files"].values())
        free = shutil.disk_usage(ctx.out).free
        raise StoreError(
            str(ctx.store_root),
            f"no space left generating {name} ({needed / 1e6:.1f} MB needed, {free / 1e6:.1f} MB free; "
            f"its log: {exc.log}); nothing of this node was published",
            "free space on that disk, or point --store / $GRAFTBENCH_STORE elsewhere",
        ) from None
    _verify_or_keep(ctx, ctx.out / name, manifest_path)
    write_json_atomic(ctx.out / "truth" / f"{suite}.json", truth, indent=None)
    return name, {"generator": name, "params": params, "truth": f"truth/{suite}.json"}


def _hub(ctx: StageContext, suite: str, spec: HubSuite, field: str, manifest_path: Path | None, source):
    repo_id = spec.repo_id
    locked = remote.active() and not source
    revision = _hub_revision(ctx, spec, field, manifest_path, locked)
    manifest = None
    if manifest_path is not None and (manifest_path.is_file() or not locked):
        manifest = hashes.load_manifest(manifest_path)
        if manifest.get("revision") != revision or manifest.get("repo_id") != repo_id:
            raise ConfigError(
                ctx.profile_path,
                f"{field}.revision",
                f"{repo_id}@{revision} but {manifest_path} describes "
                f"{manifest.get('repo_id')}@{manifest.get('revision')}",
                "pin the revision the manifest was made from",
            )
    src = _hub_copy(ctx, repo_id, revision, source, locked)
    folder = repo_id.replace("/", "__")
    # a locked dataset: exactly its locked files (a fuller download beside them must not change
    # the output); a manifest-checked copy: every file, which the manifest then names
    _link_tree(src, ctx.out / folder, sorted(remote.entry(repo_id)["files"]) if locked else None)
    if manifest is not None:
        _verify_or_keep(ctx, ctx.out / folder, manifest_path)
    # the params say where the copy came from; the resolved path (hub cache, home folder) is this machine's
    extra = {"revision": revision, "source": f"{source}/{repo_id}" if source else "hub"}
    if locked:  # the ref lerobot's rule resolved the commit from (graftbench.lock.dataset_ref)
        extra["resolved_from"] = remote.entry(repo_id)["resolved_from"]
    if locked and lock.is_standin(remote.entry(repo_id)):  # a rehearsal stand-in: synthetic episodes, real id
        extra["standin"] = True
    return folder, extra, str(src)


def _hub_revision(ctx: StageContext, spec: HubSuite, field: str, manifest_path: Path | None, locked: bool) -> str:
    """The dataset commit a hub suite is read at: the lock's, or the one the profile pins."""
    repo_id, revision = spec.repo_id, spec.revision
    if locked:  # the profile's lock: the dataset at its locked commit, every file checked
        commit = remote.revision(repo_id)
        if revision and revision != commit:
            raise ConfigError(
                ctx.profile_path,
                f"{field}.revision",
                f"{revision} but the lock has {repo_id}@{commit}",
                "leave it null (the lock pins it) or re-lock",
            )
        revision = commit
    if not revision:
        raise ConfigError(
            ctx.profile_path,
            f"{field}.revision",
            "not pinned",
            f"lock the profile (`graftbench lock --profile {ctx.profile}`), or set it to the dataset commit sha "
            f"(huggingface_hub.HfApi().dataset_info('{repo_id}').sha) and write {manifest_path} from that copy "
            f"with `graftbench hash-data`",
        )
    return revision


def _hub_copy(ctx: StageContext, repo_id: str, revision: str, source, locked: bool) -> Path:
    """Where the dataset's files are on this machine: under data.source, the locked snapshot, or
    the hub's whole repository at the pinned revision."""
    if source:
        src = Path(source).expanduser() / repo_id
        if not src.is_dir():
            raise ConfigError(
                ctx.profile_path,
                "data.source",
                f"{src} does not exist",
                f"place a copy of {repo_id}@{revision} there (e.g. hf download)",
            )
        return src
    if locked:
        return remote.folder(repo_id)  # snapshot_download at the locked commit, files checked
    from huggingface_hub import snapshot_download

    from graftbench import hub

    # the whole repository, as its manifest (`graftbench hash-data` of a `hf download`) lists it
    with hub.errors(repo_id, "dataset", revision, f"graftbench run --profile {ctx.profile} fetch"):
        return Path(snapshot_download(repo_id=repo_id, repo_type="dataset", revision=revision))


def _link_tree(src: Path, dest: Path, only: list[str] | None = None) -> None:
    """Hard-link (same filesystem: free, shares inodes) or copy every file, or the files `only`
    names; hub snapshots are symlinks."""
    paths = [src / rel for rel in only] if only is not None else sorted(src.rglob("*"))
    for path in paths:
        if not path.is_file() or any(part.startswith(".") for part in path.relative_to(src).parts):
            continue
        target = dest / path.relative_to(src)
        target.parent.mkdir(parents=True, exist_ok=True)
        real = path.resolve()
        try:
            os.link(real, target)
        except OSError:
            shutil.copy2(real, target)


def _verify_or_keep(ctx: StageContext, folder: Path, manifest_path: Path) -> None:
    try:
        hashes.verify_against(folder, manifest_path)
    except hashes.DataIntegrityError as exc:
        kept = ctx.store_root / "rejected" / f"{folder.name}-{time.strftime('%Y%m%dT%H%M%S')}"
        kept.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(folder), kept)
        raise hashes.DataIntegrityError(
            f"{exc}. The rejected copy is kept at {kept} for inspection " f"(not cached)"
        ) from None
