"""Locking: every remote input resolved to a commit, planned from its small files, downloaded
(only what the code reads), hashed and written as the lock (see the package docstring)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

from ..atomic import write_json_atomic
from ..engine.errors import ConfigError
from ..engine.hashing import sha256_file
from .inputs import RemoteInput, _loaded_in_turn, remote_inputs
from .lockfile import COMMIT, FORMAT, lock_path
from .policy_config import _json, check_policy_config

if TYPE_CHECKING:
    from ..profile_schema import Profile


def dataset_ref(refs) -> str:
    """The ref a dataset is locked at, by lerobot 0.6's rule (lerobot.datasets.utils.get_safe_version):
    the branch or tag named by the codebase version lerobot reads (`v3.0`), else the newest
    `v3.x` with x <= 0, else `main`. lerobot itself refuses a repository without such a tag;
    graftbench opens the locked snapshot as a folder, so `main` is accepted once its
    meta/info.json says v3.0 (the field lerobot checks either way)."""
    import packaging.version

    from ..data.lerobot_io import CODEBASE

    target = packaging.version.parse(CODEBASE)
    versions = {}
    for name in sorted(refs):
        try:
            versions.setdefault(packaging.version.parse(name), name)
        except packaging.version.InvalidVersion:
            continue
    if target in versions:
        return versions[target]
    compatible = [v for v in versions if v.major == target.major and v.minor <= target.minor]
    return versions[max(compatible)] if compatible else "main"


def cached_snapshot(hf_home: Path, entry: RemoteInput, revision: str = "main") -> tuple[str, Path]:
    """(commit, snapshot folder) of a repository in a local hub cache, huggingface_hub's layout:
    <hf_home>/hub/<type>s--<org>--<name>/{refs/<revision>, snapshots/<commit>/...}."""
    from .. import hub

    source = hub.CacheSource(hf_home, "graftbench lock")
    source.check_access(entry)
    commit = revision if COMMIT.fullmatch(revision) else source.refs(entry).get(revision)
    if commit is None:
        raise source._missing(entry, revision, f"no ref {revision!r} in this hub cache")
    return commit, source.snapshot(entry, commit)


@dataclasses.dataclass
class Planned:
    entry: RemoteInput
    commit: str
    resolved_from: str  # the ref the commit was read from ("v3.0", "main"), or "profile"
    patterns: tuple[str, ...]  # huggingface_hub allow_patterns: what the code reads
    listed: dict  # {path: hub.Listed} of the files read
    skipped: int  # files of the repository that the code does not read
    facts: dict  # codebase_version (datasets), config (checkpoints), safetensors {path: dtypes}


def _resolve(entry: RemoteInput, source) -> tuple[str, str]:
    if entry.revision and COMMIT.fullmatch(entry.revision):
        return "profile", entry.revision
    refs = source.refs(entry)
    name = entry.revision or (dataset_ref(refs) if entry.reads_as() == "dataset" else "main")
    if name not in refs:
        raise ConfigError(
            entry.repo_id,
            "revision",
            f"no branch or tag {name!r} (it has {sorted(refs)}; {entry.role} reads it)",
            "pin an existing revision, or check the repository id",
        )
    return ("profile" if entry.revision else name), refs[name]


def _plan(entry: RemoteInput, source, profile: Profile, profile_path) -> tuple[Planned, list[RemoteInput]]:
    """Everything about one repository that needs no large download (see the module docstring)."""
    from .. import hub
    from ..data import lerobot_io

    ref, commit = _resolve(entry, source)
    at = f"{entry.repo_id}@{commit[:12]}"
    listing = source.listing(entry, commit)
    kind = entry.reads_as()
    patterns = hub.READS[kind]
    if kind == "timm" and "model.safetensors" not in listing and "pytorch_model.bin" in listing:
        patterns = hub.TIMM_FALLBACK
    read = {path: listing[path] for path in hub.select(listing, patterns)}
    for required in hub.REQUIRED[kind] or patterns[1:]:
        if required not in read:
            raise ConfigError(
                at,
                required,
                f"not in the repository ({entry.role} reads it as a {kind} repository)",
                "check the repository id in the profile",
            )
    facts, more = {}, []
    if kind == "dataset":
        info = _json(source.read(entry, commit, lerobot_io.INFO), at, lerobot_io.INFO)
        version = info.get("codebase_version")
        refusal = lerobot_io.codebase_refusal(version, entry.repo_id)
        if refusal:
            tagged = (
                f"; it has no {lerobot_io.CODEBASE} tag (looked for first, as lerobot does)" if ref == "main" else ""
            )
            raise ConfigError(
                f"{entry.repo_id}@{ref} ({commit[:12]})",
                f"{lerobot_io.INFO}:codebase_version",
                refusal[0] + tagged,
                refusal[1],
            )
        lerobot_io.check_info_features(info, at, profile.data.features, profile_path, "data.features")
        facts["codebase_version"] = version
    elif kind == "checkpoint":
        config = source.read(entry, commit, "config.json")
        facts["config"] = check_policy_config(config, at)
        more = _loaded_in_turn(entry, _json(config, at, "config.json"))
    tensors = _safetensors_headers(entry, source, commit, read, at)
    if tensors:
        facts["safetensors"] = tensors
    return Planned(entry, commit, ref, tuple(patterns), read, len(listing) - len(read), facts), more


def _safetensors_headers(entry: RemoteInput, source, commit: str, read: dict, at: str) -> dict:
    """{path: {dtypes, parameters}} of every safetensors file read, from its header alone."""
    from huggingface_hub.errors import SafetensorsParsingError

    tensors = {}
    for path in read:
        if path.endswith(".safetensors"):
            try:
                counts = dict(sorted(source.tensors(entry, commit, path).parameter_count.items()))
            except SafetensorsParsingError as exc:
                raise ConfigError(
                    f"{at}/{path}", "", f"not a readable safetensors file ({exc})", "check the repository"
                ) from None
            tensors[path] = {"dtypes": counts, "parameters": sum(counts.values())}
    return tensors


def file_digests(folder: Path, paths=None) -> dict[str, dict]:
    """{path: {size, sha256}} of the given files of a snapshot (default: every file; symlinks into
    blobs/ are followed)."""
    folder = Path(folder)
    if paths is None:
        paths = [p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()]
        paths = [rel for rel in paths if not rel.startswith(".")]
    return {rel: {"size": (folder / rel).stat().st_size, "sha256": sha256_file(folder / rel)} for rel in sorted(paths)}


def _downloaded(plan: Planned, folder: Path) -> dict[str, dict]:
    """The files read, hashed, each against the size (and LFS sha256) the listing gave."""
    out = file_digests(folder, [rel for rel in plan.listed if (Path(folder) / rel).is_file()])
    for rel, listed in plan.listed.items():
        got = out.get(rel)
        problem = (
            "missing after the download"
            if got is None
            else f"{got['size']} bytes, the hub lists {listed.size}"
            if got["size"] != listed.size
            else f"sha256 {got['sha256']}, the hub lists {listed.sha256}"
            if listed.sha256 and got["sha256"] != listed.sha256
            else None
        )
        if problem:
            raise ConfigError(
                str(Path(folder) / rel),
                f"{plan.entry.repo_id}@{plan.commit[:12]}",
                problem,
                "delete this file from the hub cache (`hf cache rm`) and run the lock again",
            )
    return out


def lock(profile: Profile, name: str, root: Path, hf_home: Path | None = None, log=print, profile_path=None) -> dict:
    """Resolve every remote input (and what it loads in turn) and write the lock file."""
    from .. import hub

    again = f"graftbench lock --profile {name}" + (f" --from-cache {hf_home}" if hf_home else "")
    source = hub.CacheSource(hf_home, again) if hf_home else hub.HubSource(again)
    profile_path = profile_path or f"profiles/{name}.yaml"
    direct = remote_inputs(profile)
    for entry in direct:  # every repository the profile names, before any file is fetched
        source.check_access(entry)
    plans: dict[str, Planned] = {}
    todo = list(direct)
    while todo:
        entry = todo.pop(0)
        if entry.repo_id in plans:
            continue
        if entry not in direct:  # loaded in turn: found in a checkpoint's config.json
            source.check_access(entry)
        plan, more = _plan(entry, source, profile, profile_path)
        plans[entry.repo_id] = plan
        todo.extend(more)
        log(_summary(plan))
    total = sum(f.size for p in plans.values() for f in p.listed.values())
    pending = sum(
        f.size for p in plans.values() for rel, f in p.listed.items() if not source.cached(p.entry, p.commit, rel)
    )
    files = sum(len(p.listed) for p in plans.values())
    log(
        f"{len(plans)} repositories, {files} files read: {hub.size(total)} ({total:,} bytes); "
        f"to download {hub.size(pending)} into {source.cache} ({hub.size(hub.free_bytes(source.cache))} free)"
    )
    hub.ensure_space(source.cache, pending, f"`{again}`")
    standins = source.standin_commits() if hasattr(source, "standin_commits") else set()
    entries = {}
    for repo_id, plan in plans.items():
        folder = source.fetch(plan.entry, plan.commit, plan.patterns)
        entries[repo_id] = {
            "repo_type": plan.entry.repo_type,
            "revision": plan.commit,
            "resolved_from": plan.resolved_from,
            "role": plan.entry.role,
            "reads": plan.entry.reads_as(),
            "allow_patterns": list(plan.patterns),
            "files": _downloaded(plan, folder),
            **plan.facts,
            **({"standin": True} if plan.commit in standins else {}),
        }
    doc = {"format": FORMAT, "profile": name, "total_bytes": total, "inputs": entries}
    write_json_atomic(lock_path(root, name), doc)
    return doc


def _summary(plan: Planned) -> str:
    from .. import hub

    bytes_ = sum(f.size for f in plan.listed.values())
    line = (
        f"{plan.entry.repo_id}@{plan.commit[:12]} ({plan.resolved_from}): {len(plan.listed)} files, "
        f"{hub.size(bytes_)} ({plan.entry.role})"
    )
    if plan.skipped:
        line += f"; {plan.skipped} file{'s' * (plan.skipped != 1)} not read, skipped"
    if "codebase_version" in plan.facts:
        line += f"; codebase {plan.facts['codebase_version']}"
    for path, t in plan.facts.get("safetensors", {}).items():
        dtypes = ", ".join(f"{d} {n:,}" for d, n in t["dtypes"].items())
        line += f"; {path}: {t['parameters']:,} parameters ({dtypes})"
    return line
