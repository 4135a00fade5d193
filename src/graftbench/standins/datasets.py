"""The dataset stand-ins: LeRobotDataset v3.0 written by lerobot's own `LeRobotDataset.create`
with the LIBERO schema and episodes drawn by the synthetic generators (`write_dataset`, in the
writer's child process), and the small v2.x layout a repository's older ref holds (`legacy_dataset`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .repos import OBJECT, SPATIAL

# LIBERO's own task strings (three of the ten of each suite), one per episode in turn
TASKS = {
    SPATIAL: [
        "pick up the black bowl between the plate and the ramekin and place it on the plate",
        "pick up the black bowl next to the ramekin and place it on the plate",
        "pick up the black bowl from table center and place it on the plate",
    ],
    OBJECT: [
        "pick up the alphabet soup and place it in the basket",
        "pick up the cream cheese and place it in the basket",
        "pick up the salad dressing and place it in the basket",
    ],
}
# refs: which codebase version each ref of the repository holds (v3.0: the dataset written by
# lerobot; v2.x: a small `legacy_dataset` layout that the lock must refuse or step past)
DATASETS = {
    SPATIAL: {
        "generator": "synthetic_spatial",
        "episodes": 5,
        "length": [52, 52],
        "image_size": 256,
        "seed": 10,
        "refs": {"main": "v2.0", "v3.0": "v3.0"},
    },
    OBJECT: {
        "generator": "synthetic_object",
        "episodes": 5,
        "length": [52, 52],
        "image_size": 256,
        "seed": 11,
        "refs": {"main": "v3.0"},
    },
}


def legacy_dataset(out: Path, repo_id: str, version: str) -> None:
    """A small LeRobotDataset v2.x layout (v2.0 or v2.1): meta/info.json with its codebase_version
    and the LIBERO schema, the v2 metadata files (episodes.jsonl, tasks.jsonl, stats.json or
    episodes_stats.jsonl) and one placeholder per-episode parquet. Only meta/info.json is ever
    read (the lock refuses the version, or resolves past it to a v3.0 tag)."""
    from ..data import synthetic

    spec = DATASETS.get(repo_id, {"episodes": 1, "length": [52, 52], "image_size": 256})
    episodes, length = spec["episodes"], spec["length"][0]
    tasks = TASKS.get(repo_id, ["a task"])
    features = {k: {**v, "shape": list(v["shape"])} for k, v in synthetic.features(spec["image_size"]).items()}
    info = {
        "codebase_version": version,
        "robot_type": "panda",
        "total_episodes": episodes,
        "total_frames": episodes * length,
        "total_tasks": len(tasks),
        "total_videos": 0,
        "total_chunks": 1,
        "chunks_size": 1000,
        "fps": synthetic.FPS,
        "splits": {"train": f"0:{episodes}"},
        "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
        "video_path": None,
        "features": features,
    }
    meta = Path(out) / "meta"
    meta.mkdir(parents=True, exist_ok=True)
    (meta / "info.json").write_text(json.dumps(info, indent=4) + "\n")
    (meta / "tasks.jsonl").write_text(
        "".join(json.dumps({"task_index": i, "task": t}) + "\n" for i, t in enumerate(tasks))
    )
    (meta / "episodes.jsonl").write_text(
        "".join(
            json.dumps({"episode_index": e, "tasks": [tasks[e % len(tasks)]], "length": length}) + "\n"
            for e in range(episodes)
        )
    )
    stats = "episodes_stats.jsonl" if version == "v2.1" else "stats.json"
    (meta / stats).write_text(json.dumps({"placeholder": "v2 statistics, never read"}) + "\n")
    data = Path(out) / "data" / "chunk-000"
    data.mkdir(parents=True, exist_ok=True)
    for e in range(episodes):
        (data / f"episode_{e:06d}.parquet").write_text(f"placeholder: episode {e} of a {version} layout\n")


def write_dataset(out: Path, repo_id: str) -> None:
    """The v3.0 dataset of `repo_id` (its DATASETS spec) into the empty folder `out`."""
    import datasets.fingerprint
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from ..data import keys, synthetic

    spec = DATASETS[repo_id]
    datasets.fingerprint.fingerprint_rng.seed(spec["seed"])
    rng = np.random.default_rng(spec["seed"])
    out.rmdir()  # LeRobotDataset.create makes its root
    os.chdir(out.parent)  # a relative root, as synthetic.generate: the bytes must not name this machine's path
    ds = LeRobotDataset.create(
        repo_id=repo_id,
        root=out.name,
        fps=synthetic.FPS,
        features=synthetic.features(spec["image_size"]),
        robot_type="panda",
        use_videos=False,
        image_writer_threads=0,
    )
    for ep in range(spec["episodes"]):
        length = int(rng.integers(spec["length"][0], spec["length"][1] + 1))
        e = synthetic.GENERATORS[spec["generator"]](rng, length, spec["image_size"])
        task = TASKS[repo_id][ep % len(TASKS[repo_id])]
        for t in range(length):
            ds.add_frame(
                {
                    synthetic.CAMERAS[0]: e["main"][t],
                    synthetic.CAMERAS[1]: e["wrist"][t],
                    keys.OBS_STATE: e["state"][t].astype(np.float32),
                    keys.ACTION: e["action"][t].astype(np.float32),
                    keys.TASK: task,
                }
            )
        ds.save_episode()
    ds.finalize()
