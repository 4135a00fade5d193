"""The hub boundary: what graftbench reads of each remote repository, where it reads it from (the
hub through `huggingface_hub.HfApi`, or a local hub cache in huggingface_hub's layout), and one
line for every way that can fail.

What is read, per repository role (huggingface_hub `allow_patterns`, fnmatch on the repository
path, `*` spanning `/`): only these files are listed in a lock, downloaded, and checked at run
time; anything else in the repository (weight shards of a tokenizer repository, an `onnx/`
folder, READMEs) is never fetched. See docs/profiles.md#what-is-downloaded.

Every hub call goes through `errors(...)`, which turns huggingface_hub's exceptions into one
`ConfigError` (exit 2) or `StoreError` (exit 4, disk full) naming the repository and the fix.
"""

from __future__ import annotations

import contextlib
import errno
import shutil
from dataclasses import dataclass
from pathlib import Path

from .data import lerobot_io
from .engine.errors import ConfigError, GraftbenchError, StoreError

# what `graftbench standins` writes beside the cache it fills (standins.RECORD); named here so that
# the lock, which fetch runs under, reads it without importing the stand-in writers (and the
# backbones they build) into fetch's cache key
STANDINS_RECORD = "standins.json"

# transformers' own file names (transformers.utils: CONFIG_NAME, PROCESSOR_NAME, IMAGE_PROCESSOR_NAME,
# VIDEO_PROCESSOR_NAME, CHAT_TEMPLATE_FILE, ...; tokenization_utils_base: the tokenizer's files)
_TOKENIZER = (
    "config.json",  # AutoTokenizer reads the model config to pick the tokenizer class
    "tokenizer.json",
    "tokenizer_config.json",
    "tokenizer.model",
    "special_tokens_map.json",
    "added_tokens.json",
    "vocab.json",
    "merges.txt",
    "chat_template.jinja",
    "chat_template.json",
    "additional_chat_templates/*",
)
_PROCESSOR = ("processor_config.json", "preprocessor_config.json", "video_preprocessor_config.json")

# role -> allow_patterns
READS: dict[str, tuple[str, ...]] = {
    # LeRobotDataset: meta/ first, then data/ and videos/
    "dataset": lerobot_io.READ_PATTERNS,
    # a released lerobot policy: what PreTrainedPolicy.from_pretrained reads
    "checkpoint": ("config.json", "model.safetensors"),
    # SmolVLA's `vlm_model_name`: AutoConfig, AutoProcessor and the tokenizer; no weights
    # (graftbench builds the VLM from its config; the checkpoint carries every weight it keeps)
    "vlm": _TOKENIZER + _PROCESSOR,
    # pi0.5's PaliGemma tokenizer (lerobot.policies.pi05.processor_pi05): AutoTokenizer only
    "tokenizer": _TOKENIZER,
    # timm's `load_state_dict_from_hf`: model.safetensors (pytorch_model.bin only where a repository
    # has no safetensors file, timm's own order), and the model config beside it
    "timm": ("config.json", "model.safetensors"),
}
TIMM_FALLBACK = ("config.json", "pytorch_model.bin")
# a file whose absence makes the repository unusable for its role
REQUIRED: dict[str, tuple[str, ...]] = {
    "dataset": (lerobot_io.INFO,),
    "checkpoint": ("config.json", "model.safetensors"),
    "vlm": ("config.json",),
    "tokenizer": ("tokenizer_config.json",),
    "timm": (),  # checked against the chosen weights file (model.safetensors or pytorch_model.bin)
}


@dataclass(frozen=True)
class Listed:
    """One repository file at a commit: its size and, where the hub gives one, its LFS sha256."""

    size: int
    sha256: str | None = None


def select(paths, patterns) -> list[str]:
    """The paths a role reads, by huggingface_hub's own pattern filter."""
    from huggingface_hub.utils import filter_repo_objects

    return sorted(filter_repo_objects(list(paths), allow_patterns=list(patterns)))


def licence_page(repo_id: str, repo_type: str) -> str:
    return f"https://huggingface.co/{'datasets/' if repo_type == 'dataset' else ''}{repo_id}"


def download_command(repo_id: str, repo_type: str, revision: str | None, patterns) -> str:
    """The `hf download` line that fetches exactly what graftbench reads of a repository."""
    cmd = f"hf download {repo_id}"
    if repo_type == "dataset":
        cmd += " --repo-type dataset"
    if revision:
        cmd += f" --revision {revision}"
    return cmd + "".join(f" --include '{p}'" for p in patterns)


def size(n: int) -> str:
    """Decimal units, as the hub shows file sizes."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"


def free_bytes(folder: Path) -> int:
    """Free space of the filesystem that holds `folder` (or its nearest existing parent)."""
    folder = Path(folder).absolute()
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return shutil.disk_usage(folder).free


def ensure_space(cache: Path, needed: int, what: str) -> None:
    """Refuse (exit 4) before a download that the cache's disk cannot hold."""
    free = free_bytes(cache)
    if needed > free:
        raise StoreError(
            str(cache),
            f"{what} needs {size(needed)} ({needed:,} bytes) and the disk has {size(free)} free",
            "free space, or point HF_HOME (or HF_HUB_CACHE) at a disk with room, then run it again",
        )


@contextlib.contextmanager
def errors(repo_id: str, repo_type: str, revision: str | None, again: str, cache: Path | None = None):
    """huggingface_hub's exceptions as one line each (`again`: the command to run after the fix).
    The order matters: GatedRepoError is a RepositoryNotFoundError, the HTTP errors are OSErrors,
    OfflineModeIsEnabled is a ConnectionError and LocalEntryNotFoundError a FileNotFoundError."""
    at = f"{repo_id}@{revision[:12]}" if revision else repo_id
    page = licence_page(repo_id, repo_type)
    try:
        yield
    except GraftbenchError:
        raise
    except Exception as exc:
        line = _access_error(exc, at, revision, again, page) or _transfer_error(exc, at, again, page, cache)
        if line is None:
            raise
        raise line from None


def _access_error(exc: Exception, at: str, revision: str | None, again: str, page: str) -> ConfigError | None:
    """The repository or revision cannot be had (gated, gone, private, disabled), or None."""
    from huggingface_hub.errors import DisabledRepoError, GatedRepoError, RepositoryNotFoundError, RevisionNotFoundError

    if isinstance(exc, GatedRepoError):
        return ConfigError(
            at,
            "",
            "gated: its licence must be accepted, and this machine must send a token of that account",
            f"accept the licence at {page} (logged in), then `hf auth login` or set HF_TOKEN, and run `{again}` again",
        )
    if isinstance(exc, RevisionNotFoundError):
        return ConfigError(
            at,
            "",
            f"revision {revision} not found on the hub (a deleted tag or branch, or rewritten history)",
            f"re-lock to a revision that exists (`graftbench lock`), see {page}",
        )
    if isinstance(exc, RepositoryNotFoundError):
        return ConfigError(
            at,
            "",
            "not found on the hub (or private, and no token of this machine has access)",
            "check the repository id in the profile; for a private repository `hf auth login` or set HF_TOKEN",
        )
    if isinstance(exc, DisabledRepoError):
        return ConfigError(at, "", "disabled by its owner on the hub", "use another copy (data.source)")
    return None


def _transfer_error(exc: Exception, at: str, again: str, page: str, cache: Path | None) -> GraftbenchError | None:
    """The hub cannot be reached or answers with an error, a listed file is gone, or the disk is
    full; None for any other exception (it propagates as it is)."""
    import httpx
    from huggingface_hub import constants
    from huggingface_hub.errors import EntryNotFoundError, HfHubHTTPError, LocalEntryNotFoundError, OfflineModeIsEnabled

    local = (
        f"lock from a local hub cache instead: `{again} --from-cache HF_HOME` (docs/profiles.md)"
        if again.startswith("graftbench lock")
        else "download it where the hub is reachable and point HF_HOME at that cache"
    )
    if isinstance(exc, OfflineModeIsEnabled | LocalEntryNotFoundError):
        reason = "HF_HUB_OFFLINE=1 is set" if constants.HF_HUB_OFFLINE else type(exc).__name__
        unset = "unset HF_HUB_OFFLINE on a machine that reaches the hub, or " if constants.HF_HUB_OFFLINE else ""
        return ConfigError(at, "", f"the hub cannot be reached ({reason})", unset + local)
    if isinstance(exc, EntryNotFoundError):  # the remote kind: a file named in the listing is gone
        said = str(exc).splitlines()[-1][:200]
        return ConfigError(at, "", f"a file is missing on the hub ({said})", f"re-lock (`graftbench lock`), see {page}")
    if isinstance(exc, httpx.TransportError):  # DNS, refused connection, proxy, timeout
        return ConfigError(
            at,
            "",
            f"the hub cannot be reached ({type(exc).__name__}: {exc})",
            f"check the network (or HF_ENDPOINT, the proxy), then run `{again}` again; or {local}",
        )
    if isinstance(exc, HfHubHTTPError):
        status = exc.response.status_code if exc.response is not None else "?"
        fix = (
            "rate-limited: set HF_TOKEN (authenticated requests have a higher limit) and try again later"
            if status == 429
            else f"the hub may be down (status.huggingface.co): run `{again}` again later"
        )
        return ConfigError(at, "", f"the hub answered HTTP {status}", fix)
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return StoreError(
            str(cache or constants.HF_HUB_CACHE),
            f"no space left while downloading {at}",
            f"free space, or point HF_HOME (or HF_HUB_CACHE) at a disk with room, then run `{again}` again",
        )
    return None


# ---- sources: the hub, or a local hub cache -------------------------------------------------
class HubSource:
    """The hub, through one `huggingface_hub.HfApi` (tests replace its methods). Files land in
    huggingface_hub's cache (HF_HOME / HF_HUB_CACHE), where `graftbench run` reads them."""

    def __init__(self, again: str):
        from huggingface_hub import HfApi, constants

        self.api = HfApi()
        self.again = again
        self.cache = Path(constants.HF_HUB_CACHE)

    def errors(self, entry, revision=None):
        return errors(entry.repo_id, entry.repo_type, revision, self.again, self.cache)

    def check_access(self, entry) -> None:
        with self.errors(entry):
            self.api.auth_check(entry.repo_id, repo_type=entry.repo_type)

    def refs(self, entry) -> dict[str, str]:
        with self.errors(entry):
            refs = self.api.list_repo_refs(entry.repo_id, repo_type=entry.repo_type)
        return {r.name: r.target_commit for r in [*refs.branches, *refs.tags]}

    def listing(self, entry, commit: str) -> dict[str, Listed]:
        from huggingface_hub.hf_api import RepoFile

        with self.errors(entry, commit):
            tree = self.api.list_repo_tree(entry.repo_id, recursive=True, revision=commit, repo_type=entry.repo_type)
            return {
                f.path: Listed(f.size, f.lfs.sha256 if f.lfs is not None else None)
                for f in tree
                if isinstance(f, RepoFile)
            }

    def read(self, entry, commit: str, path: str) -> Path:
        """One small file (meta/info.json, config.json) into the cache, before anything large."""
        with self.errors(entry, commit):
            return Path(self.api.hf_hub_download(entry.repo_id, path, repo_type=entry.repo_type, revision=commit))

    def tensors(self, entry, commit: str, path: str):
        """A safetensors file's header, read with HTTP range requests (no download)."""
        with self.errors(entry, commit):
            return self.api.parse_safetensors_file_metadata(
                entry.repo_id, path, repo_type=entry.repo_type, revision=commit
            )

    def cached(self, entry, commit: str, path: str) -> bool:
        from huggingface_hub import try_to_load_from_cache

        found = try_to_load_from_cache(entry.repo_id, path, revision=commit, repo_type=entry.repo_type)
        return isinstance(found, str)

    def fetch(self, entry, commit: str, patterns) -> Path:
        with self.errors(entry, commit):
            return Path(
                self.api.snapshot_download(
                    entry.repo_id, repo_type=entry.repo_type, revision=commit, allow_patterns=list(patterns)
                )
            )


class CacheSource:
    """A local hub cache in huggingface_hub's layout (`--from-cache HF_HOME`):
    <HF_HOME>/hub/<type>s--<org>--<name>/{refs/<branch or tag>, snapshots/<commit>/...}.
    It sees only the refs that were downloaded into it (`hf download --revision v3.0` writes refs/v3.0)."""

    def __init__(self, hf_home: Path, again: str):
        self.hf_home = Path(hf_home)
        self.cache = self.hf_home / "hub"
        self.again = again

    def repo(self, entry) -> Path:
        return self.cache / f"{entry.repo_type}s--{entry.repo_id.replace('/', '--')}"

    def _missing(self, entry, revision, why: str):
        patterns = READS.get(entry.reads_as(), ())
        return ConfigError(
            str(self.repo(entry)),
            entry.repo_id,
            why,
            f"download what graftbench reads into it: {download_command(entry.repo_id, entry.repo_type, revision, patterns)}"
            f" (HF_HOME={self.hf_home}), then `{self.again}`",
        )

    def check_access(self, entry) -> None:
        if not (self.repo(entry) / "refs").is_dir():
            raise self._missing(entry, entry.revision, "not in this hub cache")

    def refs(self, entry) -> dict[str, str]:
        refs = self.repo(entry) / "refs"
        return {p.relative_to(refs).as_posix(): p.read_text().strip() for p in sorted(refs.rglob("*")) if p.is_file()}

    def snapshot(self, entry, commit: str) -> Path:
        snap = self.repo(entry) / "snapshots" / commit
        if not snap.is_dir():
            raise self._missing(entry, commit, f"commit {commit[:12]} has no snapshot in this hub cache")
        return snap

    def listing(self, entry, commit: str) -> dict[str, Listed]:
        snap = self.snapshot(entry, commit)
        return {
            p.relative_to(snap).as_posix(): Listed(p.stat().st_size)
            for p in sorted(snap.rglob("*"))
            if p.is_file() and not any(part.startswith(".") for part in p.relative_to(snap).parts)
        }

    def read(self, entry, commit: str, path: str) -> Path:
        return self.snapshot(entry, commit) / path

    def tensors(self, entry, commit: str, path: str):
        from huggingface_hub import parse_local_safetensors_file_metadata

        return parse_local_safetensors_file_metadata(self.snapshot(entry, commit) / path)

    def cached(self, entry, commit: str, path: str) -> bool:
        return True

    def fetch(self, entry, commit: str, patterns) -> Path:
        return self.snapshot(entry, commit)

    def standin_commits(self) -> set[str]:
        """Commits that `graftbench standins` wrote into this cache (its record, standins.json)."""
        import json

        path = self.hf_home / STANDINS_RECORD
        record = json.loads(path.read_text()) if path.is_file() else {}
        return {c for r in record.values() for c in [r.get("commit"), *(r.get("refs") or {}).values()] if c}
