"""Writing the stand-ins: which writer makes each repository and what it needs in the cache first
(`parts`), each writer run in a child process of its own (pinned hash seed, one thread, the
cache it fills as HF_HOME), the snapshot published under its refs, and the record
(HF_HOME/standins.json) that lets an unchanged recipe skip the repository.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..engine.errors import GraftbenchError
from ..hub import STANDINS_RECORD as RECORD
from .datasets import DATASETS, TASKS, legacy_dataset, write_dataset
from .hub_cache import add_placeholders, publish, repo_folder
from .policies import WEIGHT_SEED, write_paligemma_tokenizer, write_pi05, write_smolvla, write_smolvlm, write_timm
from .repos import OBJECT, PALIGEMMA, PI05, SMOLVLA, SMOLVLM, SPATIAL, UNREAD, timm_repos

RECIPE_VERSION = 4  # bump when a writer below changes what it writes


# repo id -> (repo type, writer, what it needs in the cache first)
def parts() -> dict[str, tuple[str, str, list[str]]]:
    out = {
        SPATIAL: ("dataset", "dataset", []),
        OBJECT: ("dataset", "dataset", []),
        SMOLVLM: ("model", "smolvlm", []),
        PALIGEMMA: ("model", "paligemma", []),
        SMOLVLA: ("model", "smolvla", [SMOLVLM]),
        PI05: ("model", "pi05", [PALIGEMMA]),
    }
    for repo in timm_repos():
        out[repo] = ("model", "timm", [])
    return out


WRITERS = {
    "dataset": write_dataset,
    "smolvlm": lambda out, repo: write_smolvlm(out),
    "paligemma": lambda out, repo: write_paligemma_tokenizer(out),
    "smolvla": lambda out, repo: write_smolvla(out),
    "pi05": lambda out, repo: write_pi05(out),
    "timm": write_timm,
}


def _recipe(repo_id: str, writer: str) -> str:
    import importlib.metadata

    libs = {d: importlib.metadata.version(d) for d in ("torch", "lerobot", "timm", "transformers", "safetensors")}
    unread = [UNREAD.get(repo_id), UNREAD.get(writer)]
    material = [RECIPE_VERSION, repo_id, writer, DATASETS.get(repo_id), TASKS.get(repo_id), WEIGHT_SEED, libs]
    material += [unread] if any(unread) else []  # absent: the recipes of repositories without placeholders stay
    return hashlib.sha256(json.dumps(material, sort_keys=True).encode()).hexdigest()


def write(hf_home: Path, only: list[str] | None = None, log=print) -> dict:
    """Write every stand-in (or the repositories in `only`, with what they need) into `hf_home`;
    returns the record {repo_id: {repo_type, commit, refs: {ref: commit}, recipe, seconds, peak_rss_mb}}."""
    hf_home = Path(hf_home).resolve()
    hf_home.mkdir(parents=True, exist_ok=True)
    record_path = hf_home / RECORD
    record = json.loads(record_path.read_text()) if record_path.is_file() else {}
    table = parts()
    wanted = list(table) if not only else _with_needs(only, table)
    for repo_id in wanted:
        repo_type, writer, _ = table[repo_id]
        recipe = _recipe(repo_id, writer)
        done = record.get(repo_id, {})
        snap = repo_folder(hf_home, repo_type, repo_id) / "snapshots" / str(done.get("commit"))
        if done.get("recipe") == recipe and snap.is_dir():
            log(f"{repo_id}@{done['commit'][:12]}: up to date")
            continue
        t0 = time.time()
        staging = Path(tempfile.mkdtemp(dir=hf_home, prefix=".staging-"))
        try:
            folder = staging / "repo"
            folder.mkdir()
            peak = _run_child(hf_home, writer, repo_id, folder)
            add_placeholders(folder, repo_id, writer)
            refs = DATASETS.get(repo_id, {}).get("refs") or {"main": None}
            # the snapshot the code reads: under every ref that holds it; older layouts beside it
            commit = publish(hf_home, repo_type, repo_id, folder, [r for r, v in refs.items() if v in (None, "v3.0")])
            commits = {r: commit for r, v in refs.items() if v in (None, "v3.0")}
            for ref, version in refs.items():
                if version not in (None, "v3.0"):
                    legacy = staging / f"legacy-{version}"
                    legacy_dataset(legacy, repo_id, version)
                    add_placeholders(legacy, repo_id, writer)
                    commits[ref] = publish(hf_home, repo_type, repo_id, legacy, [ref], replace=False)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        record[repo_id] = {
            "repo_type": repo_type,
            "commit": commit,
            "refs": commits,
            "recipe": recipe,
            "seconds": round(time.time() - t0, 1),
            "peak_rss_mb": peak,
        }
        record_path.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
        log(f"{repo_id}@{commit[:12]}: written in {time.time() - t0:.0f} s (peak RSS {peak} MB)")
    return record


def _with_needs(only: list[str], table: dict) -> list[str]:
    out: list[str] = []

    def add(repo):
        if repo not in table:
            raise KeyError(f"no stand-in for {repo!r}; known: {sorted(table)}")
        for need in table[repo][2]:
            add(need)
        if repo not in out:
            out.append(repo)

    for repo in only:
        add(repo)
    return out


def _run_child(hf_home: Path, writer: str, repo_id: str, out: Path) -> float:
    """One writer in a child: the cache it reads is `hf_home` (HF_HOME is read at import), the hash
    seed is pinned (lerobot serialises set-ordered dicts), one thread draws the weights."""
    env = dict(
        os.environ,
        HF_HOME=str(hf_home),
        HF_HUB_OFFLINE="1",
        HF_DATASETS_OFFLINE="1",
        PYTHONHASHSEED="0",
        OMP_NUM_THREADS="1",
    )
    env.pop("HF_HUB_CACHE", None)
    cmd = [sys.executable, "-m", "graftbench.standins", "--child", writer, repo_id, str(out)]
    log = out.parent / "child.log"
    with open(log, "w") as err:
        proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=err, text=True)
    if proc.returncode != 0:  # keep the child's log beside the cache: the staging folder is removed
        kept = Path(shutil.copy(log, out.parent.parent / f"standin-{repo_id.replace('/', '--')}.log"))
        last = [line for line in log.read_text().splitlines() if line.strip()][-1:] or ["no output"]
        raise GraftbenchError(f"writing the stand-in {repo_id} failed: {last[0]} (its log: {kept})")
    return float(proc.stdout.strip().splitlines()[-1])


def _child(writer: str, repo_id: str, out: str) -> None:
    import resource

    import torch

    torch.set_num_threads(1)
    WRITERS[writer](Path(out), repo_id)
    print(round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="write the stand-in hub cache of the rehearsal profile")
    ap.add_argument("hf_home", nargs="?")
    ap.add_argument("--only", nargs="*", help="these repositories (and what they need) only")
    ap.add_argument("--child", nargs=3, metavar=("WRITER", "REPO", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        _child(*args.child)
        return 0
    if not args.hf_home:
        ap.error("HF_HOME folder required")
    write(Path(args.hf_home), args.only, log=lambda m: print(m, file=sys.stderr))
    return 0
