"""The input lock: every remote input of a profile resolved to a 40-hex commit, with the size and
sha256 of each file the code reads (`data_hashes/<profile>.lock.json`, committed).

Remote inputs are the hub datasets of `data.suites` (kind: hub), the released backbones of
`backbones.*.variant`, what those load in turn (SmolVLA's VLM repository, named by the
checkpoint's `vlm_model_name`; pi0.5's PaliGemma tokenizer), and the timm weights of every
pretrained candidate encoder (its `hf_hub_id`). `graftbench lock --profile P` resolves them on a
machine with hub access, or from a local hub cache folder in the layout huggingface_hub writes
(`--from-cache HF_HOME`): the same steps either way (graftbench.hub's two sources).

The order, so that a real lock stops in its first minute when it cannot succeed:
 1. access: every repository the profile names is checked (`HfApi.auth_check`) before any file
    is fetched; a gated, missing or unreachable one is one line (graftbench.hub.errors);
 2. plan: per repository, its revision (a dataset's `v3.0` tag first, as lerobot 0.6 opens it,
    else `main`; a model's `main`), its file listing filtered to what the code reads
    (graftbench.hub.READS), then the few small files that decide the rest, before any large one:
    a dataset's meta/info.json (codebase v3.0 and the profile's features, or one line with
    lerobot's route), a checkpoint's config.json (parsed by the installed lerobot's config class:
    unknown or missing fields are one line; what it loads in turn is planned next, access first),
    and the header of each safetensors file (dtypes and parameter counts, no download);
 3. the total bytes and the free disk are printed, and the lock refuses (exit 4) if the hub
    cache's disk cannot hold what is not cached yet;
 4. download (only the files read) and hash every file, checked against the hub's size and LFS
    sha256; then the lock is written.
Until a profile with remote inputs is locked, `graftbench run` refuses before doing any work and
prints the command that locks it.

The package, by job: inputs.py (which repositories a profile reads), resolve.py (locking them),
policy_config.py (a checkpoint's config.json as lerobot reads it), lockfile.py (the lock once
written: reading it, the check before every run, comparing a snapshot with it). Like the engine,
it is outside every stage's cache key (pipeline.yaml `outside_keys`): what it fetches is checked
against the lock, whose digests are what the keys hold.
"""

from __future__ import annotations

from .inputs import PI05_TOKENIZER, RemoteInput, loaded_in_turn, remote_inputs, timm_hub_id
from .lockfile import COMMIT, FORMAT, compare_files, is_standin, load, lock_path, preflight, verify_files
from .policy_config import check_policy_config
from .resolve import Planned, cached_snapshot, dataset_ref, file_digests, lock

__all__ = [
    "COMMIT",
    "FORMAT",
    "PI05_TOKENIZER",
    "Planned",
    "RemoteInput",
    "cached_snapshot",
    "check_policy_config",
    "compare_files",
    "dataset_ref",
    "file_digests",
    "is_standin",
    "load",
    "loaded_in_turn",
    "lock",
    "lock_path",
    "preflight",
    "remote_inputs",
    "timm_hub_id",
    "verify_files",
]
