"""The doctor's disk checks: the hub cache against the locked files it does not hold yet, and the
artifact store against the frame cache and encoder grids still to write (and the datasets' copies
when the store is on another filesystem than the hub cache).

Estimated without the network: from the lock, huggingface_hub's cache (`try_to_load_from_cache`
at the locked commit) and each dataset's meta/info.json where it can be read here.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import shutil
from pathlib import Path
from typing import TYPE_CHECKING

from .. import lock
from ..engine.plan import Planner
from .check import Check, fmt_gb, shown_path

if TYPE_CHECKING:
    from ..profile_schema import HubSuite, Profile

# repositories whose files need an accepted licence and a token (a lock entry may also say `gated`)
KNOWN_GATED = (lock.PI05_TOKENIZER,)


@dataclasses.dataclass
class Downloads:
    """The locked files of the profile against huggingface_hub's cache."""

    locked: bool
    total: int = 0  # bytes of every locked file the profile reads
    missing: int = 0  # bytes of those not in the hub cache at their locked commit
    dataset_bytes: int = 0
    repos_missing: list[str] = dataclasses.field(default_factory=list)
    gated_missing: list[str] = dataclasses.field(default_factory=list)


def iter_files(entry: dict):
    """(path, {size, ...}) of a lock entry's files."""
    files = entry.get("files") or {}
    return files.items() if isinstance(files, dict) else ((f.get("path"), f) for f in files)


def downloads(profile: Profile, doc: dict | None, hub_cache: Path) -> Downloads:
    if doc is None:
        return Downloads(locked=False)
    from huggingface_hub import try_to_load_from_cache

    out = Downloads(locked=True)
    local_datasets = bool(profile.data.source)  # copies under data.source are not downloaded
    for repo_id, entry in sorted(doc.get("inputs", {}).items()):
        repo_type = entry.get("repo_type", "model")
        if local_datasets and repo_type == "dataset":
            continue
        missing = False
        for rel, meta in iter_files(entry):
            size = int(meta.get("size") or 0)
            out.total += size
            out.dataset_bytes += size if repo_type == "dataset" else 0
            cached = try_to_load_from_cache(
                repo_id, rel, cache_dir=hub_cache, revision=entry.get("revision"), repo_type=repo_type
            )
            if not isinstance(cached, str):
                out.missing += size
                missing = True
        if missing:
            out.repos_missing.append(repo_id)
            if entry.get("gated") or repo_id in KNOWN_GATED:
                out.gated_missing.append(repo_id)
    return out


def _existing(path: Path) -> Path:
    path = Path(path).absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def free_bytes(path: Path) -> int:
    return shutil.disk_usage(_existing(path)).free


def _device(path: Path) -> int:
    return _existing(path).stat().st_dev


def hub_cache_check(ws, dl: Downloads, hub_cache: Path) -> Check:
    name = ws.profile.name
    if not lock.remote_inputs(ws.profile.typed):
        return Check("hub cache", "skip", f"profile {name} has no remote inputs")
    path = lock.lock_path(ws.root, name)
    if not dl.locked:
        return Check(
            "hub cache",
            "skip",
            f"{shown_path(path)}: no lock yet, so what to download is unknown "
            f"(`graftbench lock --profile {name}` locks it; {fmt_gb(free_bytes(hub_cache))} free in {hub_cache})",
        )
    from huggingface_hub import constants

    free = free_bytes(hub_cache)
    detail = (
        f"{hub_cache}: {fmt_gb(free)} free; {fmt_gb(dl.missing)} of the lock's {fmt_gb(dl.total)} still to download"
    )
    if dl.missing and constants.HF_HUB_OFFLINE:
        return Check(
            "hub cache",
            "fail",
            f"{detail}, but HF_HUB_OFFLINE is set ({_some(dl.repos_missing)})",
            "unset HF_HUB_OFFLINE where the hub is reachable, or point HF_HOME at a hub cache that holds the locked files",
        )
    if free < dl.missing:
        return Check(
            "hub cache",
            "fail",
            detail,
            "free space, or point HF_HOME (or HF_HUB_CACHE) at a disk with room",
        )
    return Check("hub cache", "ok", detail)


def _some(names: list[str], shown: int = 3) -> str:
    return ", ".join(names[:shown]) + (f" and {len(names) - shown} more" if len(names) > shown else "")


def _stale(ws, stages: list[str]) -> set[str] | None:
    """Labels of the nodes of `stages` that are not fresh in the store (None: every node, when the
    plan cannot be made, e.g. before the lock exists)."""
    try:
        return {e.node.label for e in Planner(ws).plan(stages) if e.node.stage.name in stages and e.state != "fresh"}
    except Exception:
        return None


def _info(profile: Profile, suite: HubSuite, doc: dict | None, hub_cache: Path) -> dict | None:
    """A hub suite's meta/info.json, without the network: from its copy under data.source, the
    lock (an `info` record, if the lock keeps one) or the hub cache at the locked commit."""
    repo_id = suite.repo_id
    source = profile.data.source
    entry = (doc or {}).get("inputs", {}).get(repo_id) or {}
    if isinstance(entry.get("info"), dict):
        return entry["info"]
    path = None
    if source:
        path = Path(source) / repo_id / "meta" / "info.json"
    elif entry.get("revision"):
        from huggingface_hub import try_to_load_from_cache

        hit = try_to_load_from_cache(
            repo_id, "meta/info.json", cache_dir=hub_cache, revision=entry["revision"], repo_type="dataset"
        )
        path = Path(hit) if isinstance(hit, str) else None
    try:
        return json.loads(path.read_text()) if path else None
    except (OSError, ValueError):
        return None


@functools.lru_cache(maxsize=16)
def grid_elements(encoder: str, side: int, pretrained_tag: str | None) -> int | None:
    """Numbers in one frame's encoder grid (C x h x w) at `side` pixels: the encoder (at its
    pinned tag) built on the meta device (no weights, no memory) and run once."""
    try:
        import torch

        from ..graft.encoders import build_encoder

        with torch.device("meta"):
            grid = build_encoder(encoder, pretrained=False, pretrained_tag=pretrained_tag)
            grid = grid.features(torch.empty(1, 3, side, side))
        return int(grid[0].numel())
    except Exception:
        return None


def store_need(ws, doc: dict | None, hub_cache: Path) -> tuple[int, list[str], list[str]]:
    """(bytes, what they are, what could not be estimated) that the frames and features stages
    still have to write for the profile's hub suites: uint8 frames (frames x cameras x size^2 x 3)
    and float32 encoder grids for every window-start frame (grid_cache.compute), about
    frames - episodes x (chunk - 1) of them under the full-chunk window rule."""
    p = ws.profile.typed
    suites = {n: s for n, s in p.data.suites.items() if s.kind == "hub"}
    if not suites:
        return 0, [], []
    cameras, size = len(p.data.features.cameras), p.frames.size
    chunk, rule, side = p.split.chunk, p.split.window_rule, p.train.encoder_input
    stale = _stale(ws, ["frames", "features"])
    infos = {n: _info(p, s, doc, hub_cache) for n, s in suites.items()}
    unread = [suites[n].repo_id for n, i in infos.items() if not i]
    unknown = [f"meta/info.json of {', '.join(unread)} is not readable without the network yet"] * bool(unread)
    frame_bytes = grid_bytes = 0
    if stale is None or any(label == "frames" or label.startswith("frames[") for label in stale):
        frame_bytes = sum(int(i["total_frames"]) * cameras * size * size * 3 for i in infos.values() if i)
    for node in ws.nodes.get("features", []):
        suite, encoder = node.cell.suite, node.cell.encoder
        if suite not in suites or not infos.get(suite) or (stale is not None and node.label not in stale):
            continue
        elements = grid_elements(encoder, side, p.encoders[encoder].pretrained_tag)
        if elements is None:
            unknown.append(f"the grid of encoder {encoder}")
            continue
        info = infos[suite]
        starts = int(info["total_frames"])
        if rule == "full_chunk":
            starts = max(0, starts - int(info.get("total_episodes", 0)) * (chunk - 1))
        grid_bytes += starts * cameras * elements * 4
    parts = [f"frame cache {fmt_gb(frame_bytes)}"] * bool(frame_bytes) + [f"encoder grids {fmt_gb(grid_bytes)}"] * bool(
        grid_bytes
    )
    return frame_bytes + grid_bytes, parts, unknown


def store_check(ws, dl: Downloads, hub_cache: Path, doc: dict | None) -> Check:
    store = Path(ws.store.root)
    need, parts, unknown = store_need(ws, doc, hub_cache)
    source = ws.profile.typed.data.source
    same_fs = _device(store) == _device(hub_cache)
    if dl.dataset_bytes and _device(store) != _device(Path(source) if source else hub_cache):
        fetch_stale = _stale(ws, ["fetch"])
        if fetch_stale is None or fetch_stale:
            need += dl.dataset_bytes  # fetch copies across filesystems (it hard-links within one)
            parts.append(f"dataset copies {fmt_gb(dl.dataset_bytes)} (another filesystem than the hub cache)")
    if same_fs and dl.missing:
        need += dl.missing
        parts.append(f"the hub cache's {fmt_gb(dl.missing)} to download (same filesystem)")
    free = free_bytes(store)
    detail = f"{store}: {fmt_gb(free)} free"
    if parts:
        detail += f"; needs about {fmt_gb(need)}: " + " + ".join(parts)
    if unknown:
        detail += f"; not estimated: {', '.join(unknown)} (after `graftbench run fetch` it is)"
    elif not parts:
        detail += "; nothing large left to write" if ws.profile.typed.data.suites else ""
    if free < need:
        return Check("store", "fail", detail, "free space, or point --store (GRAFTBENCH_STORE) at a disk with room")
    return Check("store", "skip" if unknown and not parts else "ok", detail)
