"""Reading a LeRobotDataset v3.0 folder: metadata through lerobot, columns straight from parquet.

lerobot's item access decodes every image of every row it touches (a 50-step action chunk pulls
~100 images it does not need: ~4 frames/s measured with lerobot 0.6.1), so the low-dimensional
columns and the PNG bytes are read here directly with pyarrow; `LeRobotDatasetMetadata` still
provides the episode table and features, so lerobot remains the authority on the format.
"""

from __future__ import annotations

import io
import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..engine.errors import ConfigError, GraftbenchError
from . import keys

if TYPE_CHECKING:
    from ..profile_schema import DataFeatures

LOW_DIM = (
    keys.OBS_STATE,
    keys.ACTION,
    keys.EPISODE_INDEX,
    keys.FRAME_INDEX,
    keys.INDEX,
    keys.TASK_INDEX,
    keys.TIMESTAMP,
)
CODEBASE = "v3.0"  # = lerobot.datasets.dataset_metadata.CODEBASE_VERSION (lerobot 0.6), checked in tests
# What LeRobotDataset reads of a dataset repository (lerobot pulls `meta/` first, then the data
# and video files): the lock's allow_patterns for a dataset (huggingface_hub fnmatch, `*` spans `/`).
READ_PATTERNS = ("meta/*", "data/*", "videos/*")
INFO = "meta/info.json"
# the v2.1 -> v3.0 converter the installed lerobot ships (lerobot/scripts/convert_dataset_v21_to_v30.py)
V21_TO_V30 = "python -m lerobot.scripts.convert_dataset_v21_to_v30 --repo-id={repo}"
# lerobot's v2.0 -> v2.1 converter, shipped with lerobot releases before the v3.0 format (0.4)
V20_TO_V21 = "python -m lerobot.datasets.v21.convert_dataset_v20_to_v21 --repo-id={repo}"


class DatasetFormatError(GraftbenchError):
    pass


def codebase_refusal(version, repo: str) -> tuple[str, str] | None:
    """None for the codebase version lerobot 0.6 reads (v3.0); else (problem, fix): the route
    lerobot documents for the version found."""
    if version == CODEBASE:
        return None
    if not version:
        return "no codebase_version: not a LeRobotDataset (v2 or later)", "check the repository id"
    found = f"codebase_version {version!r}, but lerobot 0.6 reads {CODEBASE}"
    v21_to_v30 = V21_TO_V30.format(repo=repo)
    if version == "v2.1":
        return (
            found,
            f"convert it with lerobot's converter, `{v21_to_v30}` (add --root=<copy> --push-to-hub=false for a copy), then re-lock",
        )
    if version == "v2.0":
        return found, (
            f"lerobot documents two steps: v2.0 -> v2.1 with lerobot<0.4 (`{V20_TO_V21.format(repo=repo)}`), "
            f"then v2.1 -> v3.0 with this lerobot (`{v21_to_v30}`); or lock a revision tagged {CODEBASE}"
        )
    return (
        found,
        f"lock a revision of {repo} in codebase {CODEBASE} (its `{CODEBASE}` tag), or a lerobot that reads {version}",
    )


def info(root: Path, repo: str = "<repo>") -> dict:
    path = Path(root) / INFO
    if not path.is_file():
        raise DatasetFormatError(f"{path}: missing; {root} is not a LeRobotDataset folder")
    doc = json.loads(path.read_text())
    refusal = codebase_refusal(doc.get("codebase_version"), repo)
    if refusal:
        raise DatasetFormatError(f"{path}: {refusal[0]} (fix: {refusal[1]})")
    return doc


def check_features(root: Path, expected: DataFeatures, profile_path, field: str, repo: str = "<repo>") -> dict:
    """The dataset must have the profile's cameras, state/action dims and fps; name what differs."""
    doc = info(root, repo)
    check_info_features(doc, str(root), expected, profile_path, field)
    return doc


def check_info_features(doc: dict, where: str, expected: DataFeatures, profile_path, field: str) -> None:
    """`check_features` on a meta/info.json document (the lock checks it before any data file is
    downloaded; `where` names the dataset in the message)."""
    feats = doc.get("features") or {}
    for cam in expected.cameras:
        if cam not in feats:
            raise ConfigError(
                profile_path,
                f"{field}.cameras",
                f"dataset {where} has no feature '{cam}' (it has {sorted(feats)})",
                "use the dataset's camera keys, or fetch the right dataset",
            )
        if feats[cam]["dtype"] not in ("image", "video"):
            raise ConfigError(
                profile_path, f"{field}.cameras", f"'{cam}' in {where} is {feats[cam]['dtype']}, not an image"
            )
    for key, dim_field in ((keys.OBS_STATE, "state_dim"), (keys.ACTION, "action_dim")):
        if key not in feats:
            raise ConfigError(profile_path, field, f"dataset {where} has no feature '{key}'")
        dim = int(np.prod(feats[key]["shape"]))
        if dim != getattr(expected, dim_field):
            raise ConfigError(
                profile_path,
                f"{field}.{dim_field}",
                f"profile says {getattr(expected, dim_field)} but {where} has {key} of dimension {dim}",
                "fix the profile or fetch the dataset it describes",
            )
    if doc.get("fps") is None or int(doc["fps"]) != expected.fps:
        raise ConfigError(
            profile_path, f"{field}.fps", f"profile says {expected.fps} but {where} records at {doc['fps']}"
        )


def episodes(root: Path, repo_id: str) -> list[dict]:
    """[{episode_index, from, to, length}] from lerobot's own episode table."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    logging.getLogger("lerobot").setLevel(logging.ERROR)
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    eps = meta.episodes
    out = []
    for e, a, b in zip(eps[keys.EPISODE_INDEX], eps["dataset_from_index"], eps["dataset_to_index"], strict=False):
        out.append({keys.EPISODE_INDEX: int(e), "from": int(a), "to": int(b), "length": int(b) - int(a)})
    return sorted(out, key=lambda r: r[keys.EPISODE_INDEX])


def _data_files(root: Path) -> list[Path]:
    files = sorted((Path(root) / "data").rglob("*.parquet"))
    if not files:
        raise DatasetFormatError(f"{root}/data: no parquet files")
    return files


def _to_numpy(col) -> np.ndarray:
    import pyarrow as pa

    col = col.combine_chunks()
    if pa.types.is_fixed_size_list(col.type):
        return col.flatten().to_numpy().reshape(len(col), col.type.list_size)
    return col.to_numpy(zero_copy_only=False)


def read_columns(root: Path, columns: tuple[str, ...] = LOW_DIM) -> dict[str, np.ndarray]:
    """Low-dimensional columns of every frame, ordered by the global `index`."""
    import pyarrow.parquet as pq

    parts: dict[str, list] = {c: [] for c in columns}
    for f in _data_files(root):
        try:
            table = pq.read_table(f, columns=list(columns))
        except Exception as exc:  # truncated or not parquet: say which file
            raise DatasetFormatError(f"{f}: unreadable parquet ({type(exc).__name__}: {exc})") from None
        for c in columns:
            parts[c].append(_to_numpy(table.column(c)))
    out = {c: np.concatenate(v) for c, v in parts.items()}
    order = np.argsort(out[keys.INDEX], kind="stable")
    return {c: v[order] for c, v in out.items()}


def iter_images(root: Path, camera: str, batch: int = 256):
    """Yield (global indices, uint8 HWC images) for one camera, decoded from the parquet PNG bytes."""
    import pyarrow.parquet as pq
    from PIL import Image

    for f in _data_files(root):
        pf = pq.ParquetFile(f)
        for rb in pf.iter_batches(batch_size=batch, columns=[camera, keys.INDEX]):
            idx = rb.column(keys.INDEX).to_numpy()
            structs = rb.column(camera).to_pylist()
            imgs = [np.asarray(Image.open(io.BytesIO(s["bytes"])).convert("RGB")) for s in structs]
            yield idx, np.stack(imgs)


def tasks(root: Path) -> dict[int, str]:
    import pyarrow.parquet as pq

    path = Path(root) / "meta" / "tasks.parquet"
    table = pq.read_table(path).to_pandas()
    if keys.TASK_INDEX in table.columns:
        names = table.index if keys.TASK not in table.columns else table[keys.TASK]
        return {int(i): str(t) for i, t in zip(table[keys.TASK_INDEX], names, strict=False)}
    raise DatasetFormatError(f"{path}: no task_index column")
