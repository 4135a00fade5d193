"""The LeRobot feature and column keys the library reads and writes, named once.

The same strings as `lerobot.utils.constants` (OBS_STATE, OBS_IMAGES, ACTION) and the
LeRobotDataset v3.0 column names; kept here so that the data modules need not import lerobot
(tests/data/test_keys.py checks that they agree with it).
"""

from __future__ import annotations

OBS_STATE = "observation.state"
OBS_IMAGES = "observation.images"  # prefix of every camera key
ACTION = "action"
ACTION_IS_PAD = f"{ACTION}_is_pad"  # lerobot's delta_timestamps padding mask
TASK = "task"

# LeRobotDataset columns of every frame
INDEX = "index"  # the global frame index
EPISODE_INDEX = "episode_index"
FRAME_INDEX = "frame_index"  # the frame's position in its episode
TASK_INDEX = "task_index"
TIMESTAMP = "timestamp"


def camera(name: str) -> str:
    """The feature key of a camera: camera("wrist_image") -> "observation.images.wrist_image"."""
    return f"{OBS_IMAGES}.{name}"


# LIBERO's two cameras (lerobot/libero_*_image), which the synthetic suites mimic
LIBERO_CAMERAS = (camera("image"), camera("wrist_image"))
