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

import numpy as np

from ..engine.errors import ConfigError, GraftbenchError
from . import keys

LOW_DIM = (
    keys.OBS_STATE,
    keys.ACTION,
    keys.EPISODE_INDEX,
    keys.FRAME_INDEX,
    keys.INDEX,
    keys.TASK_INDEX,
    keys.TIMESTAMP,
)
CODEBASE = "v3.0"


class DatasetFormatError(GraftbenchError):
    pass


def info(root: Path) -> dict:
    path = Path(root) / "meta" / "info.json"
    if not path.is_file():
        raise DatasetFormatError(f"{path}: missing; {root} is not a LeRobotDataset folder")
    doc = json.loads(path.read_text())
    version = doc.get("codebase_version")
    if version != CODEBASE:
        raise DatasetFormatError(
            f"{path}: codebase_version {version!r}, but lerobot 0.6 reads {CODEBASE}; convert the copy with "
            f"`python -m lerobot.scripts.convert_dataset_v21_to_v30 --repo-id=<repo> --root=<dir>`"
        )
    return doc


def check_features(root: Path, expected: dict, profile_path, field: str) -> dict:
    """The dataset must have the profile's cameras, state/action dims and fps; name what differs."""
    doc = info(root)
    feats = doc["features"]
    for cam in expected["cameras"]:
        if cam not in feats:
            raise ConfigError(
                profile_path,
                f"{field}.cameras",
                f"dataset {root} has no feature '{cam}' (it has {sorted(feats)})",
                "use the dataset's camera keys, or fetch the right dataset",
            )
        if feats[cam]["dtype"] not in ("image", "video"):
            raise ConfigError(
                profile_path, f"{field}.cameras", f"'{cam}' in {root} is {feats[cam]['dtype']}, not an image"
            )
    for key, dim_field in ((keys.OBS_STATE, "state_dim"), (keys.ACTION, "action_dim")):
        if key not in feats:
            raise ConfigError(profile_path, field, f"dataset {root} has no feature '{key}'")
        dim = int(np.prod(feats[key]["shape"]))
        if dim != expected[dim_field]:
            raise ConfigError(
                profile_path,
                f"{field}.{dim_field}",
                f"profile says {expected[dim_field]} but {root} has {key} of dimension {dim}",
                "fix the profile or fetch the dataset it describes",
            )
    if int(doc["fps"]) != int(expected["fps"]):
        raise ConfigError(
            profile_path, f"{field}.fps", f"profile says {expected['fps']} but {root} records at {doc['fps']}"
        )
    return doc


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
