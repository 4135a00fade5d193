"""Two synthetic suites whose truth is known, written in the real LeRobotDataset v3.0 format.

Both mimic LIBERO's layout (`observation.images.image`, `observation.images.wrist_image` RGB uint8,
`observation.state` (8), `action` (7), fps 10, a task string per episode) and are written with
lerobot's own `LeRobotDataset.create`, so every downstream stage reads them exactly as it would
read `lerobot/libero_*_image`.

synthetic_spatial
    Three squares (red target, green and blue distractors) appear in every episode at random
    positions. The end effector moves toward the red square; action dims 0-1 are the remaining
    displacement to it, times REACH_GAIN (3), so that they are the largest share of the action
    and a model blind to them is clearly worse. The target position is in the image only: not in
    the state, not in the task text (identical for every episode). Every image has the same colour histogram up to
    the squares' overlap with nothing, so a pixel shuffle keeps the histogram and destroys the signal.

synthetic_object
    One large square (a quarter of the image side) whose colour (one of four) decides the whole
    action profile; its position is random and irrelevant. Global colour statistics carry all of the signal, so the suite is
    shuffle-tolerant by design.

Generation is deterministic for a given seed. It runs in a child process (`generate_in_subprocess`)
because lerobot's writer serialises set-ordered dicts (hash-seed dependent) and `datasets` draws a
random fingerprint; the child pins PYTHONHASHSEED=0 and the fingerprint RNG and writes to a
relative root, so the bytes are reproducible and can be checked against data_hashes/.
"""

from __future__ import annotations

import argparse
import errno
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from . import keys

STATE_DIM, ACTION_DIM, FPS = 8, 7, 10
CAMERAS = keys.LIBERO_CAMERAS
COLOURS = {"red": (220, 40, 40), "green": (40, 200, 60), "blue": (50, 70, 230), "yellow": (230, 210, 40)}
OBJECT_CLASSES = ("red", "green", "blue", "yellow")
REACH_GAIN = 3.0
TASKS = {
    "synthetic_spatial": "pick up the red block and place it in the tray",
    "synthetic_object": "pick up the block and place it in the tray",
}


def features(image_size: int) -> dict:
    img = {"dtype": "image", "shape": (image_size, image_size, 3), "names": ["height", "width", "channel"]}
    return {
        CAMERAS[0]: img,
        CAMERAS[1]: dict(img),
        keys.OBS_STATE: {
            "dtype": "float32",
            "shape": (STATE_DIM,),
            "names": ["eef_x", "eef_y", "eef_z", "rx", "ry", "rz", "gripper_l", "gripper_r"],
        },
        keys.ACTION: {
            "dtype": "float32",
            "shape": (ACTION_DIM,),
            "names": ["dx", "dy", "dz", "drx", "dry", "drz", "gripper"],
        },
    }


def _background(size: int) -> np.ndarray:
    yy, xx = np.mgrid[0:size, 0:size] / max(size - 1, 1)
    base = 100 + 40 * xx + 20 * yy
    return np.repeat(base[..., None], 3, axis=-1).astype(np.float32)


def _draw(img: np.ndarray, centre_px: tuple[int, int], half: int, colour) -> None:
    cy, cx = centre_px
    img[max(cy - half, 0) : cy + half, max(cx - half, 0) : cx + half] = colour


def _to_px(xy: np.ndarray, size: int) -> tuple[int, int]:
    """Normalised (x, y) in [-1, 1] -> (row, col) pixel."""
    return int(round((xy[1] + 1) / 2 * (size - 1))), int(round((xy[0] + 1) / 2 * (size - 1)))


def _placements(rng, n: int, min_dist: float) -> np.ndarray:
    while True:
        pts = rng.uniform(-0.75, 0.75, size=(n, 2))
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(n) * 9
        if d.min() > min_dist:
            return pts


def _wrist_view(img: np.ndarray, ee_px: tuple[int, int]) -> np.ndarray:
    """A camera riding on the end effector: the scene re-centred on it, darkened."""
    size = img.shape[0]
    shifted = np.roll(img, (size // 2 - ee_px[0], size // 2 - ee_px[1]), axis=(0, 1))
    return (shifted * 0.8).astype(np.uint8)


def _phase_dims(phase: np.ndarray, offset: float) -> dict[str, np.ndarray]:
    """Height, rotation and gripper follow the episode phase: predictable without the image."""
    return {
        "z": 0.3 * np.cos(np.pi * phase),
        "dz": -0.3 * np.pi * np.sin(np.pi * phase),
        "rot": 0.1 * np.stack([np.sin(2 * np.pi * phase + offset + k) for k in range(3)], -1),
        "grip": np.where(phase < 0.6, -1.0, 1.0),
    }


def _assemble(dxy: np.ndarray, ee: np.ndarray, p: dict) -> tuple[np.ndarray, np.ndarray]:
    """action = (dx, dy, dz, rot x3, gripper); state = (ee x, y, z, rot x3, gripper x2)."""
    action = np.concatenate([dxy, p["dz"][:, None], p["rot"], p["grip"][:, None]], -1)
    state = np.concatenate([ee, p["z"][:, None], p["rot"], p["grip"][:, None], p["grip"][:, None]], -1)
    return action, state


def episode_spatial(rng, length: int, size: int) -> dict:
    objs = _placements(rng, 3, 0.45)
    target = objs[0]
    ee0 = rng.uniform(-0.8, 0.8, size=2)
    phase = np.arange(length) / (length - 1)
    reach = np.minimum(1.0, phase / 0.9)[:, None]
    ee = ee0 + (target - ee0) * reach
    # dims 0-1: the remaining displacement to the red block (x REACH_GAIN), which only the image can
    # tell; the gain makes it the largest share of the action, so a model blind to it is clearly worse
    action, state = _assemble(REACH_GAIN * (target - ee), ee, _phase_dims(phase, rng.uniform(0, np.pi)))
    scene = _background(size)
    half = max(size // 16, 2)
    for xy, colour in zip(objs, ("red", "green", "blue"), strict=False):
        _draw(scene, _to_px(xy, size), half, COLOURS[colour])
    main = scene.astype(np.uint8)
    images = [main] * length
    wrist = [_wrist_view(main, _to_px(ee[t], size)) for t in range(length)]
    return {
        "main": images,
        "wrist": wrist,
        "state": state,
        "action": action,
        "truth": {"target_xy": target.tolist(), "objects_xy": objs.tolist()},
    }


def episode_object(rng, length: int, size: int) -> dict:
    k = int(rng.integers(len(OBJECT_CLASSES)))
    pos = rng.uniform(-0.7, 0.7, size=2)
    phase = np.arange(length) / (length - 1)
    amp = np.array([0.8, -0.6, 0.5, -0.9])[k]
    freq = (1, 2, 1, 2)[k]
    shift = (0.0, 0.5, 1.0, 1.5)[k]
    dxy = amp * np.stack([np.sin(2 * np.pi * freq * phase + shift), np.cos(2 * np.pi * freq * phase + shift)], -1)
    ee = np.cumsum(dxy, 0) / length
    action, state = _assemble(dxy, ee, _phase_dims(phase, 0.0))
    scene = _background(size)
    _draw(scene, _to_px(pos, size), max(size // 5, 3), COLOURS[OBJECT_CLASSES[k]])
    main = scene.astype(np.uint8)
    wrist = [_wrist_view(main, _to_px(np.clip(ee[t], -1, 1), size)) for t in range(length)]
    return {
        "main": [main] * length,
        "wrist": wrist,
        "state": state,
        "action": action,
        "truth": {"object_class": OBJECT_CLASSES[k], "object_xy": pos.tolist()},
    }


GENERATORS = {"synthetic_spatial": episode_spatial, "synthetic_object": episode_object}


def generate(
    name: str, root: str, episodes: int, length_range: tuple[int, int], image_size: int, seed: int
) -> list[dict]:
    """Write the suite with LeRobotDataset.create at `root` (relative: see the module docstring)."""
    import datasets.fingerprint
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    datasets.fingerprint.fingerprint_rng.seed(seed)
    rng = np.random.default_rng(seed)
    ds = LeRobotDataset.create(
        repo_id=f"local/{name}",
        root=root,
        fps=FPS,
        features=features(image_size),
        robot_type="panda",
        use_videos=False,
        image_writer_threads=0,
    )
    truths = []
    for ep in range(episodes):
        length = int(rng.integers(length_range[0], length_range[1] + 1))
        e = GENERATORS[name](rng, length, image_size)
        for t in range(length):
            ds.add_frame(
                {
                    CAMERAS[0]: e["main"][t],
                    CAMERAS[1]: e["wrist"][t],
                    keys.OBS_STATE: e["state"][t].astype(np.float32),
                    keys.ACTION: e["action"][t].astype(np.float32),
                    keys.TASK: TASKS[name],
                }
            )
        ds.save_episode()
        truths.append({keys.EPISODE_INDEX: ep, "length": length, **e["truth"]})
    ds.finalize()
    return truths


NO_SPACE_EXIT = 28  # the child's exit status when the disk fills (errno ENOSPC's number)


class GenerationFailed(RuntimeError):
    """The generator child failed; its whole output is kept in `log` (None: it could not be written)."""

    def __init__(self, name: str, returncode: int, last_line: str, log: Path | None):
        self.name, self.returncode, self.last_line, self.log = name, returncode, last_line, log
        self.no_space = returncode == NO_SPACE_EXIT
        where = f"; its log: {log}" if log else ""
        super().__init__(f"generating {name} failed (exit {returncode}): {last_line}{where}")


def _keep_log(name: str, text: str, log_dir: Path | None) -> Path | None:
    """The child's output in a file: under `log_dir`, else (a full disk) the system's temp folder."""
    import tempfile

    for folder in [d for d in (log_dir, Path(tempfile.gettempdir()) / "graftbench-logs") if d is not None]:
        try:
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / f"generate-{name}-{os.getpid()}.log"
            path.write_text(text)
            return path
        except OSError:
            continue
    return None


def generate_in_subprocess(
    name: str,
    parent: Path,
    episodes: int,
    length_range: tuple[int, int],
    image_size: int,
    seed: int,
    log_dir: Path | None = None,
) -> list[dict]:
    """Generate `parent/name` in a child with a pinned hash seed; returns the per-episode truth.
    A failure is one GenerationFailed, the child's output kept in a file under `log_dir`."""
    parent.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONHASHSEED="0", HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1")
    cmd = [
        sys.executable,
        "-m",
        "graftbench.data.synthetic",
        name,
        name,
        "--episodes",
        str(episodes),
        "--length",
        str(length_range[0]),
        str(length_range[1]),
        "--image-size",
        str(image_size),
        "--seed",
        str(seed),
    ]
    proc = subprocess.run(cmd, cwd=parent, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        lines = [line.strip() for line in proc.stderr.splitlines() if line.strip()]
        log = _keep_log(name, proc.stdout + proc.stderr, log_dir)
        raise GenerationFailed(name, proc.returncode, lines[-1] if lines else "no output", log)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description="write one synthetic suite (run via generate_in_subprocess)")
    ap.add_argument("name", choices=sorted(GENERATORS))
    ap.add_argument("root")
    ap.add_argument("--episodes", type=int, required=True)
    ap.add_argument("--length", type=int, nargs=2, required=True)
    ap.add_argument("--image-size", type=int, required=True)
    ap.add_argument("--seed", type=int, required=True)
    a = ap.parse_args()
    import logging

    logging.disable(logging.WARNING)
    try:
        truths = generate(a.name, a.root, a.episodes, tuple(a.length), a.image_size, a.seed)
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        print(f"OSError: {exc.strerror} writing {exc.filename or a.root}", file=sys.stderr)
        sys.exit(NO_SPACE_EXIT)
    print(json.dumps(truths))


if __name__ == "__main__":
    main()
