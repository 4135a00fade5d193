"""Artifact verification: every published node of a profile, re-hashed from disk, stamps checked."""
from __future__ import annotations

from .store import Store


def verify_store(ws) -> list[dict]:
    """One row per node the profile has published: re-hash its files (no memo), check its stamps.

    Fails when a file was edited, truncated, added or removed, when the manifest is unreadable,
    or when the artifact was stamped with another freeze list than the current freeze.yaml.
    """
    store: Store = ws.store
    rows = []
    for name in ws.pipeline.order():
        for node in ws.nodes[name]:
            ref = store.read_ref(ws.profile.name, name, node.cell_id)
            if ref is None:
                continue
            key = ref["key"]
            manifest = store.manifest(key)
            row = {"id": f"artifact:{node.label}", "where": str(store.object_dir(key)), "key": key}
            if manifest is None:
                rows.append({**row, "status": "fail", "detail": "manifest missing or unreadable"})
                continue
            ok, detail = store.verify(key, deep=True)
            problems = [] if ok else [detail]
            if manifest.get("freeze_digest") != ws.freeze_digest:
                problems.append("stamped with a different freeze.yaml than the current one")
            git = manifest.get("git") or {}
            stamp = f"commit {str(git.get('commit'))[:10]} ({git.get('describe')}{', dirty' if git.get('dirty') else ''})"
            if manifest.get("exploratory"):
                stamp += ", EXPLORATORY"
            rows.append({**row, "status": "fail" if problems else "pass",
                         "detail": "; ".join(problems) if problems else f"{len(manifest['outputs'])} files ok, {stamp}"})
    return rows
